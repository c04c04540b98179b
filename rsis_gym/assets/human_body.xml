<!--
  The articulated human of human_model="body": torso, neck, head and two arms (upper arm, forearm),
  attached by rsis_gym.world.World to a scene that includes human.xml (the hands, which stay the
  agent's controlled points) with the name prefix "human/". Every part is a mocap body whose pose
  the world sets each substep: the torso is fixed, the arms follow the hands by the inverse
  kinematics of rsis_gym.human_body.

  Dimensions: a 50th-percentile adult, stature H = 1.75 m (DIN 33402-2, men 18-65), standing on the
  floor (z = -0.8 m, 0.8 m below the table top), facing the robot (-x) at x = 1.38 m, 0.18 m behind
  the table edge. Segment lengths and heights are Winter's fractions of H (D. A. Winter,
  Biomechanics and Motor Control of Human Movement, 4th ed., Wiley 2009, Fig. 4.1):
    shoulder height 0.818 H = 1.4315 m  -> z = 0.6315     shoulder width 0.259 H = 0.4533 m
    hip height      0.530 H = 0.9275 m  -> z = 0.1275     upper arm      0.186 H = 0.3255 m
    chin height     0.870 H = 1.5225 m  -> z = 0.7225     forearm        0.146 H = 0.2555 m
    head top        1.000 H = 1.75 m    -> z = 0.95       hand           0.108 H = 0.189 m
  Head centre midway between chin and top (z = 0.836), radius 0.10 m (DIN 33402 head breadth
  0.155 m, length 0.195 m). Hand centre 0.07 m past the wrist, so elbow to hand centre is
  0.2555 + 0.07 = 0.3255 m (the site "left_forearm/hand"). Radii from DIN 33402 circumferences
  (upper arm ~0.31 m -> 0.05, forearm ~0.27 m -> 0.04) and chest depth / breadth (0.24 / 0.33 m ->
  a 0.14 m torso capsule). The legs are drawn only (contype 0): below the hip, behind the table
  edge and more than the arm's reach (0.911 m) from its shoulder, they are no part the robot can
  meet.

  Each arm body's local -z axis points from its proximal joint to its distal one; the world turns
  the bodies to put the elbow where the inverse kinematics says.
-->
<mujoco model="human_body">
  <default>
    <default class="part">
      <geom contype="2" conaffinity="1"/>
    </default>
  </default>
  <worldbody>
    <body name="torso" mocap="true" pos="1.38 0 0">
      <geom name="torso" class="part" type="capsule" fromto="0 0 0.2 0 0 0.48" size="0.14" rgba="0.22 0.33 0.55 1"/>
      <geom name="shoulders" class="part" type="capsule" fromto="0 0.22665 0.6315 0 -0.22665 0.6315" size="0.07"
            rgba="0.22 0.33 0.55 1"/>
      <geom name="neck" class="part" type="capsule" fromto="0 0 0.6315 0 0 0.836" size="0.055" rgba="0.90 0.72 0.60 1"/>
      <geom name="head" class="part" type="sphere" pos="0 0 0.836" size="0.10" rgba="0.90 0.72 0.60 1"/>
    </body>
    <!-- Drawn only (contype 0), in a body of their own so that the torso's bounding sphere, which
         MuJoCo's collision broad phase tests against the robot's, stays the size of the torso. -->
    <body name="appearance" pos="1.38 0 0">
      <geom name="hair" type="sphere" pos="0.012 0 0.86" size="0.094" contype="0" conaffinity="0"
            rgba="0.25 0.17 0.10 1"/>
      <geom name="left_leg" type="capsule" fromto="0 0.09 0.1275 0 0.10 -0.73" size="0.07" contype="0" conaffinity="0"
            rgba="0.18 0.18 0.22 1"/>
      <geom name="right_leg" type="capsule" fromto="0 -0.09 0.1275 0 -0.10 -0.73" size="0.07" contype="0" conaffinity="0"
            rgba="0.18 0.18 0.22 1"/>
      <geom name="left_foot" type="box" pos="-0.06 0.10 -0.775" size="0.13 0.05 0.025" contype="0" conaffinity="0"
            rgba="0.1 0.1 0.1 1"/>
      <geom name="right_foot" type="box" pos="-0.06 -0.10 -0.775" size="0.13 0.05 0.025" contype="0" conaffinity="0"
            rgba="0.1 0.1 0.1 1"/>
    </body>
    <body name="left_upper_arm" mocap="true" pos="1.38 0.22665 0.6315">
      <geom name="left_upper_arm" class="part" type="capsule" fromto="0 0 0 0 0 -0.3255" size="0.05"
            rgba="0.22 0.33 0.55 1"/>
    </body>
    <body name="right_upper_arm" mocap="true" pos="1.38 -0.22665 0.6315">
      <geom name="right_upper_arm" class="part" type="capsule" fromto="0 0 0 0 0 -0.3255" size="0.05"
            rgba="0.22 0.33 0.55 1"/>
    </body>
    <body name="left_forearm" mocap="true" pos="1.38 0.22665 0.306">
      <geom name="left_forearm" class="part" type="capsule" fromto="0 0 0 0 0 -0.2555" size="0.04"
            rgba="0.90 0.72 0.60 1"/>
      <site name="left_forearm/hand" pos="0 0 -0.3255"/>
    </body>
    <body name="right_forearm" mocap="true" pos="1.38 -0.22665 0.306">
      <geom name="right_forearm" class="part" type="capsule" fromto="0 0 0 0 0 -0.2555" size="0.04"
            rgba="0.90 0.72 0.60 1"/>
      <site name="right_forearm/hand" pos="0 0 -0.3255"/>
    </body>
  </worldbody>
</mujoco>
