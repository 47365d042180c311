<?xml version="1.0"?>
<robot name="galaxea_a1">
  <link name="base_link">
    <inertial><origin xyz="-0.00055735 0 0.0446"/><mass value="1.0"/><inertia ixx="0.000796" iyy="0.000796" izz="0.000796" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="-0.00055735 0 0.0446" rpy="0 0.012496 3.14159"/><geometry><cylinder radius="0.06" length="0.0892"/></geometry></collision>
  </link>
  <link name="arm_seg1">
    <inertial><origin xyz="0 -2e-05 0.03075"/><mass value="1.391"/><inertia ixx="0.000526" iyy="0.000526" izz="0.000526" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 -2e-05 0.03075" rpy="0 0.000650406 -1.5708"/><geometry><cylinder radius="0.05" length="0.0615"/></geometry></collision>
  </link>
  <link name="arm_seg2">
    <inertial><origin xyz="0.17464 0.01 0"/><mass value="1.3"/><inertia ixx="0.0159" iyy="0.0159" izz="0.0159" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.17464 0.01 0" rpy="0 1.5708 0.0571982"/><geometry><cylinder radius="0.045" length="0.3499"/></geometry></collision>
  </link>
  <link name="arm_seg3">
    <inertial><origin xyz="0.035 -0.001975 -2e-05"/><mass value="0.818"/><inertia ixx="0.000402" iyy="0.000402" izz="0.000402" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.035 -0.001975 -2e-05" rpy="0 1.57137 -0.0563688"/><geometry><cylinder radius="0.04" length="0.0701"/></geometry></collision>
  </link>
  <link name="arm_seg4">
    <inertial><origin xyz="0 0 0.1388"/><mass value="0.816"/><inertia ixx="0.00629" iyy="0.00629" izz="0.00629" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.1388" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.2776"/></geometry></collision>
  </link>
  <link name="arm_seg5">
    <inertial><origin xyz="0 -0.07875 -0.00011633"/><mass value="0.801"/><inertia ixx="0.00199" iyy="0.00199" izz="0.00199" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 -0.07875 -0.00011633" rpy="0 1.57227 -1.5708"/><geometry><cylinder radius="0.03" length="0.1575"/></geometry></collision>
  </link>
  <link name="arm_seg6">
    <inertial><origin xyz="0 0 0.045"/><mass value="0.465"/><inertia ixx="0.000377" iyy="0.000377" izz="0.000377" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.045"/><geometry><box size="0.08 0.05 0.09"/></geometry></collision>
  </link>
  <joint name="arm_joint1" type="revolute"><parent link="base_link"/><child link="arm_seg1"/><origin xyz="-0.0011147 0 0.0892" rpy="0 0 3.1416"/><axis xyz="0 0 1"/><limit lower="-2.8798" upper="2.8798" velocity="20.944" effort="40"/></joint>
  <joint name="arm_joint2" type="revolute"><parent link="arm_seg1"/><child link="arm_seg2"/><origin xyz="0 -4e-05 0.0615" rpy="1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="0.0" upper="3.1415" velocity="20.944" effort="40"/></joint>
  <joint name="arm_joint3" type="revolute"><parent link="arm_seg2"/><child link="arm_seg3"/><origin xyz="0.34928 0.02 0" rpy="0 0 1.5708"/><axis xyz="0 0 1"/><limit lower="-3.3161" upper="0.0" velocity="7.5398" effort="27"/></joint>
  <joint name="arm_joint4" type="revolute"><parent link="arm_seg3"/><child link="arm_seg4"/><origin xyz="0.07 -0.00395 -4e-05" rpy="-1.5708 1.5708 0"/><axis xyz="0 0 1"/><limit lower="-2.8798" upper="2.8798" velocity="25.133" effort="7"/></joint>
  <joint name="arm_joint5" type="revolute"><parent link="arm_seg4"/><child link="arm_seg5"/><origin xyz="0 0 0.2776" rpy="-1.5708 0 3.1416"/><axis xyz="0 0 1"/><limit lower="-1.6581" upper="1.6581" velocity="25.133" effort="7"/></joint>
  <joint name="arm_joint6" type="revolute"><parent link="arm_seg5"/><child link="arm_seg6"/><origin xyz="0 -0.1575 -0.00023266" rpy="1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="-2.8798" upper="2.8798" velocity="25.133" effort="7"/></joint>
  <link name="tool0"/>
  <joint name="arm_seg6-tool0" type="fixed"><parent link="arm_seg6"/><child link="tool0"/><origin xyz="0 0 0"/></joint>
</robot>
