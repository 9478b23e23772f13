<!-- Half-cheetah on a height field. The terrain profile is written at run time (envs::perturb::Terrain):
     500 columns over x in [-50, 50] m (0.2004 m apart), constant in y; elevation = data * 4 m, so a
     profile of height H is stored as data = profile * H / 4. -->
<mujoco model="half_cheetah_slope">
  <include file="cheetah_common.xml"/>
  <asset>
    <hfield name="terrain" nrow="4" ncol="500" size="50 5 4 0.1"/>
  </asset>
  <worldbody>
    <light cutoff="100" diffuse="1 1 1" dir="-0 0 -1.3" directional="true" exponent="1" pos="0 0 1.3" specular=".1 .1 .1"/>
    <geom conaffinity="1" condim="3" hfield="terrain" name="floor" pos="0 0 0" rgba="0.8 0.9 0.8 1" type="hfield"/>
    <include file="cheetah_body.xml"/>
  </worldbody>
</mujoco>
