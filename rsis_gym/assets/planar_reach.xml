<!-- Scene of rsis/PlanarReach-v0: the planar 2-link arm and the human's two hands in the plane z = 0. -->
<mujoco model="planar_reach">
  <include file="planar2link.xml"/>
  <include file="human.xml"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1"/>
    <camera name="top" pos="0.8 0 4.5"/>  <!-- camera_name="top": straight down (the default view is free) -->
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.12" rgba="0.85 0.85 0.85 1" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
