<!-- A 2 kg slide mass (damping 0.5) with a PID actuator (kp 100, ki 50, kv 5; its integral state is
     driven by the position) and a position servo with a first-order filter on its command (kp 20,
     timeconst 0.05: an activation state that the motion does not drive).
     Z = 2 s + 5.5 + 120/s + 50/s^2. -->
<mujoco model="actuated">
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>
  <worldbody>
    <body name="mass">
      <joint name="x" type="slide" axis="1 0 0" damping="0.5"/>
      <inertial pos="0 0 0" mass="2" diaginertia="0.01 0.01 0.01"/>
    </body>
  </worldbody>
  <actuator>
    <pid name="pid" joint="x" kp="100" ki="50" kv="5"/>
    <position name="servo" joint="x" kp="20" timeconst="0.05"/>
  </actuator>
  <custom>
    <text name="port:hand" data="joint x"/>
  </custom>
</mujoco>
