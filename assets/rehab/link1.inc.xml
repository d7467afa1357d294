<!-- Upper link: 1.0 kg uniform bar of l1 = 0.30 m (estimate); x along the link (axial). -->
<mujoco>
  <inertial pos="0.15 0 0" mass="1.0" diaginertia="4e-4 0.0075 0.0075"/>
  <geom type="box" pos="0.15 0 0.01" size="0.15 0.015 0.01" rgba="0.2 0.3 0.7 1"/>
</mujoco>
