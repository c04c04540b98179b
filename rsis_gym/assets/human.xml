<!--
  The human of the RSIS paper's Fig. 3, reduced to what the robot must avoid or serve: two hands,
  spheres on kinematic (mocap) bodies. The left hand receives the workpiece / carries the target
  box, the right hand is the obstacle. Hands collide with the robot only (contype 2, conaffinity 1),
  never with the table or objects. The torso is visual only.
-->
<mujoco model="human">
  <worldbody>
    <body name="human/left_hand" mocap="true" pos="1.2 0.4 0.5">
      <geom name="human/left_hand" type="sphere" size="0.06" contype="2" conaffinity="1" rgba="0.2 0.8 0.3 0.9"/>
    </body>
    <body name="human/right_hand" mocap="true" pos="1.2 -0.4 0.5">
      <geom name="human/right_hand" type="sphere" size="0.06" contype="2" conaffinity="1" rgba="0.9 0.25 0.2 0.9"/>
    </body>
  </worldbody>
</mujoco>
