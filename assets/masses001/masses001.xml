<!--
  Paper 001 (Mendez, Tavakoli, Li), simulation case study: the two masters and the slave are pure masses,
  Z_m1 = M_m1 s, Z_m2 = M_m2 s, Z_s = M_s s (eq. 45), with M_m1 = 0.7, M_m2 = 0.9, M_s = 0.5 kg (Sec. 6).
  Three independent bodies, one slide joint each, no damping, no armature, no gravity. See README.md.
-->
<mujoco model="masses001">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>

  <default>
    <joint type="slide" axis="1 0 0" damping="0" armature="0" limited="false"/>
    <geom type="box" contype="0" conaffinity="0" density="0"/>
    <motor gear="1" ctrllimited="false"/>
  </default>

  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <body name="master1" pos="0 -0.3 0">
      <joint name="master1_x"/>
      <inertial pos="0 0 0" mass="0.7" diaginertia="1e-3 1e-3 1e-3"/>
      <geom size="0.04 0.04 0.04" rgba="0.2 0.5 0.9 1"/>
    </body>
    <body name="master2" pos="0 0 0">
      <joint name="master2_x"/>
      <inertial pos="0 0 0" mass="0.9" diaginertia="1e-3 1e-3 1e-3"/>
      <geom size="0.04 0.04 0.04" rgba="0.2 0.8 0.4 1"/>
    </body>
    <body name="slave" pos="0 0.3 0">
      <joint name="slave_x"/>
      <inertial pos="0 0 0" mass="0.5" diaginertia="1e-3 1e-3 1e-3"/>
      <geom size="0.04 0.04 0.04" rgba="0.9 0.4 0.2 1"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="master1_x" joint="master1_x"/>
    <motor name="master2_x" joint="master2_x"/>
    <motor name="slave_x" joint="slave_x"/>
  </actuator>

  <custom>
    <text name="port:h1" data="joint master1_x"/>
    <text name="port:h2" data="joint master2_x"/>
    <text name="port:e" data="joint slave_x"/>
  </custom>
</mujoco>
