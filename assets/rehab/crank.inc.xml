<!-- Crank: 0.05 kg uniform bar of lc = 0.06 m along +y, parallel to the forearm (estimate). -->
<mujoco>
  <inertial pos="0 0.03 0" mass="0.05" diaginertia="1.5e-5 1e-6 1.5e-5"/>
  <geom type="box" pos="0 0.03 -0.01" size="0.01 0.03 0.005" rgba="0.3 0.3 0.3 1"/>
</mujoco>
