<!--
  Lower arm (Cavusoglu's body "a"): 0.0202 kg uniform rod of l2 = 0.170 m hanging from the elbow, inertias
  about its COM 0.4864e-4 (transverse) and 0.001843e-4 (axial). Sites: the coupler pin l3 = 0.0325 m
  below the elbow and the end-effector tip.
-->
<mujoco>
  <inertial pos="0 0 -0.085" mass="0.0202" diaginertia="0.4864e-4 0.4864e-4 0.001843e-4"/>
  <geom type="capsule" fromto="0 0 0 0 0 -0.170" size="0.005" rgba="0.75 0.75 0.78 1"/>
  <site name="coupler_pin" pos="0 0 -0.0325" size="0.003" rgba="0 1 0 1"/>
  <site name="tip" pos="0 0 -0.170" size="0.006" rgba="1 0.2 0.2 1"/>
</mujoco>
