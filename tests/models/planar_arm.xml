<!-- Two-link arm in the horizontal plane (hinges about z, so gravity does no work). Link 1: l1 = 0.4,
     mass 1.5 at c1 = 0.2, Izz 0.02 about its COM; link 2: l2 = 0.3, mass 0.8 at c2 = 0.12, Izz 0.006.
     Armature 0.01 / 0.004, damping 0.2 / 0.1, joint springs 3 / 1.5 N m/rad. Site "tip" at the end of
     link 2. -->
<mujoco model="planar_arm">
  <compiler angle="radian"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link1">
      <joint name="j1" type="hinge" axis="0 0 1" armature="0.01" damping="0.2" stiffness="3"/>
      <inertial pos="0.2 0 0" mass="1.5" diaginertia="0.001 0.02 0.02"/>
      <body name="link2" pos="0.4 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" armature="0.004" damping="0.1" stiffness="1.5"/>
        <inertial pos="0.12 0 0" mass="0.8" diaginertia="0.0005 0.006 0.006"/>
        <site name="tip" pos="0.3 0 0"/>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="bent" qpos="0.3 0.9"/>
  </keyframe>
  <custom>
    <text name="port:tip" data="site tip x y"/>
    <text name="port:tipx" data="site tip x"/>
    <text name="port:joints" data="joint j1 j2"/>
  </custom>
</mujoco>
