<!--
  Paper 002 peg-in-hole slave above a planar fixture: a 2-D slot extruded in x, 20.6 mm wide
  (0.3 mm clearance per side for the 20 mm peg), 40 mm deep, mouth at z = 0, edges rounded with R = 1.5 mm
  (capsules along x). Only peg-vs-fixture contacts exist (explicit pairs; every geom has
  contype = conaffinity = 0). See README.md.
-->
<mujoco model="peg_in_hole">
  <include file="slave_arc.inc.xml"/>

  <default>
    <default class="fixture">
      <geom type="box" rgba="0.35 0.45 0.55 1"/>
    </default>
    <default class="peg_contact">
      <pair condim="3" friction="0.3 0.3 0.005 0.0001 0.0001" solref="0.01 1" solreffriction="1.2 1" solimp="0.95 0.99 0.0005"/>
    </default>
  </default>

  <worldbody>
    <!-- half width w = 0.0103, fillet R = 0.0015, depth D = 0.04, wall thickness 0.04, extrusion +-0.03 -->
    <geom name="wall_left_low" class="fixture" pos="0 -0.0303 -0.02075" size="0.03 0.02 0.01925"/>
    <geom name="wall_left_top" class="fixture" pos="0 -0.03105 -0.00075" size="0.03 0.01925 0.00075"/>
    <geom name="edge_left" class="fixture" type="capsule" fromto="-0.03 -0.0118 -0.0015 0.03 -0.0118 -0.0015"
          size="0.0015"/>
    <geom name="wall_right_low" class="fixture" pos="0 0.0303 -0.02075" size="0.03 0.02 0.01925"/>
    <geom name="wall_right_top" class="fixture" pos="0 0.03105 -0.00075" size="0.03 0.01925 0.00075"/>
    <geom name="edge_right" class="fixture" type="capsule" fromto="-0.03 0.0118 -0.0015 0.03 0.0118 -0.0015"
          size="0.0015"/>
    <geom name="floor" class="fixture" pos="0 0 -0.045" size="0.03 0.0503 0.005"/>
    <site name="hole_mouth" pos="0 0 0" size="0.002"/>
  </worldbody>

  <!-- the friction reference while every contact sticks (slip below 1 mm/s): solreffriction 0.02 1
       (README: a stuck wedge does not creep; a sliding contact keeps the soft reference above) -->
  <custom>
    <numeric name="contact:stick" data="0.02 1 0.001"/>
  </custom>

  <contact>
    <pair class="peg_contact" geom1="peg" geom2="wall_left_low"/>
    <pair class="peg_contact" geom1="peg" geom2="wall_left_top"/>
    <pair class="peg_contact" geom1="peg" geom2="edge_left"/>
    <pair class="peg_contact" geom1="peg" geom2="wall_right_low"/>
    <pair class="peg_contact" geom1="peg" geom2="wall_right_top"/>
    <pair class="peg_contact" geom1="peg" geom2="edge_right"/>
    <pair class="peg_contact" geom1="peg" geom2="floor"/>
  </contact>
</mujoco>
