<!-- A carriage (0.6 kg) on a slide along y carrying a slider (1.3 kg) on a slide tilted in the y-z plane,
     axis (0, 0.28, 0.96): M = [[1.9, 0.364], [0.364, 1.3]]. Joint damping 0.4 and 0.7; a fixed tendon
     y - 2 u with stiffness 30 N/m and damping 0.5 N s/m: K = 30 c c^T, B = diag(0.4, 0.7) + 0.5 c c^T,
     c = (1, -2). No gravity. -->
<mujoco model="coupled_slides">
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>
  <worldbody>
    <body name="carriage">
      <joint name="y" type="slide" axis="0 1 0" damping="0.4"/>
      <inertial pos="0 0 0" mass="0.6" diaginertia="1e-3 1e-3 1e-3"/>
      <body name="slider">
        <joint name="u" type="slide" axis="0 0.28 0.96" damping="0.7"/>
        <inertial pos="0 0 0" mass="1.3" diaginertia="1e-3 1e-3 1e-3"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="spring" stiffness="30" damping="0.5">
      <joint joint="y" coef="1"/>
      <joint joint="u" coef="-2"/>
    </fixed>
  </tendon>
  <custom>
    <text name="port:m2" data="joint y u"/>
  </custom>
</mujoco>
