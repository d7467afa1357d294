<!-- Coupler: 0.25 kg uniform bar of l1 = 0.30 m along +x, parallel to the upper link (estimate). -->
<mujoco>
  <inertial pos="0.15 0 0" mass="0.25" diaginertia="1e-5 0.001875 0.001875"/>
  <geom type="box" pos="0.15 0 -0.01" size="0.15 0.008 0.004" rgba="0.3 0.3 0.3 1"/>
  <site name="coupler_end" pos="0.30 0 0" size="0.005" rgba="0 0 1 1"/>
</mujoco>
