<!-- Scene of rsis/NeutralHold-v0 (paper Section VII-A, Fig. 10): the 6-DOF arm on a table holds its
     neutral pose while the human's hands approach and leave. -->
<mujoco model="neutral_hold">
  <include file="lrmate200id7l.xml"/>
  <include file="human.xml"/>
  <visual><global offwidth="640" offheight="480" azimuth="150" elevation="-20"/></visual>
  <worldbody>
    <light pos="0.5 0 3" dir="0 0 -1"/>
    <camera name="top" pos="0.5 0 2.6"/>  <!-- camera_name="top": straight down (the default view is free) -->
    <geom name="cell/table" type="box" size="0.8 0.9 0.02" pos="0.4 0 -0.021" rgba="0.6 0.5 0.4 1" contype="4" conaffinity="5"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.8" rgba="0.85 0.85 0.85 1" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
