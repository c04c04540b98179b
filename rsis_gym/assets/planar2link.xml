<!--
  planar2link: the planar robot arm of the RSIS paper (Liu & Tomizuka), Fig. 3 and Section IV-D.
  Two unit links rotating about the world z axis in the plane z = 0; theta1 in [-2pi/3, 2pi/3]
  (the paper's), theta2 in [-3pi/4, 3pi/4]. The paper's Gamma has theta2 in [-pi/2, pi/2]; under it
  a hand that comes at the outside of the fully bent elbow corners the arm (every motion left to
  it - rotating, unbending - brings link 1 or link 2 closer), which a one-period shield cannot
  foresee: PPO under the SSA shield on PlanarReach touched the hand in 7 of 3502 training episodes,
  each with the elbow at +-pi/2. With 3pi/4 the arm can fold away; the same early policy's
  contact episodes fell from 24 to 1 of 300. Links are capsules ("robot/..." geoms). This file is
  the single source of the arm for both MuJoCo (simulation) and Pinocchio (controller-side
  kinematics).

  rsis/* custom numerics (read by rsis_gym.RobotModel, ignored by Pinocchio):
    velocity_limit      |dtheta| bound per joint [rad/s]   (part of Gamma)
    acceleration_limit  |u| = |ddtheta| bound per joint [rad/s^2]   (Omega)
    neutral             neutral joint configuration [rad]
-->
<mujoco model="planar2link">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>
  <custom>
    <numeric name="rsis/velocity_limit" data="3.0 3.0"/>
    <numeric name="rsis/acceleration_limit" data="15.0 15.0"/>
    <numeric name="rsis/neutral" data="0.0 0.0"/>
  </custom>
  <default>
    <default class="robot">
      <joint type="hinge" axis="0 0 1" armature="0.01" damping="0"/>
      <geom type="capsule" size="0.05" contype="1" conaffinity="6" rgba="0.95 0.65 0.1 1"/>
    </default>
  </default>
  <worldbody>
    <body name="robot/base" childclass="robot">
      <geom name="robot/base" type="cylinder" size="0.12 0.05" pos="0 0 -0.06" contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
      <body name="robot/link1">
        <joint name="joint1" range="-2.0943951 2.0943951"/>
        <geom name="robot/link1" fromto="0 0 0 1 0 0" mass="1"/>
        <body name="robot/link2" pos="1 0 0">
          <joint name="joint2" range="-2.3561945 2.3561945"/>
          <geom name="robot/link2" fromto="0 0 0 1 0 0" mass="1"/>
          <site name="robot/ee" pos="1 0 0" size="0.02"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
