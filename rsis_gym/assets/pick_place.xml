<!-- Scene of rsis/PickPlace-v0 (paper Section VII-B, Fig. 11-13): the 6-DOF arm picks the workpiece
     from the table by suction and places it in the target box, which the human's left hand carries;
     the right hand moves around as the obstacle. The suction grasp is the weld "suction",
     activated at run time at the current relative pose. -->
<mujoco model="pick_place">
  <include file="lrmate200id7l.xml"/>
  <include file="human.xml"/>
  <visual><global offwidth="640" offheight="480" azimuth="150" elevation="-25"/></visual>
  <default>
    <default class="object">
      <geom contype="4" conaffinity="5" condim="3" friction="1 0.01 0.001"/>
    </default>
  </default>
  <worldbody>
    <light pos="0.5 0 3" dir="0 0 -1"/>
    <camera name="top" pos="0.5 0 2.6"/>  <!-- camera_name="top": straight down (the default view is free) -->
    <geom name="cell/table" type="box" size="0.8 0.9 0.02" pos="0.4 0 -0.021" rgba="0.6 0.5 0.4 1" class="object"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.8" rgba="0.85 0.85 0.85 1" contype="0" conaffinity="0"/>
    <body name="workpiece" pos="0.45 -0.3 0.025">
      <freejoint name="workpiece"/>
      <geom name="workpiece" type="box" size="0.025 0.025 0.025" mass="0.2" rgba="0.2 0.4 0.9 1" class="object"/>
    </body>
  </worldbody>
  <!-- The target box rides on the left hand: a tray in front of the hand (towards the robot). -->
  <worldbody>
    <body name="target_carrier" mocap="true" pos="0.6 0.35 0.2">
      <body name="target">
        <geom name="target" type="box" size="0.08 0.08 0.005" pos="0 0 0" rgba="0.2 0.8 0.3 1" class="object"/>
        <geom name="target/wall_px" type="box" size="0.005 0.08 0.02" pos="0.085 0 0.02" rgba="0.2 0.8 0.3 1" class="object"/>
        <geom name="target/wall_nx" type="box" size="0.005 0.08 0.02" pos="-0.085 0 0.02" rgba="0.2 0.8 0.3 1" class="object"/>
        <geom name="target/wall_py" type="box" size="0.08 0.005 0.02" pos="0 0.085 0.02" rgba="0.2 0.8 0.3 1" class="object"/>
        <geom name="target/wall_ny" type="box" size="0.08 0.005 0.02" pos="0 -0.085 0.02" rgba="0.2 0.8 0.3 1" class="object"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <weld name="suction" body1="robot/link6" body2="workpiece" active="false"/>
  </equality>
</mujoco>
