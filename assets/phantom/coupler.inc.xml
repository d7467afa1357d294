<!--
  Coupler (Cavusoglu's body "c"): 0.0249 kg uniform rod of l1 = 0.215 m from the crank end, parallel to
  the upper arm; inertias about its COM 0.959e-4 (transverse) and 0.0051e-4 (axial).
-->
<mujoco>
  <inertial pos="0.1075 0 0" mass="0.0249" diaginertia="0.0051e-4 0.959e-4 0.959e-4"/>
  <geom type="capsule" fromto="0 -0.006 0 0.215 -0.006 0" size="0.003" rgba="0.1 0.1 0.1 1"/>
  <site name="coupler_end" pos="0.215 0 0" size="0.003" rgba="0 0 1 1"/>
</mujoco>
