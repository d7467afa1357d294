<!--
  Rehab-like slave, first joint only (paper 001's experiment: the joint about the vertical, the other
  locked). The variant "1dof" of model.xml, built from the same parts: the crank joint q2 is REMOVED
  (the crank welded to the base at home, as the crank motor's position loop holds it), so the forearm
  translates without rotating while the passive joints follow q1 through the two closures, now
  q1 + p_elbow = 0 and p_coupler - q1 = 0. One DOF: Z(s) = M s + B with M = 0.1375 kg m^2 (armature
  included) and B = 0.1 N m s/rad (README.md). tests/test_assets.py checks that this file compiles to
  exactly teleop.models.derive_variant(model.xml, "1dof").
-->
<mujoco model="rehab_1dof">
  <include file="common.inc.xml"/>

  <worldbody>
    <body name="link1">
      <joint name="q1" class="q1"/>
      <include file="link1.inc.xml"/>
      <body name="forearm" pos="0.30 0 0">
        <joint name="p_elbow" class="passive"/>
        <include file="forearm.inc.xml"/>
      </body>
    </body>
    <body name="crank">
      <include file="crank.inc.xml"/>
      <body name="coupler" pos="0 0.06 0">
        <joint name="p_coupler" class="passive"/>
        <include file="coupler.inc.xml"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="closure_forearm">
      <joint joint="q1" coef="1"/>
      <joint joint="p_elbow" coef="1"/>
    </fixed>
    <fixed name="closure_coupler">
      <joint joint="p_coupler" coef="1"/>
      <joint joint="q1" coef="-1"/>
    </fixed>
  </tendon>

  <equality>
    <tendon name="closure_forearm" class="closure" tendon1="closure_forearm"/>
    <tendon name="closure_coupler" class="closure" tendon1="closure_coupler"/>
  </equality>
</mujoco>
