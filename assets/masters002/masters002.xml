<!--
  Paper 002 (Li, Tavakoli, Huang), eq. (14) and Sec. 6: master 1 (1 DOF, coordinate x; phi in the peg task)
  with m_mxx = 1.7, master 2 (2 DOF, coordinates y, z) with the constant coupled mass matrix
  [[m_myy, m_myz], [m_myz, m_mzz]] = [[1.9, 0.3], [0.3, 1.3]].
  Master 1: a hinge, rotor inertia 1.7 kg m^2 about its axis (COM on the axis).
  Master 2: carriage (0.6 kg) on a slide along world y carrying a slider (1.3 kg) on a slide whose axis
  u = (0, 3, 4 sqrt 10)/13 makes cos(theta) = 3/13 with y, so M = [[0.6 + 1.3, 1.3 cos], [1.3 cos, 1.3]].
  No damping, no armature, no gravity. See README.md.
-->
<mujoco model="masters002">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>

  <default>
    <joint damping="0" armature="0" limited="false"/>
    <geom contype="0" conaffinity="0" density="0"/>
    <motor gear="1" ctrllimited="false"/>
  </default>

  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <body name="master1" pos="0 -0.4 0">
      <joint name="master1_x" type="hinge" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1.7 1 1"/>
      <geom type="cylinder" fromto="-0.02 0 0 0.02 0 0" size="0.06" rgba="0.2 0.5 0.9 1"/>
      <geom type="box" pos="0 0 0.08" size="0.01 0.01 0.05" rgba="0.9 0.9 0.9 1"/>
    </body>
    <body name="master2_carriage" pos="0 0 0">
      <joint name="master2_y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="0.6" diaginertia="1e-3 1e-3 1e-3"/>
      <geom type="box" size="0.05 0.05 0.02" rgba="0.2 0.8 0.4 1"/>
      <body name="master2_slider" pos="0 0 0.05">
        <joint name="master2_z" type="slide" axis="0 3 12.649110640673518"/>
        <inertial pos="0 0 0" mass="1.3" diaginertia="1e-3 1e-3 1e-3"/>
        <geom type="box" size="0.03 0.03 0.03" rgba="0.9 0.4 0.2 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="master1_x" joint="master1_x"/>
    <motor name="master2_y" joint="master2_y"/>
    <motor name="master2_z" joint="master2_z"/>
  </actuator>

  <custom>
    <text name="port:m1" data="joint master1_x"/>
    <text name="port:m2" data="joint master2_y master2_z"/>
    <text name="port:master" data="joint master1_x master2_y master2_z"/>
  </custom>
</mujoco>
