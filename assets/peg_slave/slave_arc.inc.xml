<!--
  Fragment (included by peg_in_hole.xml): the buildable 3-DOF planar peg-in-hole slave. Paper 002's slave
  mass matrix read with its rotational coordinate as the tip's arc length s = L phi (L = 0.08 m, the
  wrist-to-tip length): in joint coordinates (phi [rad], y, z) the matrix is S M_s S, S = diag(L, 1, 1),
  i.e. 0.1472 kg m^2 about phi, couplings 0.4 and 0.104 kg m. Tree as slave.inc.xml: z carriage (slide
  along world z) -> y carriage (slide along a_y = (0, sqrt 120, 1)/11) -> wrist + peg (hinge about +x at
  the wrist, 80 mm above the peg tip), the wrist body's centre of mass 81 mm from the hinge. Derivation in
  README.md. Gravity on, with hardware data (motors, encoders: estimates, README), so the law compensates
  it and the motors saturate as the scenario's [hardware] table says (default: as the real device).
-->
<mujoco model="peg_slave_arc">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81" cone="elliptic" impratio="1000"/>

  <default>
    <joint damping="0" limited="false"/>
    <geom contype="0" conaffinity="0" density="0"/>
    <motor gear="1" ctrllimited="true"/>
    <default class="carriage">
      <geom type="box" rgba="0.6 0.6 0.65 0.5"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 -0.5 1" dir="0 0.5 -1"/>
    <body name="z_carriage" pos="0 0 0.09">
      <joint name="slave_z" type="slide" axis="0 0 1" armature="0.5"/>
      <inertial pos="0 0 0" mass="9" diaginertia="0.1 0.1 0.1"/>
      <geom class="carriage" pos="0 0 0.06" size="0.04 0.06 0.01"/>
      <body name="y_carriage">
        <joint name="slave_y" type="slide" axis="0 10.954451150103322 1" armature="0.1"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
        <geom class="carriage" pos="0 0 0.035" size="0.03 0.02 0.015"/>
        <body name="peg">
          <joint name="slave_phi" type="hinge" axis="1 0 0" armature="0.02"/>
          <inertial pos="0 0.0208 -0.0784338702347398" mass="5" diaginertia="0.09427744 0.09427744 0.09427744"/>
          <geom name="peg" type="box" pos="0 0 -0.04" size="0.01 0.01 0.04" rgba="0.85 0.65 0.2 1"/>
          <geom type="cylinder" fromto="-0.012 0 0 0.012 0 0" size="0.008" rgba="0.3 0.3 0.3 1"/>
          <site name="wrist" pos="0 0 0" size="0.002"/>
          <site name="peg_tip" pos="0 0 -0.08" size="0.002"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="slave_phi" joint="slave_phi" ctrlrange="-2 2"/>
    <motor name="slave_y" joint="slave_y" ctrlrange="-50 50"/>
    <motor name="slave_z" joint="slave_z" ctrlrange="-300 300"/>
  </actuator>

  <custom>
    <text name="port:slave" data="joint slave_phi slave_y slave_z"/>
    <text name="port:phi" data="joint slave_phi"/>
    <text name="port:yz" data="joint slave_y slave_z"/>
    <text name="hardware:slave_phi" data="counts 4096 ratio 50 continuous 1.5 thermal 30 electrical 0.0003"/>
    <text name="hardware:slave_y" data="counts 4096 ratio 1256.6370614359173 continuous 30 thermal 30 electrical 0.0003"/>
    <text name="hardware:slave_z" data="counts 4096 ratio 1256.6370614359173 continuous 200 thermal 30 electrical 0.0003"/>
  </custom>
</mujoco>
