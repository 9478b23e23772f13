<!-- Limber's planar reaching domain (meta-imitation, thesis 7.1.6.1 / B.2.1): a 2-link arm (0.15 +
     0.14 m) at the centre of a 0.6 x 0.6 m arena, torque-controlled (2 motors, ctrlrange +-1, gear
     0.4), heavily damped (0.2 N m s/rad, armature 0.002) so that a torque sets a joint speed of
     up to 2 rad/s within ~0.015 s, a third of a control step: the joint angles are (almost) the
     whole state, and reaching a far target takes most of an episode. Timestep 0.01; the domain steps 5 of them per control (dt 0.05,
     T = 50 is 2.5 s). Three targets (visual-only discs, moved and recoloured per trial by
     envs::reach) and the fingertip site `tip`. Camera `top` looks straight down for the 80x64
     images of the vision variant. -->
<mujoco model="reach">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option gravity="0 0 0" integrator="Euler" timestep="0.01"/>
  <visual>
    <global offwidth="160" offheight="128"/>
    <headlight ambient=".5 .5 .5" diffuse=".5 .5 .5"/>
  </visual>
  <default>
    <joint armature="0.002" damping="0.2" type="hinge" axis="0 0 1"/>
    <geom contype="0" conaffinity="0" density="1000"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="0.4"/>
  </default>
  <worldbody>
    <camera name="top" pos="0 0 0.62" xyaxes="1 0 0 0 1 0" fovy="52"/>
    <geom name="arena" type="plane" pos="0 0 -0.01" size="0.3 0.3 0.01" rgba="0.85 0.85 0.85 1"/>
    <geom name="target0" type="cylinder" pos="0.2 0 -0.005" size="0.025 0.002" rgba="1 0 0 1"/>
    <geom name="target1" type="cylinder" pos="0 0.2 -0.005" size="0.025 0.002" rgba="0 1 0 1"/>
    <geom name="target2" type="cylinder" pos="-0.2 0 -0.005" size="0.025 0.002" rgba="0 0 1 1"/>
    <geom name="base" type="cylinder" pos="0 0 0" size="0.02 0.01" rgba="0.2 0.2 0.2 1"/>
    <body name="link0" pos="0 0 0.01">
      <joint name="shoulder" limited="false"/>
      <geom name="upper" type="capsule" fromto="0 0 0 0.15 0 0" size="0.01" rgba="0.3 0.3 0.3 1"/>
      <body name="link1" pos="0.15 0 0">
        <joint name="elbow" limited="true" range="-2.8 2.8"/>
        <geom name="fore" type="capsule" fromto="0 0 0 0.14 0 0" size="0.01" rgba="0.3 0.3 0.3 1"/>
        <site name="tip" pos="0.14 0 0" size="0.012" rgba="0.1 0.1 0.1 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder" joint="shoulder"/>
    <motor name="elbow" joint="elbow"/>
  </actuator>
</mujoco>
