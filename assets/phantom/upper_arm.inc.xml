<!--
  Upper arm + counter-mass (Cavusoglu's body "be"): 0.2359 kg, COM 0.0368 m behind the shoulder. The
  published inertias (11.09 / 10.06 / 0.591e-4) are about the shoulder point (his mass matrix has no
  m l5^2 term); here they are moved to the COM (- m l5^2 = 3.19465216e-4 on the two transverse axes) and
  the axial one is raised from 0.591e-4 to 1.04e-4 to satisfy the triangle inequality (no effect at home).
  Frame at home: x along the arm (axial), y lateral (the joint axis), z vertical.
-->
<mujoco>
  <inertial pos="-0.0368 0 0" mass="0.2359" diaginertia="1.04e-4 7.89534784e-4 6.86534784e-4"/>
  <geom type="capsule" fromto="-0.06 0.012 0 0.215 0.012 0" size="0.008" rgba="0.75 0.75 0.78 1"/>
  <geom type="cylinder" fromto="-0.075 0.012 0 -0.055 0.012 0" size="0.02" rgba="0.3 0.3 0.3 1"/>
</mujoco>
