<!-- A slider-crank in the vertical x-z plane closed by a connect equality: crank (hinge j1 about -y,
     r = 0.1, 0.5 kg, COM at r/2), rod (hinge j2, L = 0.3, 0.4 kg, COM at L/2), slider (0.2 kg) on a
     horizontal slide xs at z = 0; gravity -z. One DOF; along the crank angle th the potential energy is
     V = (0.5 + 0.4) g (r/2) sin th. A linear coupling x_b = 2 x_a (joint equality) on two more slides. -->
<mujoco model="slider_crank">
  <compiler angle="radian"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="crank">
      <joint name="j1" type="hinge" axis="0 -1 0" damping="0.05"/>
      <inertial pos="0.05 0 0" mass="0.5" diaginertia="1e-4 5e-4 5e-4"/>
      <body name="rod" pos="0.1 0 0">
        <joint name="j2" type="hinge" axis="0 -1 0" damping="0.02"/>
        <inertial pos="0.15 0 0" mass="0.4" diaginertia="1e-4 3e-3 3e-3"/>
      </body>
    </body>
    <body name="slider" pos="0.4 0 0">
      <joint name="xs" type="slide" axis="1 0 0" damping="0.3"/>
      <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
    </body>
    <body name="a" pos="0 1 0">
      <joint name="xa" type="slide" axis="1 0 0" damping="0.4"/>
      <inertial pos="0 0 0" mass="0.3" diaginertia="1e-4 1e-4 1e-4"/>
    </body>
    <body name="b" pos="0 1.2 0">
      <joint name="xb" type="slide" axis="1 0 0" damping="0.1"/>
      <inertial pos="0 0 0" mass="0.5" diaginertia="1e-4 1e-4 1e-4"/>
    </body>
  </worldbody>
  <equality>
    <connect name="loop" body1="rod" body2="slider" anchor="0.3 0 0"/>
    <joint name="gear" joint1="xb" joint2="xa" polycoef="0 2 0 0 0"/>
  </equality>
  <actuator>
    <motor name="drive" joint="j1"/>
  </actuator>
  <custom>
    <text name="port:crank" data="joint j1"/>
    <text name="port:a" data="joint xa"/>
    <text name="port:b" data="joint xb"/>
  </custom>
</mujoco>
