<!--
  Phantom Premium 1.5A-like master, yaw only (paper 001's experiment: the first joint, rotating about the
  vertical; the others locked). The variant "1dof" of model.xml, built from the same parts: q2, q3 and
  the two passive parallelogram joints are REMOVED (not held by a stiff loop), so every link is welded
  to the yaw body at the home pose (0, 0, 0) and the model is a single hinge: Z(s) = M s + B with
  M = 3.76448e-3 kg m^2 (armature included) and B = 5e-4 N m s/rad (README.md). tests/test_assets.py
  checks that this file compiles to exactly teleop.models.derive_variant(model.xml, "1dof").
-->
<mujoco model="phantom_1dof">
  <include file="common.inc.xml"/>

  <worldbody>
    <body name="yaw">
      <joint name="q1" class="q1"/>
      <include file="yaw.inc.xml"/>
      <body name="upper_arm">
        <include file="upper_arm.inc.xml"/>
        <body name="lower_arm" pos="0.215 0 0">
          <include file="lower_arm.inc.xml"/>
        </body>
      </body>
      <body name="crank">
        <include file="crank.inc.xml"/>
        <body name="coupler" pos="0 0 -0.0325">
          <include file="coupler.inc.xml"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
