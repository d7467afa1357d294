<!--
  Crank + elbow drive sector (Cavusoglu's body "df"): 0.1906 kg, COM 0.0527 m above the shoulder (on the
  side opposite the crank arm, which points down along the lower arm). The published inertias
  (7.11 / 0.629 / 6.246e-4) are about the shoulder point; here moved to the COM (- m l6^2 = 5.29351474e-4
  on the two transverse axes); the forward one (0.95248526e-4) is raised to 1.19e-4 for the triangle
  inequality (no effect at home). Frame at home: x forward, y lateral (the joint axis), z vertical (axial).
-->
<mujoco>
  <inertial pos="0 0 0.0527" mass="0.1906" diaginertia="1.19e-4 1.81648526e-4 0.629e-4"/>
  <geom type="capsule" fromto="0 -0.012 0 0 -0.012 -0.0325" size="0.005" rgba="0.3 0.3 0.3 1"/>
  <geom type="box" pos="0 -0.012 0.05" size="0.03 0.006 0.025" rgba="0.3 0.3 0.3 1"/>
</mujoco>
