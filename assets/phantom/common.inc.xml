<!--
  Phantom Premium 1.5A-like master: the parts shared by model.xml (3 DOF) and phantom_1dof.xml (yaw
  only). Settings, per-joint parameters (default classes named after the joints), the fixed world
  (stand, shoulder site), the yaw motor and the yaw port. Sources of every number: README.md.
-->
<mujoco>
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81">
    <flag gravity="enable" contact="enable"/>
  </option>

  <default>
    <!-- every hinge turns about -y (positive = elevation / forward swing) unless its class says else -->
    <!-- dry friction 0.01 N m per motor joint (estimate); stiff end stops (solreflimit/solimplimit) -->
    <joint type="hinge" axis="0 -1 0" damping="5e-4" frictionloss="0.01" limited="true"
           solreflimit="0.002 1" solimplimit="0.95 0.99 0.001"/>
    <geom contype="0" conaffinity="0" group="1" density="0"/>
    <motor gear="1" ctrllimited="true"/>
    <default class="q1">
      <joint axis="0 0 1" range="-0.79 0.79" armature="1.91e-4"/>
      <motor ctrlrange="-1.716 1.716"/>
    </default>
    <default class="q2">
      <joint range="-0.46 0.88" armature="1.355e-4"/>
      <motor ctrlrange="-1.445 1.445"/>
    </default>
    <default class="q3">
      <joint range="-0.20 0.32" armature="1.355e-4"/>
      <motor ctrlrange="-1.445 1.445"/>
    </default>
    <default class="passive">
      <joint damping="0" frictionloss="0" armature="0" range="-1.3 1.3"/>
    </default>
    <default class="closure">
      <equality solref="0.005 1" solimp="0.9999 0.9999 0.001 0.5 2"/>
    </default>
  </default>

  <worldbody>
    <light pos="0.3 -0.5 0.8" dir="-0.3 0.5 -0.8"/>
    <geom name="stand" type="cylinder" fromto="0 0 -0.30 0 0 -0.08" size="0.05" rgba="0.15 0.15 0.15 1"/>
    <site name="shoulder" pos="0 0 0" size="0.004" rgba="1 1 1 1"/>
  </worldbody>

  <actuator>
    <motor name="m1" class="q1" joint="q1"/>
  </actuator>

  <custom>
    <text name="port:yaw" data="joint q1"/>
    <!-- hardware (teleop.hardware): encoder counts per motor turn (1024 lines, quadrature), capstan
         ratio, continuous joint torque (N m) and winding thermal time constant (s); README.md -->
    <text name="hardware:q1" data="counts 4096 ratio 13.3 continuous 0.380 thermal 12.4 electrical 0.0001"/>
    <text name="hardware:q2" data="counts 4096 ratio 11.2 continuous 0.320 thermal 12.4 electrical 0.0001"/>
    <text name="hardware:q3" data="counts 4096 ratio 11.2 continuous 0.320 thermal 12.4 electrical 0.0001"/>
  </custom>
</mujoco>
