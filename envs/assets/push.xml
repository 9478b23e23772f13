<!-- Limber's pushing domain (meta-imitation, thesis 7.1.6.2 / B.2.2; Gym's PusherEnv lineage): the
     7-DoF arm of envs/assets/arm_7dof.xml without its box, its palm and fingers colliding, over a
     table with a fixed red target disc. envs::push writes the task's two objects where the
     `objects` marker below is (each a body on two slide joints and a hinge about z, so it moves in the
     table's plane: with gravity off, as in Gym's pusher, the slide joints' damping is the
     sliding friction). Timestep 0.01, 5 per control step (dt 0.05, T = 100 is 5 s); 7 motors,
     ctrlrange +-1 with gear 2: Gym's torques of +-2 for actions in [-1, 1]; the joints' damping is Gym's
     pusher's (1 at the shoulder, 0.1 elsewhere), not arm_7dof.xml's (10 and 1, too slow to reach the
     table within T). Camera `top` looks down on the table for the vision input. -->
<mujoco model="push">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option gravity="0 0 0" integrator="Euler" iterations="20" timestep="0.01"/>
  <visual>
    <global offwidth="256" offheight="256"/>
  </visual>
  <default>
    <joint armature="0.04" damping="1" limited="true"/>
    <geom conaffinity="0" condim="1" contype="0" density="300" friction=".8 .1 .1" margin="0.002"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="2"/>
  </default>
  <worldbody>
    <light diffuse=".5 .5 .5" dir="0 0 -1" pos="0 0 3"/>
    <camera name="top" pos="0.3 -0.1 0.9" xyaxes="1 0 0 0 1 0" fovy="60"/>
    <geom conaffinity="1" contype="1" name="table" pos="0 0.5 -0.325" rgba="0.9 0.9 0.9 1" size="1 1 0.1" type="plane"/>
    <body name="r_shoulder_pan_link" pos="0 -0.6 0">
      <geom name="e1" pos="-0.06 0.05 0.2" rgba="0.6 0.6 0.6 1" size="0.05" type="sphere"/>
      <geom name="e2" pos=" 0.06 0.05 0.2" rgba="0.6 0.6 0.6 1" size="0.05" type="sphere"/>
      <geom name="sp" fromto="0 0 -0.4 0 0 0.2" size="0.1" type="capsule"/>
      <joint axis="0 0 1" damping="1" name="r_shoulder_pan_joint" pos="0 0 0" range="-2.2854 1.714602" type="hinge"/>
      <body name="r_shoulder_lift_link" pos="0.1 0 0">
        <geom name="sl" fromto="0 -0.1 0 0 0.1 0" size="0.1" type="capsule"/>
        <joint axis="0 1 0" damping="1" name="r_shoulder_lift_joint" pos="0 0 0" range="-0.5236 1.3963" type="hinge"/>
        <body name="r_upper_arm_roll_link" pos="0 0 0">
          <geom name="uar" fromto="-0.1 0 0 0.1 0 0" size="0.02" type="capsule"/>
          <joint axis="1 0 0" damping="0.1" name="r_upper_arm_roll_joint" pos="0 0 0" range="-1.5 1.7" type="hinge"/>
          <body name="r_upper_arm_link" pos="0 0 0">
            <geom name="ua" fromto="0 0 0 0.4 0 0" size="0.06" type="capsule"/>
            <body name="r_elbow_flex_link" pos="0.4 0 0">
              <geom name="ef" fromto="0 -0.02 0 0.0 0.02 0" size="0.06" type="capsule"/>
              <joint axis="0 1 0" damping="0.1" name="r_elbow_flex_joint" pos="0 0 0" range="-2.3213 0" type="hinge"/>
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
                      <geom name="palm" fromto="0 -0.1 0. 0.0 +0.1 0" size="0.02" type="capsule" contype="1" conaffinity="1"/>
                      <geom name="finger_l" fromto="0 -0.1 0. 0.1 -0.1 0" size="0.02" type="capsule" contype="1" conaffinity="1"/>
                      <geom name="finger_r" fromto="0 +0.1 0. 0.1 +0.1 0." size="0.02" type="capsule" contype="1" conaffinity="1"/>
                      <site name="tip" pos="0.1 0 0" size="0.01"/>
                      <site name="wrist" pos="0 0 0" size="0.01"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <geom name="goal" type="cylinder" pos="0.45 -0.05 -0.323" size="0.08 0.001" rgba="1 0 0 1"/>
    <!-- objects -->
  </worldbody>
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
