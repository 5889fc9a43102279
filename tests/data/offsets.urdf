<?xml version="1.0"?>
<!-- A test chain for armsync's URDF model (not a real robot): every origin has an offset and
     a rotation, fixed joints sit between moving ones, beyond the tip and off the chain, the
     inertials have offsets, rotations and products of inertia, axes are not unit vectors
     and one joint is prismatic. Used by tests/test_urdf_pinocchio.py against Pinocchio. -->
<robot name="offsets">
  <link name="world"/>
  <joint name="mount" type="fixed">
    <parent link="world"/><child link="base"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.1 0.2 0.3"/>
  </joint>
  <link name="base">
    <inertial><origin xyz="0 0 0.05"/><mass value="5"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0.02 0.01 0.2" rpy="0.05 -0.1 0.4"/>
    <axis xyz="0 0 2"/>
    <limit lower="-2.5" upper="2.5" effort="100" velocity="2"/>
  </joint>
  <link name="l1">
    <inertial><origin xyz="0.03 0.01 0.1" rpy="0.3 0.1 -0.2"/><mass value="3.1"/>
      <inertia ixx="0.05" ixy="0.002" ixz="-0.001" iyy="0.06" iyz="0.003" izz="0.02"/></inertial>
  </link>
  <joint name="f1" type="fixed">
    <parent link="l1"/><child link="l1b"/>
    <origin xyz="0.0 0.05 0.25" rpy="-0.2 0.1 0.05"/>
  </joint>
  <link name="l1b">
    <inertial><origin xyz="0.01 0 0.02"/><mass value="0.7"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.002"/></inertial>
  </link>
  <joint name="sensor" type="fixed">
    <parent link="l1"/><child link="sensor_link"/>
    <origin xyz="0.04 -0.03 0.05" rpy="0 0.5 0"/>
  </joint>
  <link name="sensor_link">
    <inertial><origin xyz="0 0 0.01"/><mass value="0.2"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0001"/></inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1b"/><child link="l2"/>
    <origin xyz="0.01 0.0 0.05" rpy="1.5708 0 0.1"/>
    <axis xyz="0 0.3 1"/>
    <limit lower="-2" upper="2" effort="100" velocity="2"/>
  </joint>
  <link name="l2">
    <inertial><origin xyz="0.15 0.02 -0.01" rpy="0 0 0.2"/><mass value="2.4"/>
      <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.04" iyz="0.0005" izz="0.045"/></inertial>
  </link>
  <joint name="j3" type="prismatic">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0.02 0.01" rpy="0 -0.3 0.2"/>
    <axis xyz="1 0.1 0"/>
    <limit lower="-0.1" upper="0.2" effort="100" velocity="1"/>
  </joint>
  <link name="l3">
    <inertial><origin xyz="0.05 0 0"/><mass value="1.3"/>
      <inertia ixx="0.002" ixy="0" ixz="0.0003" iyy="0.006" iyz="0" izz="0.006"/></inertial>
  </link>
  <joint name="j4" type="continuous">
    <parent link="l3"/><child link="l4"/>
    <origin xyz="0.1 0.0 -0.02" rpy="0.4 0.3 -0.6"/>
    <axis xyz="1 0 0"/>
  </joint>
  <link name="l4">
    <inertial><origin xyz="0.02 0.01 0.03" rpy="0.1 0.2 0.3"/><mass value="0.9"/>
      <inertia ixx="0.003" ixy="0.0001" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial>
  </link>
  <joint name="tool_mount" type="fixed">
    <parent link="l4"/><child link="tool"/>
    <origin xyz="0.05 0.02 0.08" rpy="0.2 -0.1 0.3"/>
  </joint>
  <link name="tool">
    <inertial><origin xyz="0 0 0.02"/><mass value="0.4"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0003"/></inertial>
  </link>
  <joint name="beyond" type="fixed">
    <parent link="tool"/><child link="tcp"/>
    <origin xyz="0 0 0.1"/>
  </joint>
  <link name="tcp">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
  </link>
</robot>
