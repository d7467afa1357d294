<!-- Locking cases: three slides j1, j2, j3 (masses 1, 2, 3 kg, damping 0.1 each); a tendon spring
     j1 + j2 (60 N/m, springlength 0.05); a tendon equality j1 + 2 j3 = 0.1; a keyframe; a hinge hb on
     body "b" whose COM-free child "c" is also pinned to the world by a connect (redundant with hb);
     a body "two" with joints k1, k2 in that order. -->
<mujoco model="locking">
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>
  <default>
    <joint type="slide" axis="1 0 0" damping="0.1"/>
  </default>
  <worldbody>
    <body name="s1"><joint name="j1"/><inertial pos="0 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/></body>
    <body name="s2" pos="0 0.2 0"><joint name="j2"/><inertial pos="0 0 0" mass="2" diaginertia="1e-3 1e-3 1e-3"/></body>
    <body name="s3" pos="0 0.4 0"><joint name="j3"/><inertial pos="0 0 0" mass="3" diaginertia="1e-3 1e-3 1e-3"/></body>
    <body name="b" pos="0 1 0">
      <joint name="hb" type="hinge" axis="0 0 1"/>
      <inertial pos="0.1 0 0" mass="0.5" diaginertia="1e-3 1e-3 1e-3"/>
      <body name="c" pos="0.2 0 0"><inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/></body>
    </body>
    <body name="two" pos="0 2 0">
      <joint name="k1"/>
      <joint name="k2" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="spring" stiffness="60" springlength="0.05">
      <joint joint="j1" coef="1"/>
      <joint joint="j2" coef="1"/>
    </fixed>
    <fixed name="tie">
      <joint joint="j1" coef="1"/>
      <joint joint="j3" coef="2"/>
    </fixed>
  </tendon>
  <equality>
    <tendon name="tie" tendon1="tie" polycoef="0.1 0 0 0 0"/>
    <connect name="pin" body1="b" anchor="0 0 0"/>
  </equality>
  <actuator>
    <motor name="m1" joint="j1"/>
    <motor name="m2" joint="j2"/>
  </actuator>
  <sensor>
    <jointpos name="p1" joint="j1"/>
  </sensor>
  <keyframe>
    <key name="home" qpos="0.3 0 -0.1 0 0 0" ctrl="0 1.5"/>
  </keyframe>
  <custom>
    <text name="port:j2" data="joint j2"/>
  </custom>
</mujoco>
