<!--
  OpenManipulator-X (ROBOTIS): 4-DoF arm + 1-DoF gripper, five Dynamixel XM430-W350 servos.
  Robot only, no world: scene.xml includes this file and adds the conveyor, lights and cameras.
  Mounting: the base (link1) sits at (0, -0.012, 0) turned +90 deg about z, so the arm's forward
  axis is world +y and the joint-1 axis passes through the world origin.

  Where the numbers come from (see ../README.md for the derivation):
  - Link offsets: ROBOTIS open_manipulator_x URDF: joint1 (yaw) at (0.012, 0, 0.017),
    joint2 +0.0595 z, joint3 at (0.024, 0, 0.128), joint4 at (0.124, 0, 0),
    finger joints at (0.0817, +-0.021, 0), end effector +0.126.
  - Joint limits: URDF (j1 +-pi, j2 +-1.5, j3 -1.5..1.4, j4 -1.7..1.97 rad).
  - Masses: URDF link masses (link1 0.079 ... link5 0.143 kg).
  - Servo model (class "xm430"): the XM430-W350 datasheet at 12 V: stall torque 4.1 N m,
    no-load speed 46 rpm = 4.8 rad/s. Position P gain 800 (factory default) maps to
    about 18.8 N m/rad before the drive saturates at 0.22 rad of error. The back-EMF of
    the motor acts as a damping of stall torque / no-load speed = 4.1 / 4.8 = 0.854 N m s/rad,
    which also caps the speed at 4.8 rad/s when the drive saturates.
    force = clip(18.8 (ctrl - q) - 0.854 qdot, -4.1, 4.1).
  - Gripper: e-Manual stroke 20-75 mm. Pad gap = 0.040 + 2 q (q = finger travel, m),
    q in [-0.010, 0.0175] -> gap 20-75 mm.
