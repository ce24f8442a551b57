<?xml version="1.0"?>
<!-- arm6: a 6-DoF revolute arm (z-y-y-z-y-z axes, spherical wrist) with primitive geometry.
     Joint origins are the link lengths [m]; limits [rad]; masses [kg], inertias of solid cylinders. -->
<robot name="arm6">
  <material name="grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="blue"><color rgba="0.20 0.40 0.80 1"/></material>
  <material name="orange"><color rgba="0.90 0.50 0.10 1"/></material>
  <link name="base">
    <visual><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><box size="0.24 0.24 0.10"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><box size="0.24 0.24 0.10"/></geometry></collision>
    <inertial><origin xyz="0 0 0.05"/><mass value="8"/><inertia ixx="0.045067" iyy="0.045067" izz="0.0768" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="150" velocity="2.0"/>
  </joint>
  <link name="link1">
    <visual><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry><material name="blue"/></visual>
    <visual><geometry><sphere radius="0.075"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry></collision>
    <inertial><origin xyz="0 0 0.1"/><mass value="4.0"/><inertia ixx="0.0169333" iyy="0.0169333" izz="0.0072" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.4" upper="2.0" effort="150" velocity="2.0"/>
  </joint>
  <link name="link2">
    <visual><origin xyz="0 0 0.225" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.45"/></geometry><material name="orange"/></visual>
    <visual><geometry><sphere radius="0.0625"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.225" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.45"/></geometry></collision>
    <inertial><origin xyz="0 0 0.225"/><mass value="6.0"/><inertia ixx="0.105" iyy="0.105" izz="0.0075" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.45" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="3.0" effort="80" velocity="2.5"/>
  </joint>
  <link name="link3">
    <visual><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.2"/></geometry><material name="blue"/></visual>
    <visual><geometry><sphere radius="0.05625"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.2"/></geometry></collision>
    <inertial><origin xyz="0 0 0.1"/><mass value="2.5"/><inertia ixx="0.00959896" iyy="0.00959896" izz="0.00253125" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="30" velocity="3.0"/>
  </joint>
  <link name="link4">
    <visual><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.2"/></geometry><material name="orange"/></visual>
    <visual><geometry><sphere radius="0.05"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.2"/></geometry></collision>
    <inertial><origin xyz="0 0 0.1"/><mass value="2.0"/><inertia ixx="0.00746667" iyy="0.00746667" izz="0.0016" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="3.4" effort="30" velocity="3.0"/>
  </joint>
  <link name="link5">
    <visual><origin xyz="0 0 0.04" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.08"/></geometry><material name="blue"/></visual>
    <visual><geometry><sphere radius="0.04375"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.04" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.08"/></geometry></collision>
    <inertial><origin xyz="0 0 0.04"/><mass value="1.0"/><inertia ixx="0.000839583" iyy="0.000839583" izz="0.0006125" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="20" velocity="3.5"/>
  </joint>
  <link name="link6">
    <visual><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.02"/></geometry><material name="grey"/></visual>
    <visual><geometry><sphere radius="0.05"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.02"/></geometry></collision>
    <inertial><origin xyz="0 0 0.01"/><mass value="0.3"/><inertia ixx="0.00013" iyy="0.00013" izz="0.00024" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link6"/>
    <child link="tool"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
  </joint>
  <link name="tool">
    <visual><origin xyz="0 0 -0.04" rpy="0 0 0"/><geometry><cylinder radius="0.01" length="0.08"/></geometry><material name="grey"/></visual>
    <visual><geometry><sphere radius="0.015"/></geometry><material name="orange"/></visual>
  </link>
</robot>
