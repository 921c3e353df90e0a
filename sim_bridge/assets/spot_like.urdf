<?xml version="1.0"?>
<!-- A Spot-like mobile manipulator for the remobot_ros simulator (written for this project).
     The base is moved kinematically by the simulator; legs are rigid. The arm has six
     revolute joints (sh0 yaw, sh1 pitch, el0 pitch, el1 roll, wr0 pitch, wr1 roll) and a
     two-finger gripper; "gripper_tip" is the end-effector frame between the fingers.
     Frames follow REP 103 (x forward, y left, z up); the base origin is the body centre. -->
<robot name="spot_like">
  <material name="spot_yellow"><color rgba="0.98 0.78 0.10 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.17 1"/></material>
  <material name="arm_grey"><color rgba="0.30 0.30 0.33 1"/></material>
  <material name="finger_red"><color rgba="0.85 0.12 0.10 1"/></material>

  <link name="body">
    <inertial><mass value="30"/><inertia ixx="0.5" iyy="2.0" izz="2.2" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><box size="0.90 0.36 0.18"/></geometry><material name="spot_yellow"/></visual>
    <visual><origin xyz="0.46 0 0.0"/><geometry><box size="0.04 0.30 0.12"/></geometry><material name="dark"/></visual>
    <collision><geometry><box size="0.90 0.36 0.18"/></geometry></collision>
  </link>

  <!-- legs: rigid, hip at the body's lower corners, reaching the ground -->
  <link name="leg_fl">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.215"/><geometry><cylinder radius="0.035" length="0.43"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0 0 -0.215"/><geometry><cylinder radius="0.035" length="0.43"/></geometry></collision>
  </link>
  <joint name="hip_fl" type="fixed"><parent link="body"/><child link="leg_fl"/><origin xyz="0.33 0.15 -0.09"/></joint>
  <link name="leg_fr">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.215"/><geometry><cylinder radius="0.035" length="0.43"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0 0 -0.215"/><geometry><cylinder radius="0.035" length="0.43"/></geometry></collision>
  </link>
  <joint name="hip_fr" type="fixed"><parent link="body"/><child link="leg_fr"/><origin xyz="0.33 -0.15 -0.09"/></joint>
  <link name="leg_hl">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.215"/><geometry><cylinder radius="0.035" length="0.43"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0 0 -0.215"/><geometry><cylinder radius="0.035" length="0.43"/></geometry></collision>
  </link>
  <joint name="hip_hl" type="fixed"><parent link="body"/><child link="leg_hl"/><origin xyz="-0.33 0.15 -0.09"/></joint>
  <link name="leg_hr">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.215"/><geometry><cylinder radius="0.035" length="0.43"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0 0 -0.215"/><geometry><cylinder radius="0.035" length="0.43"/></geometry></collision>
  </link>
  <joint name="hip_hr" type="fixed"><parent link="body"/><child link="leg_hr"/><origin xyz="-0.33 -0.15 -0.09"/></joint>

  <!-- arm: mounted on the front of the body's top -->
  <link name="arm_mount">
    <inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.06" length="0.04"/></geometry><material name="dark"/></visual>
  </link>
  <joint name="mount" type="fixed"><parent link="body"/><child link="arm_mount"/><origin xyz="0.25 0 0.09"/></joint>
  <link name="sh0_link">
    <inertial><mass value="1.0"/><inertia ixx="0.002" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.04"/><geometry><cylinder radius="0.045" length="0.08"/></geometry><material name="arm_grey"/></visual>
  </link>
  <joint name="sh0" type="revolute"><parent link="arm_mount"/><child link="sh0_link"/><origin xyz="0 0 0.04"/>
    <axis xyz="0 0 1"/><limit lower="-2.6" upper="2.6" effort="100" velocity="3"/></joint>
  <link name="upper_arm">
    <inertial><mass value="1.5"/><inertia ixx="0.002" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.17 0 0"/><geometry><box size="0.34 0.07 0.07"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0.17 0 0"/><geometry><box size="0.30 0.06 0.06"/></geometry></collision>
  </link>
  <joint name="sh1" type="revolute"><parent link="sh0_link"/><child link="upper_arm"/><origin xyz="0 0 0.08"/>
    <axis xyz="0 1 0"/><limit lower="-3.1" upper="0.5" effort="100" velocity="3"/></joint>
  <link name="forearm">
    <inertial><mass value="1.0"/><inertia ixx="0.001" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.16 0 0"/><geometry><box size="0.32 0.06 0.06"/></geometry><material name="spot_yellow"/></visual>
    <collision><origin xyz="0.16 0 0"/><geometry><box size="0.28 0.10 0.10"/></geometry></collision>
  </link>
  <joint name="el0" type="revolute"><parent link="upper_arm"/><child link="forearm"/><origin xyz="0.34 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-0.2" upper="3.1" effort="100" velocity="3"/></joint>
  <link name="el1_link">
    <inertial><mass value="0.3"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><sphere radius="0.035"/></geometry><material name="arm_grey"/></visual>
  </link>
  <joint name="el1" type="revolute"><parent link="forearm"/><child link="el1_link"/><origin xyz="0.32 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-2.8" upper="2.8" effort="100" velocity="3"/></joint>
  <link name="wr0_link">
    <inertial><mass value="0.3"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.03 0 0"/><geometry><box size="0.06 0.05 0.05"/></geometry><material name="arm_grey"/></visual>
  </link>
  <joint name="wr0" type="revolute"><parent link="el1_link"/><child link="wr0_link"/><origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-2.0" upper="2.0" effort="100" velocity="3"/></joint>
  <link name="gripper">
    <inertial><mass value="0.4"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.04 0 0"/><geometry><box size="0.08 0.07 0.05"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0.05 0 0"/><geometry><box size="0.10 0.10 0.08"/></geometry></collision>
  </link>
  <joint name="wr1" type="revolute"><parent link="wr0_link"/><child link="gripper"/><origin xyz="0.06 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-2.8" upper="2.8" effort="100" velocity="3"/></joint>
  <link name="finger_left">
    <inertial><mass value="0.05"/><inertia ixx="0.0001" iyy="0.0001" izz="0.0001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.035 0 0"/><geometry><box size="0.07 0.012 0.03"/></geometry><material name="finger_red"/></visual>
  </link>
  <joint name="finger_left_joint" type="prismatic"><parent link="gripper"/><child link="finger_left"/><origin xyz="0.08 0.005 0"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="0.03" effort="20" velocity="0.2"/></joint>
  <link name="finger_right">
    <inertial><mass value="0.05"/><inertia ixx="0.0001" iyy="0.0001" izz="0.0001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.035 0 0"/><geometry><box size="0.07 0.012 0.03"/></geometry><material name="finger_red"/></visual>
  </link>
  <joint name="finger_right_joint" type="prismatic"><parent link="gripper"/><child link="finger_right"/><origin xyz="0.08 -0.005 0"/>
    <axis xyz="0 -1 0"/><limit lower="0" upper="0.03" effort="20" velocity="0.2"/></joint>
  <link name="gripper_tip">
    <inertial><mass value="0.01"/><inertia ixx="0.00001" iyy="0.00001" izz="0.00001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="tip" type="fixed"><parent link="gripper"/><child link="gripper_tip"/><origin xyz="0.14 0 0"/></joint>
</robot>