-->
<mujoco model="open_manipulator_x">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="open_manipulator_x">
      <!-- Reflected rotor inertia of the 353.5:1 XM430 gearbox (armature) and a little
           bearing friction. -->
      <joint axis="0 1 0" armature="0.012" damping="0.005" frictionloss="0.005"/>
      <site group="4" rgba="1 1 0 1" size="0.003"/>
      <default class="xm430">
        <general gaintype="fixed" biastype="affine" gainprm="18.8" biasprm="0 -18.8 -0.854"
                 forcelimited="true" forcerange="-4.1 4.1" ctrllimited="true"/>
      </default>
      <default class="gripper">
        <!-- Rack-and-pinion gripper on an XM430: finger stall force 5 N (payload 500 g
             held by friction), finger no-load speed 0.1 m/s -> damping 5 / 0.1 = 50 N s/m. -->
        <joint type="slide" axis="0 1 0" range="-0.010 0.0175" armature="1.0" damping="0"
               frictionloss="0.05"/>
        <general gaintype="fixed" biastype="affine" gainprm="500" biasprm="0 -500 -50"
                 forcelimited="true" forcerange="-5 5" ctrllimited="true" ctrlrange="-0.010 0.0175"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0" material="om_dark"/>
      </default>
      <default class="collision">
        <!-- contype 4 = arm, conaffinity 2 = objects; static scenery (belt, walls) lists 4 in
             its conaffinity. Arm links never collide with each other. -->
        <geom contype="4" conaffinity="2" group="3" density="0" condim="3" rgba="0.8 0.2 0.2 0.4"/>
        <default class="pad">
          <geom type="box" size="0.014 0.003 0.010" priority="1" condim="4"
                friction="1.2 0.02 0.001" solref="0.008 1" solimp="0.95 0.99 0.001"
                material="om_pad" group="3"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="om_dark" rgba="0.18 0.18 0.2 1"/>
    <material name="om_light" rgba="0.62 0.63 0.66 1"/>
    <material name="om_pad" rgba="0.95 0.95 0.95 1"/>
  </asset>

  <worldbody>
    <body name="link1" childclass="open_manipulator_x" pos="0 -0.012 0" quat="0.70710678 0 0 0.70710678">
      <inertial pos="-0.01 0 0.01" mass="0.079" diaginertia="1.2e-4 1.2e-4 1.2e-4"/>
      <geom class="visual" type="box" pos="0 0 0.0085" size="0.035 0.03 0.0085" material="om_light"/>
      <body name="link2" pos="0.012 0 0.017">
        <inertial pos="0 0 0.025" mass="0.098" diaginertia="3.5e-5 3.5e-5 3.0e-5"/>
        <joint name="joint1" axis="0 0 1" range="-3.14159 3.14159"/>
        <geom class="visual" type="box" pos="0 0 0.03" size="0.0142 0.017 0.023"/>
        <body name="link3" pos="0 0 0.0595">
          <inertial pos="0.010 0 0.10" mass="0.139" diaginertia="3.3e-4 3.4e-4 6.0e-5"/>
          <joint name="joint2" range="-1.5 1.5"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0.024 0 0.128" size="0.014" material="om_light"/>
          <geom class="collision" type="capsule" fromto="0 0 0.02 0.024 0 0.11" size="0.016"/>
          <body name="link4" pos="0.024 0 0.128">
            <inertial pos="0.09 0 0" mass="0.132" diaginertia="3.0e-5 2.4e-4 2.5e-4"/>
            <joint name="joint3" range="-1.5 1.4"/>
            <geom class="visual" type="capsule" fromto="0 0 0 0.124 0 0" size="0.013" material="om_light"/>
            <geom class="collision" type="capsule" fromto="0.02 0 0 0.10 0 0" size="0.015"/>
            <body name="link5" pos="0.124 0 0">
              <inertial pos="0.045 0 0" mass="0.143" diaginertia="8.0e-5 9.0e-5 9.0e-5"/>
              <joint name="joint4" range="-1.7 1.97"/>
              <!-- XM430 of the gripper and the palm plate -->
              <geom class="visual" type="box" pos="0.035 0 0" size="0.023 0.017 0.014"/>
              <geom class="visual" type="box" pos="0.072 0 0" size="0.008 0.030 0.010" material="om_light"/>
              <geom class="collision" type="box" pos="0.045 0 0" size="0.035 0.026 0.016"/>
              <!-- point between the finger pads: the tool centre used by IK and info["ee_pos"] -->
              <site name="ee" pos="0.112 0 0"/>
              <body name="gripper_left" pos="0.0817 0.021 0">
                <inertial pos="0.02 0 0" mass="0.01" diaginertia="2e-6 2e-6 2e-6"/>
                <joint name="gripper_left" class="gripper"/>
                <geom class="visual" type="box" pos="0.015 0.006 0" size="0.015 0.004 0.010" material="om_light"/>
                <geom class="pad" name="pad_left" pos="0.0303 0.002 0"/>
                <site name="pad_left" pos="0.0303 -0.001 0"/>
              </body>
              <body name="gripper_right" pos="0.0817 -0.021 0">
                <inertial pos="0.02 0 0" mass="0.01" diaginertia="2e-6 2e-6 2e-6"/>
                <joint name="gripper_right" class="gripper" axis="0 -1 0"/>
                <geom class="visual" type="box" pos="0.015 -0.006 0" size="0.015 0.004 0.010" material="om_light"/>
                <geom class="pad" name="pad_right" pos="0.0303 -0.002 0"/>
                <site name="pad_right" pos="0.0303 0.001 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- The two fingers move as one (one servo drives both through the rack). -->
    <joint joint1="gripper_right" joint2="gripper_left" polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>

  <actuator>
    <general name="joint1" class="xm430" joint="joint1" ctrlrange="-3.14159 3.14159"/>
    <general name="joint2" class="xm430" joint="joint2" ctrlrange="-1.5 1.5"/>
    <general name="joint3" class="xm430" joint="joint3" ctrlrange="-1.5 1.4"/>
    <general name="joint4" class="xm430" joint="joint4" ctrlrange="-1.7 1.97"/>
    <general name="gripper" class="gripper" joint="gripper_left"/>
  </actuator>

  <keyframe>
    <!-- ROBOTIS "init" posture, gripper open. -->
    <key name="home" qpos="0 -1.05 0.35 0.70 0.017 0.017" ctrl="0 -1.05 0.35 0.70 0.017"/>
  </keyframe>
</mujoco>
