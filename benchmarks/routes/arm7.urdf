<?xml version="1.0"?>
<robot name="arm7">
  <mujoco><compiler discardvisual="true" fusestatic="false" angle="radian"/></mujoco>
  <link name="link0"><inertial><origin xyz="0 0 0.05"/><mass value="5.0"/><inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.02"/></inertial></link>
  <link name="link1"><inertial><origin xyz="0 -0.03 -0.05" rpy="0 0 0"/><mass value="4.0"/><inertia ixx="0.03" ixy="0" ixz="0" iyy="0.028" iyz="0" izz="0.01"/></inertial></link>
  <joint name="joint1" type="revolute"><parent link="link0"/><child link="link1"/><origin xyz="0 0 0.333" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="87" velocity="2.5"/><dynamics damping="0" friction="0"/></joint>
  <link name="link2"><inertial><origin xyz="0 -0.05 0.03" rpy="0 0 0"/><mass value="3.5"/><inertia ixx="0.025" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.012"/></inertial></link>
  <joint name="joint2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="87" velocity="2.5"/><dynamics damping="0" friction="0"/></joint>
  <link name="link3"><inertial><origin xyz="0.03 0.02 -0.05" rpy="0 0 0"/><mass value="3.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.018" iyz="0" izz="0.01"/></inertial></link>
  <joint name="joint3" type="revolute"><parent link="link2"/><child link="link3"/><origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="87" velocity="2.5"/><dynamics damping="0" friction="0"/></joint>
  <link name="link4"><inertial><origin xyz="-0.03 0.05 0.03" rpy="0 0 0"/><mass value="2.5"/><inertia ixx="0.015" ixy="0" ixz="0" iyy="0.014" iyz="0" izz="0.008"/></inertial></link>
  <joint name="joint4" type="revolute"><parent link="link3"/><child link="link4"/><origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="87" velocity="2.5"/><dynamics damping="0" friction="0"/></joint>
  <link name="link5"><inertial><origin xyz="0 0.04 -0.1" rpy="0 0 0"/><mass value="2.5"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.018" iyz="0" izz="0.006"/></inertial></link>
  <joint name="joint5" type="revolute"><parent link="link4"/><child link="link5"/><origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="87" velocity="2.5"/><dynamics damping="0" friction="0"/></joint>
  <link name="link6"><inertial><origin xyz="0.04 0 0" rpy="0 0 0"/><mass value="2.0"/><inertia ixx="0.006" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.004"/></inertial></link>
  <joint name="joint6" type="revolute"><parent link="link5"/><child link="link6"/><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="87" velocity="2.5"/><dynamics damping="0" friction="0"/></joint>
  <link name="link7"><inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="1.5"/><inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.003"/></inertial></link>
  <joint name="joint7" type="revolute"><parent link="link6"/><child link="link7"/><origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="87" velocity="2.5"/><dynamics damping="0" friction="0"/></joint>
  <link name="ee"><inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <joint name="ee_joint" type="fixed"><parent link="link7"/><child link="ee"/><origin xyz="0 0 0.107" rpy="0 0 0"/></joint>
</robot>
