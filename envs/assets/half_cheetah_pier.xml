<!-- Half-cheetah on a pier of 8 floating blocks: each block rides a vertical spring slide joint
     (range +-0.15 m, stiffness 150, mass 10), its top at z = 0.1 at rest; gravcomp="1" is the water
     holding it up, so it sinks only under the cheetah. The floor does not collide,
     so the cheetah stands only on blocks. Per-block damping and friction are set at run time
     (envs::perturb::PierBlocks). Blocks are defined first, so qpos starts with the 8 block joints. -->
<mujoco model="half_cheetah_pier">
  <include file="cheetah_common.xml"/>
  <worldbody>
    <light cutoff="100" diffuse="1 1 1" dir="-0 0 -1.3" directional="true" exponent="1" pos="0 0 1.3" specular=".1 .1 .1"/>
    <geom conaffinity="0" contype="0" condim="3" material="MatPlane" name="floor" pos="0 0 -0.1" rgba="0.3 0.4 0.8 1" size="80 40 40" type="plane"/>
    <body gravcomp="1" name="block_0" pos="-8 0 0.05">
      <joint name="block_0" type="slide" axis="0 0 1" limited="true" range="-0.15 0.15" stiffness="150" springref="0" damping="0" armature="0"/>
      <geom name="block_0" type="box" size="5.999 1 0.05" mass="10" contype="2" conaffinity="1" condim="3" friction=".4 .1 .1" rgba="0.35 0.45 0.6 1"/>
    </body>
    <body gravcomp="1" name="block_1" pos="0 0 0.05">
      <joint name="block_1" type="slide" axis="0 0 1" limited="true" range="-0.15 0.15" stiffness="150" springref="0" damping="0" armature="0"/>
      <geom name="block_1" type="box" size="1.999 1 0.05" mass="10" contype="2" conaffinity="1" condim="3" friction=".4 .1 .1" rgba="0.40 0.45 0.6 1"/>
    </body>
    <body gravcomp="1" name="block_2" pos="4 0 0.05">
      <joint name="block_2" type="slide" axis="0 0 1" limited="true" range="-0.15 0.15" stiffness="150" springref="0" damping="0" armature="0"/>
      <geom name="block_2" type="box" size="1.999 1 0.05" mass="10" contype="2" conaffinity="1" condim="3" friction=".4 .1 .1" rgba="0.45 0.45 0.6 1"/>
    </body>
    <body gravcomp="1" name="block_3" pos="8 0 0.05">
      <joint name="block_3" type="slide" axis="0 0 1" limited="true" range="-0.15 0.15" stiffness="150" springref="0" damping="0" armature="0"/>
      <geom name="block_3" type="box" size="1.999 1 0.05" mass="10" contype="2" conaffinity="1" condim="3" friction=".4 .1 .1" rgba="0.50 0.45 0.6 1"/>
    </body>
    <body gravcomp="1" name="block_4" pos="12 0 0.05">
      <joint name="block_4" type="slide" axis="0 0 1" limited="true" range="-0.15 0.15" stiffness="150" springref="0" damping="0" armature="0"/>
      <geom name="block_4" type="box" size="1.999 1 0.05" mass="10" contype="2" conaffinity="1" condim="3" friction=".4 .1 .1" rgba="0.55 0.45 0.6 1"/>
    </body>
    <body gravcomp="1" name="block_5" pos="16 0 0.05">
      <joint name="block_5" type="slide" axis="0 0 1" limited="true" range="-0.15 0.15" stiffness="150" springref="0" damping="0" armature="0"/>
      <geom name="block_5" type="box" size="1.999 1 0.05" mass="10" contype="2" conaffinity="1" condim="3" friction=".4 .1 .1" rgba="0.60 0.45 0.6 1"/>
    </body>
    <body gravcomp="1" name="block_6" pos="20 0 0.05">
      <joint name="block_6" type="slide" axis="0 0 1" limited="true" range="-0.15 0.15" stiffness="150" springref="0" damping="0" armature="0"/>
      <geom name="block_6" type="box" size="1.999 1 0.05" mass="10" contype="2" conaffinity="1" condim="3" friction=".4 .1 .1" rgba="0.65 0.45 0.6 1"/>
    </body>
    <body gravcomp="1" name="block_7" pos="42 0 0.05">
      <joint name="block_7" type="slide" axis="0 0 1" limited="true" range="-0.15 0.15" stiffness="150" springref="0" damping="0" armature="0"/>
      <geom name="block_7" type="box" size="19.999 1 0.05" mass="10" contype="2" conaffinity="1" condim="3" friction=".4 .1 .1" rgba="0.70 0.45 0.6 1"/>
    </body>
    <include file="cheetah_body.xml"/>
  </worldbody>
</mujoco>
