<!-- Half-cheetah on a flat floor (GrBAL's disabled-joint tasks). -->
<mujoco model="half_cheetah">
  <include file="cheetah_common.xml"/>
  <worldbody>
    <light cutoff="100" diffuse="1 1 1" dir="-0 0 -1.3" directional="true" exponent="1" pos="0 0 1.3" specular=".1 .1 .1"/>
    <geom conaffinity="1" condim="3" material="MatPlane" name="floor" pos="0 0 0" rgba="0.8 0.9 0.8 1" size="40 40 40" type="plane"/>
    <include file="cheetah_body.xml"/>
  </worldbody>
</mujoco>
