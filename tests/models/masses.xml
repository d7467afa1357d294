<!-- Two decoupled DOFs: a vertical slide (mass 1.2 kg + armature 0.3, damping 2.5, spring 40 N/m about
     springref 0.2, under gravity) and a hinge rotor (Ixx 0.02 + armature 0.005 kg m^2, damping 0.3,
     spring 4 N m/rad about springref 0.1; COM on the axis). Z = 1.5 s + 2.5 + 40/s and 0.025 s + 0.3 + 4/s. -->
<mujoco model="masses">
  <compiler angle="radian"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="cart">
      <joint name="x" type="slide" axis="0 0 1" damping="2.5" stiffness="40" springref="0.2" armature="0.3"/>
      <inertial pos="0 0 0" mass="1.2" diaginertia="0.01 0.01 0.01"/>
    </body>
    <body name="rotor" pos="0.5 0 0">
      <joint name="h" type="hinge" axis="1 0 0" damping="0.3" stiffness="4" springref="0.1" armature="0.005"/>
      <inertial pos="0 0 0" mass="2" diaginertia="0.02 0.03 0.03"/>
    </body>
  </worldbody>
  <keyframe>
    <key name="loaded" qpos="0.05 0.4"/>
  </keyframe>
  <custom>
    <text name="port:hand" data="joint x"/>
    <text name="port:knob" data="joint h"/>
    <text name="port:both" data="joint x h"/>
  </custom>
</mujoco>
