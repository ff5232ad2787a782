<!--
  Franka Emika Panda with the Franka Hand: hri-gym's own model (robot only, no floor or lights).

  Kinematics: Franka's published modified (Craig) Denavit-Hartenberg parameters. Each body
  panda_linkN *is* DH frame N: its placement in frame N-1 is
    pos  = (a, -d sin(alpha), d cos(alpha)),   quat = rotation about x by alpha,
  and jointN turns about the body's z axis. Row by row (a [m], d [m], alpha [rad]):
    1: 0        0.333  0        5: -0.0825  0.384  -pi/2
    2: 0        0      -pi/2    6: 0        0      pi/2
    3: 0        0.316  pi/2     7: 0.088    0      pi/2
    4: 0.0825   0      pi/2     flange: d = 0.107 along z7
  The hand is on the flange, turned -pi/4 about z; the TCP (ee_site) is 0.1034 m beyond the
  flange, between the fingertips. Each finger slides 0..0.04 m along +-y of the hand.
  The joint*_site sites sit at the origins of DH frames 5, 6 and 7, hand_site at the flange.

  Limits (Franka datasheet): joint ranges below; velocity limits (2.175 x4, 2.61 x3 rad/s) are
  the velocity actuators' ctrlrange, torque limits (87 x4, 12 x3 N m) their forcerange.
  Inertials: approximate link masses (of the order of the published identification, about
  17 kg for the arm and hand) with centres of mass and inertias of simple cylinders that fit
  the collision shapes. They matter only for the simulated dynamics: the arm bodies have
  gravcomp="1" because the real Panda's controller compensates gravity.

  Actuators: act_joint1..7 are velocity servos, torque = kv (ctrl - qvel) clipped to the torque
  limit (kv 500 N m s/rad on joints 1-4, 50 on 5-7: a step command is tracked within about 1 %
  after 20 ms). act_gripper is a position servo on finger_joint1 (ctrl = each finger's travel
  in m, 0 closed .. 0.04 open, i.e. half the gap between the pads; kp 2000 N/m, so closing on
  a 5 cm object squeezes it with about 25 N per pad); the equality finger_coupling makes
  finger_joint2 follow finger_joint1. The pads take priority in their contacts (stiffer
  solref, friction 1.5, torsional friction) so that a grasped object does not slip.

  Contacts: robot geoms have contype="3" (bit 0: collide with default geoms, bit 1: "robot")
  and conaffinity="1". A scene geom with the defaults (1/1) collides with the robot; a geom with
  contype="0" conaffinity="2" collides with the robot only (e.g. a human that must detect
  contacts with the robot but not with the floor). Parent and child bodies never collide
  (MuJoCo's parent filter); the excludes below remove the remaining pairs that touch by
  construction (the base and link 1, whose parent filter does not apply because the base is
  welded to the world; the fingers at q = 0; link 5 beside link 7 when joint 6 is near 0).

  All settings live in the "panda" default class (childclass of the base), so a scene that
  loads this file with MjSpec and adds its own bodies keeps MuJoCo's defaults for them.
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" limited="true"/>
      <geom type="capsule" contype="3" conaffinity="1" condim="3" group="0"
            friction="1 0.005 0.0001" rgba="0.92 0.92 0.95 1"/>
      <site type="sphere" size="0.01" group="4" rgba="1 0.3 0.1 1"/>
      <default class="panda_big">
        <joint armature="0.1" damping="0.5"/>
      </default>
      <default class="panda_wrist">
        <joint armature="0.05" damping="0.2"/>
      </default>
      <default class="panda_dark">
        <geom rgba="0.25 0.25 0.27 1"/>
      </default>
      <default class="panda_finger">
        <joint type="slide" range="0 0.04" armature="0.01" damping="10"/>
        <geom type="box" condim="4" friction="1.5 0.01 0.0001" priority="1"
              solref="0.004 1" solimp="0.95 0.99 0.001" rgba="0.25 0.25 0.27 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="panda_link0" childclass="panda" pos="0 0 0">
      <inertial pos="-0.04 0 0.06" mass="3.0" diaginertia="0.012 0.015 0.016"/>
      <geom name="panda_link0_foot" type="box" pos="-0.04 0 0.025" size="0.11 0.085 0.025"/>
      <geom name="panda_link0_c0" fromto="0 0 0.06 0 0 0.13" size="0.07"/>
      <geom name="panda_link0_c1" fromto="-0.09 0 0.07 -0.02 0 0.07" size="0.06"/>

      <body name="panda_link1" pos="0 0 0.333" gravcomp="1">
        <inertial pos="0 -0.02 -0.1" mass="4.97" diaginertia="0.0304 0.0304 0.0089"/>
        <joint name="joint1" class="panda_big" range="-2.8973 2.8973"/>
        <geom name="panda_link1_c0" fromto="0 0 -0.19 0 0 -0.03" size="0.06"/>

        <body name="panda_link2" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
          <inertial pos="0 -0.07 0" mass="0.65" diaginertia="0.0040 0.0012 0.0040"/>
          <joint name="joint2" class="panda_big" range="-1.7628 1.7628"/>
          <geom name="panda_link2_c0" class="panda_dark" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
          <geom name="panda_link2_c1" fromto="0 0 0 0 -0.2 0" size="0.06"/>

          <body name="panda_link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
            <inertial pos="0.035 0 -0.05" mass="3.23" diaginertia="0.0159 0.0159 0.0058"/>
            <joint name="joint3" class="panda_big" range="-2.8973 2.8973"/>
            <geom name="panda_link3_c0" fromto="0 0 -0.11 0 0 -0.01" size="0.06"/>
            <geom name="panda_link3_c1" fromto="0 0 -0.01 0.0825 0 -0.01" size="0.055"/>

            <body name="panda_link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
              <inertial pos="-0.04 0.05 0" mass="3.59" diaginertia="0.0152 0.0065 0.0152"/>
              <joint name="joint4" class="panda_big" range="-3.0718 -0.0698"/>
              <geom name="panda_link4_c0" class="panda_dark" fromto="0 0 -0.055 0 0 0.055" size="0.055"/>
              <geom name="panda_link4_c1" fromto="0 0.01 0 -0.0825 0.11 0" size="0.055"/>

              <body name="panda_link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
                <inertial pos="0 0.02 -0.14" mass="1.23" diaginertia="0.0103 0.0103 0.0022"/>
                <joint name="joint5" class="panda_wrist" range="-2.8973 2.8973"/>
                <site name="joint5_site"/>
                <geom name="panda_link5_c0" fromto="0 0 -0.27 0 0 -0.06" size="0.055"/>
                <geom name="panda_link5_c1" fromto="0 0.07 -0.25 0 0.07 -0.12" size="0.03"/>

                <body name="panda_link6" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
                  <inertial pos="0.05 0 0" mass="1.67" diaginertia="0.0030 0.0046 0.0046"/>
                  <joint name="joint6" class="panda_wrist" range="-0.0175 3.7525"/>
                  <site name="joint6_site"/>
                  <geom name="panda_link6_c0" class="panda_dark" fromto="0 0 -0.05 0 0 0.05" size="0.055"/>
                  <geom name="panda_link6_c1" fromto="0 0 0 0.088 0 0" size="0.05"/>

                  <body name="panda_link7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
                    <inertial pos="0 0 0.05" mass="0.74" diaginertia="0.00135 0.00135 0.000925"/>
                    <joint name="joint7" class="panda_wrist" range="-2.8973 2.8973"/>
                    <site name="joint7_site"/>
                    <geom name="panda_link7_c0" class="panda_dark" fromto="0 0 -0.03 0 0 0.08" size="0.045"/>

                    <body name="panda_hand" pos="0 0 0.107" quat="0.9238795325112867 0 0 -0.3826834323650898" gravcomp="1">
                      <inertial pos="0 0 0.03" mass="0.73" diaginertia="0.00265 0.00044 0.00265"/>
                      <site name="hand_site"/>
                      <site name="ee_site" pos="0 0 0.1034"/>
                      <geom name="panda_hand_c0" type="box" pos="0 0 0.032" size="0.03 0.1 0.026"/>
                      <geom name="panda_hand_c1" class="panda_dark" fromto="0 0 0 0 0 0.01" size="0.04"/>

                      <body name="panda_leftfinger" pos="0 0 0.0584" gravcomp="1">
                        <inertial pos="0 0.012 0.03" mass="0.015" diaginertia="2.5e-6 2.5e-6 1.5e-6"/>
                        <joint name="finger_joint1" class="panda_finger" axis="0 1 0"/>
                        <geom name="panda_leftfinger_base" class="panda_finger" pos="0 0.018 0.0125" size="0.01 0.01 0.0125"/>
                        <geom name="panda_leftfinger_pad" class="panda_finger" pos="0 0.008 0.04" size="0.01 0.008 0.015"/>
                      </body>
                      <body name="panda_rightfinger" pos="0 0 0.0584" gravcomp="1">
                        <inertial pos="0 -0.012 0.03" mass="0.015" diaginertia="2.5e-6 2.5e-6 1.5e-6"/>
                        <joint name="finger_joint2" class="panda_finger" axis="0 -1 0"/>
                        <geom name="panda_rightfinger_base" class="panda_finger" pos="0 -0.018 0.0125" size="0.01 0.01 0.0125"/>
                        <geom name="panda_rightfinger_pad" class="panda_finger" pos="0 -0.008 0.04" size="0.01 0.008 0.015"/>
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
  </worldbody>

  <contact>
    <exclude body1="panda_link0" body2="panda_link1"/>
    <exclude body1="panda_leftfinger" body2="panda_rightfinger"/>
    <exclude body1="panda_link5" body2="panda_link7"/>
  </contact>

  <equality>
    <joint name="finger_coupling" joint1="finger_joint2" joint2="finger_joint1"
           polycoef="0 1 0 0 0" solref="0.005 1" solimp="0.95 0.99 0.001"/>
  </equality>

  <actuator>
    <velocity name="act_joint1" joint="joint1" kv="500" ctrlrange="-2.175 2.175" forcerange="-87 87"/>
    <velocity name="act_joint2" joint="joint2" kv="500" ctrlrange="-2.175 2.175" forcerange="-87 87"/>
    <velocity name="act_joint3" joint="joint3" kv="500" ctrlrange="-2.175 2.175" forcerange="-87 87"/>
    <velocity name="act_joint4" joint="joint4" kv="500" ctrlrange="-2.175 2.175" forcerange="-87 87"/>
    <velocity name="act_joint5" joint="joint5" kv="50" ctrlrange="-2.61 2.61" forcerange="-12 12"/>
    <velocity name="act_joint6" joint="joint6" kv="50" ctrlrange="-2.61 2.61" forcerange="-12 12"/>
    <velocity name="act_joint7" joint="joint7" kv="50" ctrlrange="-2.61 2.61" forcerange="-12 12"/>
    <position name="act_gripper" joint="finger_joint1" kp="2000" ctrlrange="0 0.04" forcerange="-140 140"/>
  </actuator>

  <!-- The ready pose (RobotModel.q_home) with the gripper open. A scene that adds bodies or
       actuators keeps it usable: MuJoCo pads qpos with the new bodies' qpos0, ctrl with 0. -->
  <keyframe>
    <key name="home" qpos="0 -0.785 0 -2.356 0 1.571 0.785 0.04 0.04" ctrl="0 0 0 0 0 0 0 0.04"/>
  </keyframe>
</mujoco>
