<!-- A PR2-like 7-DoF right arm carrying a box (GrBAL's arm): timestep 0.02 (frame skip 1, control dt
     0.02 s), no gravity, Euler, 20 solver iterations; joint damping 10/10/0.1/1/0.1/0.1/0.1 and armature
     0.04; 7 motors with ctrlrange +-1 and gear 1. The box (half-sizes .05 x .05 x .025, density 1000,
     0.5 kg) is rigidly attached 0.15 m in front of the palm; a force on it (envs::perturb::ObjectForce)
     is the load. The target rides 3 non-colliding slide joints (refs .1 -.1 -.1). -->
<mujoco model="arm_7dof">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option gravity="0 0 0" integrator="Euler" iterations="20" timestep="0.02"/>
  <default>
    <joint armature="0.04" damping="1" limited="true"/>
    <geom conaffinity="0" condim="1" contype="0" density="300" friction=".8 .1 .1" margin="0.002"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="1"/>
  </default>
  <worldbody>
    <light diffuse=".5 .5 .5" dir="0 0 -1" pos="0 0 3"/>
    <geom conaffinity="1" contype="1" name="table" pos="0 0.5 -0.325" rgba="0.9 0.9 0.9 1" size="1 1 0.1" type="plane"/>
    <body name="r_shoulder_pan_link" pos="0 -0.6 0">
      <geom name="e1" pos="-0.06 0.05 0.2" rgba="0.6 0.6 0.6 1" size="0.05" type="sphere"/>
      <geom name="e2" pos=" 0.06 0.05 0.2" rgba="0.6 0.6 0.6 1" size="0.05" type="sphere"/>
      <geom name="sp" fromto="0 0 -0.4 0 0 0.2" size="0.1" type="capsule"/>
      <joint axis="0 0 1" damping="10" name="r_shoulder_pan_joint" pos="0 0 0" range="-2.2854 1.714602" type="hinge"/>
      <body name="r_shoulder_lift_link" pos="0.1 0 0">
        <geom name="sl" fromto="0 -0.1 0 0 0.1 0" size="0.1" type="capsule"/>
        <joint axis="0 1 0" damping="10" name="r_shoulder_lift_joint" pos="0 0 0" range="-0.5236 1.3963" type="hinge"/>
        <body name="r_upper_arm_roll_link" pos="0 0 0">
          <geom name="uar" fromto="-0.1 0 0 0.1 0 0" size="0.02" type="capsule"/>
          <joint axis="1 0 0" damping="0.1" name="r_upper_arm_roll_joint" pos="0 0 0" range="-1.5 1.7" type="hinge"/>
          <body name="r_upper_arm_link" pos="0 0 0">
            <geom name="ua" fromto="0 0 0 0.4 0 0" size="0.06" type="capsule"/>
            <body name="r_elbow_flex_link" pos="0.4 0 0">
              <geom name="ef" fromto="0 -0.02 0 0.0 0.02 0" size="0.06" type="capsule"/>
              <joint axis="0 1 0" damping="1" name="r_elbow_flex_joint" pos="0 0 0" range="-2.3213 0" type="hinge"/>
              <body name="r_forearm_roll_link" pos="0 0 0">
                <geom name="fr" fromto="-0.1 0 0 0.1 0 0" size="0.02" type="capsule"/>
                <joint axis="1 0 0" damping="0.1" name="r_forearm_roll_joint" pos="0 0 0" range="-1.5 1.5" type="hinge"/>
                <body name="r_forearm_link" pos="0 0 0">
                  <geom name="fa" fromto="0 0 0 0.291 0 0" size="0.05" type="capsule"/>
                  <body name="r_wrist_flex_link" pos="0.321 0 0">
                    <geom name="wf" fromto="0 -0.02 0 0 0.02 0" size="0.01" type="capsule"/>
                    <joint axis="0 1 0" damping="0.1" name="r_wrist_flex_joint" pos="0 0 0" range="-1.094 0" type="hinge"/>
                    <body name="r_wrist_roll_link" pos="0 0 0">
                      <joint axis="1 0 0" damping="0.1" name="r_wrist_roll_joint" pos="0 0 0" range="-1.5 1.5" type="hinge"/>
                      <geom name="palm" fromto="0 -0.1 0. 0.0 +0.1 0" size="0.02" type="capsule"/>
                      <geom name="finger_l" fromto="0 -0.1 0. 0.1 -0.1 0" size="0.02" type="capsule"/>
                      <geom name="finger_r" fromto="0 +0.1 0. 0.1 +0.1 0." size="0.02" type="capsule"/>
                      <body name="object" pos="0.15 0 0">
                        <geom density="1000" name="object" rgba="0.9 0.3 0.2 1" size="0.05 0.05 0.025" type="box"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="target" pos="0 0 0">
      <joint armature="0" axis="1 0 0" damping="0" limited="false" name="target_x" ref=".1" type="slide"/>
      <joint armature="0" axis="0 1 0" damping="0" limited="false" name="target_y" ref="-.1" type="slide"/>
      <joint armature="0" axis="0 0 1" damping="0" limited="false" name="target_z" ref="-.1" type="slide"/>
      <geom name="target" rgba="0.2 0.8 0.2 0.6" size="0.03" type="sphere"/>
    </body>
  </worldbody>
  <keyframe>
    <!-- GrBAL's reset: every arm joint at 0.5 rad, the (fixed) goal at qpos 0.3 0.15 0. -->
    <key name="init" qpos="0.5 0.5 0.5 0.5 0.5 0.5 0.5 0.3 0.15 0"/>
  </keyframe>
  <actuator>
    <motor joint="r_shoulder_pan_joint" name="r_shoulder_pan"/>
    <motor joint="r_shoulder_lift_joint" name="r_shoulder_lift"/>
    <motor joint="r_upper_arm_roll_joint" name="r_upper_arm_roll"/>
    <motor joint="r_elbow_flex_joint" name="r_elbow_flex"/>
    <motor joint="r_forearm_roll_joint" name="r_forearm_roll"/>
    <motor joint="r_wrist_flex_joint" name="r_wrist_flex"/>
    <motor joint="r_wrist_roll_joint" name="r_wrist_roll"/>
  </actuator>
</mujoco>
