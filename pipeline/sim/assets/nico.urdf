<?xml version="1.0"?>
<!--
  A NICO-like humanoid upper body, seated (NICO is about 1 m tall standing).
  World frame: x forward (towards the table), y to the robot's left, z up; metres, radians.
  The left arm has NICO's five joints used by the study (wrist roll l_wrist_x is dropped):
  l_shoulder_z (yaw), l_shoulder_y (forward lift), l_arm_x (abduction), l_elbow_y (flexion),
  l_wrist_z (forearm twist). In the zero pose the arm hangs straight down.
  Primitive geometry only, so the file is self-contained (it is also logged to MCAP).
-->
<robot name="nico">
  <material name="shell"><color rgba="0.92 0.92 0.90 1"/></material>
  <material name="joint"><color rgba="0.25 0.25 0.28 1"/></material>
  <material name="eye"><color rgba="0.05 0.05 0.05 1"/></material>

  <link name="base_link">
    <inertial><origin xyz="0 0 0.45"/><mass value="8.0"/>
      <inertia ixx="0.08" ixy="0" ixz="0" iyy="0.08" iyz="0" izz="0.04"/></inertial>
    <visual><origin xyz="-0.04 0 0.47"/><geometry><box size="0.10 0.17 0.26"/></geometry><material name="shell"/></visual>
    <visual><origin xyz="-0.04 0 0.30"/><geometry><box size="0.14 0.20 0.08"/></geometry><material name="joint"/></visual>
    <collision><origin xyz="-0.04 0 0.47"/><geometry><box size="0.10 0.17 0.26"/></geometry></collision>
  </link>

  <link name="head">
    <inertial><origin xyz="0 0 0"/><mass value="0.6"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 -0.06"/><geometry><cylinder radius="0.02" length="0.05"/></geometry><material name="joint"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.065"/></geometry><material name="shell"/></visual>
    <visual><origin xyz="0.058 0.025 0.005"/><geometry><sphere radius="0.012"/></geometry><material name="eye"/></visual>
    <visual><origin xyz="0.058 -0.025 0.005"/><geometry><sphere radius="0.012"/></geometry><material name="eye"/></visual>
  </link>
  <joint name="neck" type="fixed">
    <parent link="base_link"/><child link="head"/><origin xyz="-0.03 0 0.70"/>
  </joint>

  <!-- The egocentric camera sits between the eyes, pitched down towards the table. -->
  <link name="head_camera">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
  <joint name="head_camera_mount" type="fixed">
    <parent link="head"/><child link="head_camera"/><origin xyz="0.07 0 0.005" rpy="0 1.0 0"/>
  </joint>

  <link name="l_shoulder">
    <inertial><mass value="0.10"/><inertia ixx="5e-5" ixy="0" ixz="0" iyy="5e-5" iyz="0" izz="5e-5"/></inertial>
    <visual><geometry><sphere radius="0.028"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="l_shoulder_z" type="revolute">
    <parent link="base_link"/><child link="l_shoulder"/><origin xyz="-0.02 0.11 0.575"/>
    <axis xyz="0 0 1"/><limit lower="-1.3" upper="1.3" effort="6" velocity="4"/>
  </joint>

  <link name="l_upper_shoulder">
    <inertial><mass value="0.05"/><inertia ixx="2e-5" ixy="0" ixz="0" iyy="2e-5" iyz="0" izz="2e-5"/></inertial>
  </link>
  <joint name="l_shoulder_y" type="revolute">
    <parent link="l_shoulder"/><child link="l_upper_shoulder"/><origin xyz="0 0.02 0"/>
    <axis xyz="0 -1 0"/><limit lower="-0.8" upper="3.0" effort="6" velocity="4"/>
  </joint>

  <link name="l_upper_arm">
    <inertial><origin xyz="0 0 -0.09"/><mass value="0.20"/>
      <inertia ixx="6e-4" ixy="0" ixz="0" iyy="6e-4" iyz="0" izz="6e-5"/></inertial>
    <visual><origin xyz="0 0 -0.09"/><geometry><cylinder radius="0.022" length="0.15"/></geometry><material name="shell"/></visual>
    <collision><origin xyz="0 0 -0.09"/><geometry><cylinder radius="0.02" length="0.13"/></geometry></collision>
  </link>
  <joint name="l_arm_x" type="revolute">
    <parent link="l_upper_shoulder"/><child link="l_upper_arm"/><origin xyz="0 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-0.3" upper="1.6" effort="6" velocity="4"/>
  </joint>

  <link name="l_lower_arm">
    <inertial><origin xyz="0 0 -0.08"/><mass value="0.15"/>
      <inertia ixx="4e-4" ixy="0" ixz="0" iyy="4e-4" iyz="0" izz="4e-5"/></inertial>
    <visual><geometry><sphere radius="0.022"/></geometry><material name="joint"/></visual>
    <visual><origin xyz="0 0 -0.08"/><geometry><cylinder radius="0.018" length="0.14"/></geometry><material name="shell"/></visual>
    <collision><origin xyz="0 0 -0.085"/><geometry><cylinder radius="0.016" length="0.10"/></geometry></collision>
  </link>
  <joint name="l_elbow_y" type="revolute">
    <parent link="l_upper_arm"/><child link="l_lower_arm"/><origin xyz="0 0 -0.18"/>
    <axis xyz="0 -1 0"/><limit lower="0.0" upper="2.4" effort="4" velocity="4"/>
  </joint>

  <link name="l_hand">
    <inertial><origin xyz="0 0 -0.04"/><mass value="0.08"/>
      <inertia ixx="4e-5" ixy="0" ixz="0" iyy="4e-5" iyz="0" izz="2e-5"/></inertial>
    <visual><origin xyz="0.012 0 -0.035"/><geometry><box size="0.030 0.050 0.060"/></geometry><material name="shell"/></visual>
    <visual><origin xyz="0.022 0 -0.068"/><geometry><sphere radius="0.017"/></geometry><material name="shell"/></visual>
    <collision><origin xyz="0.022 0 -0.068"/><geometry><sphere radius="0.017"/></geometry></collision>
  </link>
  <joint name="l_wrist_z" type="revolute">
    <parent link="l_lower_arm"/><child link="l_hand"/><origin xyz="0 0 -0.16"/>
    <axis xyz="0 0 1"/><limit lower="-1.6" upper="1.6" effort="2" velocity="4"/>
  </joint>

  <!-- The point the inverse kinematics steers: the centre of the fist that touches objects. -->
  <link name="l_fingertip">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
  <joint name="l_fingertip_mount" type="fixed">
    <parent link="l_hand"/><child link="l_fingertip"/><origin xyz="0.022 0 -0.068"/>
  </joint>
</robot>
