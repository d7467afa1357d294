<!--
  Rehab-like slave: the parts shared by model.xml (2 DOF) and rehab_1dof.xml (first joint only).
  Settings, per-joint parameters (default classes named after the joints), the fixed world (table,
  base), the first motor and the base port. Every number is an estimate; sources: README.md.
-->
<mujoco>
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81">
    <flag gravity="enable" contact="enable"/>
  </option>

  <default>
    <!-- every joint axis is vertical: the arm moves in the horizontal plane -->
    <!-- dry friction 0.15 N m per motor joint (estimate); stiff end stops (solreflimit/solimplimit) -->
    <joint type="hinge" axis="0 0 1" damping="0.1" frictionloss="0.15" armature="0.01" limited="true"
           solreflimit="0.002 1" solimplimit="0.95 0.99 0.001"/>
    <geom contype="0" conaffinity="0" group="1" density="0"/>
    <motor gear="1" ctrllimited="true" ctrlrange="-15 15"/>
    <default class="q1">
      <joint range="-1.2 1.2"/>
    </default>
    <default class="q2">
      <joint range="-1.2 1.2"/>
    </default>
    <default class="passive">
      <joint damping="0" frictionloss="0" armature="0" range="-1.4 1.4"/>
    </default>
    <default class="closure">
      <equality solref="0.005 1" solimp="0.9999 0.9999 0.001 0.5 2"/>
    </default>
  </default>

  <worldbody>
    <light pos="0.2 0.2 1.2" dir="0 0 -1"/>
    <geom name="table" type="box" pos="0.15 0.15 -0.12" size="0.35 0.35 0.01" rgba="0.55 0.45 0.35 1"/>
    <geom name="base" type="cylinder" fromto="0 0 -0.11 0 0 -0.03" size="0.06" rgba="0.15 0.15 0.15 1"/>
    <site name="base_axis" pos="0 0 0" size="0.005" rgba="1 1 1 1"/>
  </worldbody>

  <actuator>
    <motor name="m1" class="q1" joint="q1"/>
  </actuator>

  <custom>
    <text name="port:base" data="joint q1"/>
    <!-- hardware (teleop.hardware), every figure an estimate (README.md): encoder counts per motor
         turn, gear ratio, continuous joint torque (N m), thermal time constant (s) -->
    <text name="hardware:q1" data="counts 4096 ratio 5 continuous 6.0 thermal 30 electrical 0.0003"/>
    <text name="hardware:q2" data="counts 4096 ratio 5 continuous 6.0 thermal 30 electrical 0.0003"/>
  </custom>
</mujoco>
