<!--
  lrmate200id7l: a 6-DOF arm modelled on the FANUC LR Mate 200iD/7L used in the RSIS paper's
  experiments (Section VII), links wrapped in capsules as in the paper's Fig. 9a.

  Kinematics (public datasheet, DH-like offsets): J1 axis height 330 mm, a1 = 50 mm, a2 = 440 mm,
  a3 = 35 mm, d4 = 420 mm, d6 = 80 mm; reach to the wrist centre about 911 mm. Zero pose: upper
  arm vertical, forearm horizontal along +x, flange facing +x.
  Joint ranges [deg] (datasheet): J1 +-170, J2 -100..+145, J3 -72..+190 (the J3 stroke is
  coupled with J2 on the real arm; this is the single-joint range), J4 +-190, J5 +-125, J6 +-360.
  Maximum joint speeds [deg/s] (datasheet): 370, 310, 410, 550, 545, 1000; the velocity limits
  below are those speeds, rounded down in rad/s. The datasheet gives no accelerations; the
  acceleration limits (Omega) below let every joint reach its top speed in 0.25 s.
  Mass: ~25 kg arm, payload 7 kg. A suction tool (capsule, 100 mm) sits on the flange; the
  site "robot/tcp" is its tip, pointing along the flange +x axis.

  Signs: J2 (+y) leans the upper arm forward, J3 (-y) raises the forearm, J5 (+y) tilts the
  flange down. Geoms named "robot/..." are the controller's capsules; this file is the single
  source for MuJoCo and for Pinocchio.
-->
<mujoco model="lrmate200id7l">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>
  <custom>
    <numeric name="rsis/velocity_limit" data="6.45 5.41 7.15 9.59 9.51 17.45"/>
    <numeric name="rsis/acceleration_limit" data="25 21 28 38 38 70"/>
    <numeric name="rsis/neutral" data="0 0 0 0 1.5707963 0"/>
  </custom>
  <default>
    <default class="lrmate">
      <joint type="hinge" armature="0.05" damping="0"/>
      <geom type="capsule" contype="1" conaffinity="6" rgba="0.95 0.8 0.1 1" density="1500"/>
    </default>
  </default>
  <worldbody>
    <body name="robot/base" childclass="lrmate">
      <geom name="robot/base" size="0.09" fromto="0 0 0.0 0 0 0.17" rgba="0.2 0.2 0.2 1"/>
      <body name="robot/link1" pos="0 0 0.17">
        <joint name="joint1" axis="0 0 1" range="-170 170"/>
        <geom name="robot/link1" size="0.08" fromto="0 0 0 0.05 0 0.16" mass="4"/>
        <body name="robot/link2" pos="0.05 0 0.16">
          <joint name="joint2" axis="0 1 0" range="-100 145"/>
          <geom name="robot/link2" size="0.065" fromto="0 0 0 0 0 0.44" mass="6"/>
          <body name="robot/link3" pos="0 0 0.44">
            <joint name="joint3" axis="0 -1 0" range="-72 190"/>
            <geom name="robot/link3" size="0.06" fromto="0 0 0 0 0 0.035" mass="2.5"/>
            <body name="robot/link4" pos="0 0 0.035">
              <joint name="joint4" axis="1 0 0" range="-190 190"/>
              <geom name="robot/link4" size="0.05" fromto="0 0 0 0.42 0 0" mass="3.5"/>
              <body name="robot/link5" pos="0.42 0 0">
                <joint name="joint5" axis="0 1 0" range="-125 125"/>
                <geom name="robot/link5" size="0.045" fromto="0 0 0 0.08 0 0" mass="1.2"/>
                <body name="robot/link6" pos="0.08 0 0">
                  <joint name="joint6" axis="1 0 0" range="-360 360"/>
                  <geom name="robot/tool" size="0.03" fromto="0 0 0 0.1 0 0" mass="0.5" rgba="0.25 0.25 0.25 1"/>
                  <site name="robot/tcp" pos="0.13 0 0" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- The base stands on whatever the scene puts at z = 0. -->
    <exclude body1="world" body2="robot/base"/>
  </contact>
</mujoco>
