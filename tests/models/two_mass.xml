<!-- Masses 0.7 and 1.1 kg on slides along x, joined by a fixed tendon x1 - x2 with stiffness 200 N/m
     and damping 3 N s/m; joint damping 0.2 on x1. Port on x1 only:
     Z = 0.7 s + 0.2 + (3 + 200/s) 1.1 s / (1.1 s + 3 + 200/s). -->
<mujoco model="two_mass">
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>
  <worldbody>
    <body name="m1">
      <joint name="x1" type="slide" axis="1 0 0" damping="0.2"/>
      <inertial pos="0 0 0" mass="0.7" diaginertia="1e-3 1e-3 1e-3"/>
    </body>
    <body name="m2" pos="0 0.2 0">
      <joint name="x2" type="slide" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="1.1" diaginertia="1e-3 1e-3 1e-3"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="link" stiffness="200" damping="3">
      <joint joint="x1" coef="1"/>
      <joint joint="x2" coef="-1"/>
    </fixed>
  </tendon>
  <custom>
    <text name="port:hand" data="joint x1"/>
  </custom>
</mujoco>
