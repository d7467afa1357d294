<!--
  Phantom Premium 1.5A-like haptic master, 3 actuated DOF. Parameters and sources: README.md; the numbers
  live in common.inc.xml (settings, joints, motors) and the link fragments *.inc.xml, shared with
  phantom_1dof.xml.

  Frame: x forward, y left, z up; the origin is the shoulder point (where the yaw and shoulder axes
  meet). Actuated coordinates: q1 base yaw about +z, q2 upper-arm elevation, q3 lower-arm ABSOLUTE angle
  (the crank joint: the elbow motor sits on the yaw body and drives the lower arm through a
  parallelogram). Home (0, 0, 0): upper arm along +x, lower arm hanging along -z (arms orthogonal). Tip,
  relative to the shoulder point:
    x = cos q1 (l1 cos q2 + l2 sin q3),  y = sin q1 (l1 cos q2 + l2 sin q3),  z = l1 sin q2 - l2 cos q3,
  l1 = 0.215, l2 = 0.170, l3 = 0.0325 m.

  Parallelogram O (shoulder) - E (elbow) - D (coupler pin, l3 below E on the lower arm) - C (crank end,
  l3 below O). The tree cuts it at the pin: yaw -> upper_arm (q2) -> lower_arm (passive p_elbow) and
  yaw -> crank (q3) -> coupler (passive p_coupler), closed by two linear joint-space constraints
  (fixed tendons held at their home length 0):  q2 + p_elbow - q3 = 0  and  q3 + p_coupler - q2 = 0.
  The constraint Jacobian is constant and of full rank 2; q1, q2, q3 parameterize its null space.

  Variant 1dof (paper 001's experiment: yaw only, q2 and q3 locked) is phantom_1dof.xml; the
  variant:1dof text below defines it, and tests/test_assets.py checks that the file compiles to exactly
  what teleop.models.derive_variant makes of this model.
-->
<mujoco model="phantom">
  <include file="common.inc.xml"/>

  <worldbody>
    <body name="yaw">
      <joint name="q1" class="q1"/>
      <include file="yaw.inc.xml"/>
      <body name="upper_arm">
        <joint name="q2" class="q2"/>
        <include file="upper_arm.inc.xml"/>
        <body name="lower_arm" pos="0.215 0 0">
          <joint name="p_elbow" class="passive"/>
          <include file="lower_arm.inc.xml"/>
        </body>
      </body>
      <body name="crank">
        <joint name="q3" class="q3"/>
        <include file="crank.inc.xml"/>
        <body name="coupler" pos="0 0 -0.0325">
          <joint name="p_coupler" class="passive"/>
          <include file="coupler.inc.xml"/>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- lower arm absolute angle = crank angle -->
    <fixed name="closure_lower">
      <joint joint="q2" coef="1"/>
      <joint joint="p_elbow" coef="1"/>
      <joint joint="q3" coef="-1"/>
    </fixed>
    <!-- coupler absolute angle = upper-arm angle -->
    <fixed name="closure_coupler">
      <joint joint="q3" coef="1"/>
      <joint joint="p_coupler" coef="1"/>
      <joint joint="q2" coef="-1"/>
    </fixed>
  </tendon>

  <equality>
    <tendon name="closure_lower" class="closure" tendon1="closure_lower"/>
    <tendon name="closure_coupler" class="closure" tendon1="closure_coupler"/>
  </equality>

  <actuator>
    <motor name="m2" class="q2" joint="q2"/>
    <motor name="m3" class="q3" joint="q3"/>
  </actuator>

  <custom>
    <text name="port:joints" data="joint q1 q2 q3"/>
    <text name="port:tip" data="site tip x y z"/>
    <text name="variant:1dof" data="lock q2 q3 p_elbow p_coupler; ports yaw"/>
  </custom>
</mujoco>
