<?xml version="1.0"?>
<robot name="planar_4link_worn">
  <material name="base_grey"><color rgba="0.3 0.3 0.3 1"/></material>
  <material name="link_a"><color rgba="0.2 0.4 0.8 1"/></material>
  <material name="link_b"><color rgba="0.9 0.5 0.1 1"/></material>
  <link name="base">
    <visual><geometry><box size="0.2 0.2 0.1"/></geometry><material name="base_grey"/></visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="100" velocity="2"/>
  </joint>
  <link name="link1">
    <visual>
      <origin xyz="0.625 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="1.25"/></geometry>
      <material name="link_a"/>
    </visual>
    <visual><geometry><sphere radius="0.06"/></geometry><material name="base_grey"/></visual>
    <inertial><origin xyz="0.625 0 0"/><mass value="1"/><inertia ixx="0.001" iyy="0.130208" izz="0.130208" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="100" velocity="2"/>
  </joint>
  <link name="link2">
    <visual>
      <origin xyz="0.44 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.88"/></geometry>
      <material name="link_b"/>
    </visual>
    <visual><geometry><sphere radius="0.06"/></geometry><material name="base_grey"/></visual>
    <inertial><origin xyz="0.44 0 0"/><mass value="1"/><inertia ixx="0.001" iyy="0.0645333" izz="0.0645333" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.88 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6283185307179586" upper="0.6283185307179586" effort="100" velocity="2"/>
  </joint>
  <link name="link3">
    <visual>
      <origin xyz="0.575 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="1.15"/></geometry>
      <material name="link_a"/>
    </visual>
    <visual><geometry><sphere radius="0.06"/></geometry><material name="base_grey"/></visual>
    <inertial><origin xyz="0.575 0 0"/><mass value="1"/><inertia ixx="0.001" iyy="0.110208" izz="0.110208" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="1.15 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.3141592653589793" upper="0.3141592653589793" effort="100" velocity="2"/>
  </joint>
  <link name="link4">
    <visual>
      <origin xyz="0.46 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.92"/></geometry>
      <material name="link_b"/>
    </visual>
    <visual><geometry><sphere radius="0.06"/></geometry><material name="base_grey"/></visual>
    <inertial><origin xyz="0.46 0 0"/><mass value="1"/><inertia ixx="0.001" iyy="0.0705333" izz="0.0705333" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link4"/>
    <child link="tool"/>
    <origin xyz="0.92 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool">
    <visual><geometry><sphere radius="0.05"/></geometry><material name="base_grey"/></visual>
  </link>
</robot>
