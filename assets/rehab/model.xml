<!--
  Rehab-like slave (after the Quanser rehabilitation robot; no datasheet is public, every figure is an
  estimate): a 2-DOF planar table-top arm with a parallelogram linkage and a handle. Parameters and
  sources: README.md; the numbers live in common.inc.xml and the link fragments *.inc.xml, shared with
  rehab_1dof.xml.

  Frame: the arm moves in the horizontal x-y plane, z up; every joint axis is vertical, so gravity does
  no work on the joints. Actuated coordinates (both motors on the base): q1 upper-link angle, q2 forearm
  ABSOLUTE angle (the crank joint, like the Phantom's q3). Home (0, 0): upper link along +x, forearm
  along +y (orthogonal). Handle, relative to the base axis:
    x = l1 cos q1 - l2 sin q2,  y = l1 sin q1 + l2 cos q2,  l1 = 0.30, l2 = 0.35, crank lc = 0.06 m.

  Parallelogram O (base) - E (elbow) - D (coupler pin on the forearm, lc from E) - C (crank end, lc from
  O): base -> link1 (q1) -> forearm (passive p_elbow) and base -> crank (q2) -> coupler (passive
  p_coupler), closed by two linear joint-space constraints (fixed tendons held at their home length 0):
  q1 + p_elbow - q2 = 0  and  q2 + p_coupler - q1 = 0.

  Variant 1dof (paper 001's experiment: the first joint only, the crank motor held) is rehab_1dof.xml;
  the variant:1dof text below defines it, and tests/test_assets.py checks that the file compiles to
  exactly what teleop.models.derive_variant makes of this model.
-->
<mujoco model="rehab">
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
      <joint name="q2" class="q2"/>
      <include file="crank.inc.xml"/>
      <body name="coupler" pos="0 0.06 0">
        <joint name="p_coupler" class="passive"/>
        <include file="coupler.inc.xml"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- forearm absolute angle = crank angle -->
    <fixed name="closure_forearm">
      <joint joint="q1" coef="1"/>
      <joint joint="p_elbow" coef="1"/>
      <joint joint="q2" coef="-1"/>
    </fixed>
    <!-- coupler absolute angle = upper-link angle -->
    <fixed name="closure_coupler">
      <joint joint="q2" coef="1"/>
      <joint joint="p_coupler" coef="1"/>
      <joint joint="q1" coef="-1"/>
    </fixed>
  </tendon>

  <equality>
    <tendon name="closure_forearm" class="closure" tendon1="closure_forearm"/>
    <tendon name="closure_coupler" class="closure" tendon1="closure_coupler"/>
  </equality>

  <actuator>
    <motor name="m2" class="q2" joint="q2"/>
  </actuator>

  <custom>
    <text name="port:joints" data="joint q1 q2"/>
    <text name="port:handle" data="site handle x y"/>
    <text name="variant:1dof" data="lock q2; ports base"/>
  </custom>
</mujoco>
