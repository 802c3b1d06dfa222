<?xml version="1.0"?>
<!-- KUKA LBR iiwa 14 R820, written for LGrasp6D Studio from the published kinematics:
     base to joint 2 axis 0.36 m, joint 2 to joint 4 0.42 m, joint 4 to joint 6 0.40 m, joint 6 to flange 0.126 m;
     axes z-y-z-y-z-y-z; limits +-170, +-120, +-170, +-120, +-170, +-120, +-175 deg;
     velocity limits 85, 85, 100, 75, 130, 135, 135 deg/s (datasheet). Geometry: one cylinder per link. -->
<robot name="iiwa14">
  <material name="kuka_orange"><color rgba="1.0 0.45 0.05 1"/></material>
  <material name="grey"><color rgba="0.55 0.55 0.55 1"/></material>
  <link name="iiwa_link_0">
    <visual><origin xyz="0 0 0.0788"/><geometry><cylinder radius="0.09" length="0.1575"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.0788"/><geometry><cylinder radius="0.09" length="0.1575"/></geometry></collision>
    <inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="iiwa_link_1">
    <visual><origin xyz="0 0 0.1013"/><geometry><cylinder radius="0.075" length="0.2025"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.1013"/><geometry><cylinder radius="0.075" length="0.2025"/></geometry></collision>
    <inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/><child link="iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="320" velocity="1.483530"/>
  </joint>
  <link name="iiwa_link_2">
    <visual><origin xyz="0 0 0.1022"/><geometry><cylinder radius="0.075" length="0.2045"/></geometry><material name="kuka_orange"/></visual>
    <collision><origin xyz="0 0 0.1022"/><geometry><cylinder radius="0.075" length="0.2045"/></geometry></collision>
    <inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/><child link="iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="320" velocity="1.483530"/>
  </joint>
  <link name="iiwa_link_3">
    <visual><origin xyz="0 0 0.1077"/><geometry><cylinder radius="0.07" length="0.2155"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.1077"/><geometry><cylinder radius="0.07" length="0.2155"/></geometry></collision>
    <inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/><child link="iiwa_link_3"/>
    <origin xyz="0 0 0.2045" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="176" velocity="1.745329"/>
  </joint>
  <link name="iiwa_link_4">
    <visual><origin xyz="0 0 0.0922"/><geometry><cylinder radius="0.07" length="0.1845"/></geometry><material name="kuka_orange"/></visual>
    <collision><origin xyz="0 0 0.0922"/><geometry><cylinder radius="0.07" length="0.1845"/></geometry></collision>
    <inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/><child link="iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="176" velocity="1.308997"/>
  </joint>
  <link name="iiwa_link_5">
    <visual><origin xyz="0 0 0.1077"/><geometry><cylinder radius="0.065" length="0.2155"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.1077"/><geometry><cylinder radius="0.065" length="0.2155"/></geometry></collision>
    <inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/><child link="iiwa_link_5"/>
    <origin xyz="0 0 0.1845" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="110" velocity="2.268928"/>
  </joint>
  <link name="iiwa_link_6">
    <visual><origin xyz="0 0 0.0405"/><geometry><cylinder radius="0.06" length="0.0810"/></geometry><material name="kuka_orange"/></visual>
    <collision><origin xyz="0 0 0.0405"/><geometry><cylinder radius="0.06" length="0.0810"/></geometry></collision>
    <inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/><child link="iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="40" velocity="2.356194"/>
  </joint>
  <link name="iiwa_link_7">
    <visual><origin xyz="0 0 0.0225"/><geometry><cylinder radius="0.05" length="0.0450"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.0225"/><geometry><cylinder radius="0.05" length="0.0450"/></geometry></collision>
    <inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/><child link="iiwa_link_7"/>
    <origin xyz="0 0 0.0810" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.054326" upper="3.054326" effort="40" velocity="2.356194"/>
  </joint>
  <link name="flange"/>
  <joint name="flange_joint" type="fixed">
    <parent link="iiwa_link_7"/><child link="flange"/><origin xyz="0 0 0.0450" rpy="0 0 0"/>
  </joint>
</robot>
