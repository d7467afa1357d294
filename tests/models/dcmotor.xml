<!-- A rotor (Izz 0.02 kg m^2, damping 0.01) driven by a DC motor with winding inductance (R = 2 ohm,
     K = 0.1 N m/A, L = 0.01 H; its current is an activation state driven by the back-EMF, integrated
     exactly and applied early in the step) and a position servo (kp 3, kv 0.2) with a filtered command.
     At zero voltage: Z = 0.02 s + 0.21 + 3/s + K^2 / (L s + R). -->
<mujoco model="dcmotor">
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>
  <worldbody>
    <body name="rotor">
      <joint name="x" type="hinge" axis="0 0 1" damping="0.01"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.02"/>
    </body>
  </worldbody>
  <actuator>
    <dcmotor name="motor" joint="x" resistance="2" motorconst="0.1" inductance="0.01"/>
    <position name="servo" joint="x" kp="3" kv="0.2" timeconst="0.1"/>
  </actuator>
  <custom>
    <text name="port:shaft" data="joint x"/>
  </custom>
</mujoco>
