<!--
  Paper 000 (Li, Tavakoli, Huang), case study: three 1-DOF masters modelled as pure masses
  M_m1 = M_m2 = M_m3 = 1.6 kg (eq. 24, Sec. 5). The virtual-object mesh (M_0i, K_mi, K_0i, K_ij, b) is
  software: controllers/virtual_environment.py, not MuJoCo bodies. No damping, no armature, no gravity.
  See README.md.
-->
<mujoco model="masters000">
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
      <inertial pos="0 0 0" mass="1.6" diaginertia="1e-3 1e-3 1e-3"/>
      <geom size="0.04 0.04 0.04" rgba="0.2 0.5 0.9 1"/>
    </body>
    <body name="master2" pos="0 0 0">
      <joint name="master2_x"/>
      <inertial pos="0 0 0" mass="1.6" diaginertia="1e-3 1e-3 1e-3"/>
      <geom size="0.04 0.04 0.04" rgba="0.2 0.8 0.4 1"/>
    </body>
    <body name="master3" pos="0 0.3 0">
      <joint name="master3_x"/>
      <inertial pos="0 0 0" mass="1.6" diaginertia="1e-3 1e-3 1e-3"/>
      <geom size="0.04 0.04 0.04" rgba="0.9 0.4 0.2 1"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="master1_x" joint="master1_x"/>
    <motor name="master2_x" joint="master2_x"/>
    <motor name="master3_x" joint="master3_x"/>
  </actuator>

  <custom>
    <text name="port:h1" data="joint master1_x"/>
    <text name="port:h2" data="joint master2_x"/>
    <text name="port:h3" data="joint master3_x"/>
  </custom>
</mujoco>
