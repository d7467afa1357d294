<!--
  Forearm: 0.7 kg uniform bar of l2 = 0.35 m along +y (axial) plus the handle with its force/torque
  sensor, 0.3 kg at the far end (estimates; 1.0 kg in all). The handle site is where a port force
  (hand, spring) attaches.
-->
<mujoco>
  <inertial pos="0 0.175 0" mass="0.7" diaginertia="0.0071458333333 3e-4 0.0071458333333"/>
  <geom type="box" pos="0 0.175 0.03" size="0.015 0.175 0.01" rgba="0.2 0.3 0.7 1"/>
  <site name="coupler_pin" pos="0 0.06 0" size="0.005" rgba="0 1 0 1"/>
  <body name="handle" pos="0 0.35 0">
    <inertial pos="0 0 0" mass="0.3" diaginertia="2.8e-4 2.8e-4 6e-5"/>
    <geom type="cylinder" fromto="0 0 0.04 0 0 0.14" size="0.02" rgba="0.1 0.1 0.1 1"/>
    <site name="handle" pos="0 0 0" size="0.008" rgba="1 0.2 0.2 1"/>
  </body>
</mujoco>
