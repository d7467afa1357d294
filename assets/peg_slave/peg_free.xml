<!-- Paper 002 peg-in-hole slave in free space (no fixture): the model the linearization reads. -->
<mujoco model="peg_free">
  <include file="slave.inc.xml"/>
</mujoco>
