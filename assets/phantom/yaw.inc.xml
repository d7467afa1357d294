<!-- Yaw turret (Cavusoglu et al. 2002: base yaw inertia 11.87e-4 kg m^2; mass and tilt inertias inert). -->
<mujoco>
  <inertial pos="0 0 0" mass="0.4" diaginertia="6e-4 6e-4 11.87e-4"/>
  <geom type="cylinder" fromto="0 0 -0.08 0 0 -0.02" size="0.045" rgba="0.25 0.25 0.28 1"/>
</mujoco>
