<?xml version="1.0"?>
<!--
  ur5.urdf: Universal Robots UR5 (CB3), 6 revolute joints, no meshes, inertials and joints only.

  Source (all numbers copied from it): Universal Robots' own ROS 2 description,
    github.com/UniversalRobots/Universal_Robots_ROS2_Description, snapshot at commit
    2221ec0f720fb1af99339eb891639b499b62f1da (2024-10-14):
    - config/ur5/default_kinematics.yaml (last changed in 2fdeae0c): joint origins
      (x y z roll pitch yaw of shoulder, upper_arm, forearm, wrist_1, wrist_2, wrist_3);
      these are UR's published DH parameters d1 = 0.089159, a2 = -0.425, a3 = -0.39225,
      d4 = 0.10915, d5 = 0.09465, d6 = 0.0823 m in URDF form;
    - config/ur5/physical_parameters.yaml (last changed in 60e6974c, "Update dynamic
      properties (#195)", 2024-09-20): link masses, centres of mass (the file says: "model
      referring to https://www.universal-robots.com/articles/ur/application-installation/
      dh-parameters-for-calculations-of-kinematics-and-dynamics/") and inertia tensors
      (the file says: "generated using cylinder approximation");
    - config/ur5/joint_limits.yaml: position, velocity and effort limits (the file cites the
      UR5 User Manual CB3 v3.13 and UR's "Max. joint torques" article);
    - urdf/ur_macro.xacro: how these are assembled (frames, axes, fixed joints).
  Units: SI (m, kg, kg m^2, rad, rad/s, N m).

  Changes from the xacro, none of which changes the kinematics or dynamics:
    - The massless base_link and the fixed joint base_link -> base_link_inertia
      (rpy 0 0 pi) are merged: shoulder_pan_joint's origin is the composition
      Rz(pi) * [xyz 0 0 0.089159], written as xyz="0 0 0.089159" rpy="0 0 pi" (a rotation
      about z commutes with a translation along z). base_link is REP-103 aligned (x forward),
      as in the source; UR's controller "Base" frame is base_link rotated by pi about z.
    - base_link carries base_link_inertia's inertial (base_mass 4.0 kg, "This mass might be
      incorrect" in the source; cylinder_inertial radius 0.06, length 0.05, with the
      xacro's 0.0833333 factor: ixx = iyy = 0.0833333*4*(3*0.06^2+0.05^2) = 0.00443333156,
      izz = 0.5*4*0.06^2 = 0.0072). It is fixed to the ground and does not move.
    - wrist_3_link -> flange (rpy 0 -pi/2 -pi/2) -> tool0 (rpy pi/2 0 pi/2) is one fixed
      joint wrist_3_link -> tool0; the two rotations compose to the identity, so its origin
      is zero. The ft_frame and base frames are omitted.
    - upper_arm and forearm inertias: the source gives a cylinder tensor (axis along z) with
      an inertial origin rpy = "0 1.570796326794897 0". Rotating by pitch pi/2 swaps the x and
      z entries of a diagonal tensor, so here the tensor is written already expressed in the
      link frame (ixx <- izz, izz <- ixx) with rpy 0 0 0. Same body, no rounding.
  Noted, not changed: the source's forearm tensor (izz = 0.004095 = 0.5*2.275*0.06^2,
  ixx = 0.0312168... = 2.275*(3*0.06^2+0.39225^2)/12) was generated with the older forearm
  mass 2.275 kg (ros-industrial/universal_robot's ur_description/config/ur5/
  physical_parameters.yaml), while its forearm_mass is 2.33 kg (changed in aa2db087, "Fix masses
  of robot links (#187)", to match UR's specification). Both are copied as the source has them.
  Every tensor is positive definite and satisfies the triangle inequality of principal
  moments; none had to be fixed.
  Joint limits: +-360 deg (+-2 pi) for all joints except the elbow, which the source limits
  to +-180 deg (+-pi) (see the comment in joint_limits.yaml); 180 deg/s (pi rad/s) for all;
  efforts 150, 150, 150, 28, 28, 28 N m.

  At q = 0 the tool0 origin is at (0.81725, 0.19145, -0.005491) m in base_link
  (= -(a2 + a3), d4 + d6, d1 - d5), i.e. (-0.81725, -0.19145, -0.005491) in UR's "Base".
-->
<robot name="ur5">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.00443333156" ixy="0" ixz="0" iyy="0.00443333156" iyz="0" izz="0.0072"/>
    </inertial>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0.0 -0.00193 -0.02561" rpy="0 0 0"/>
      <mass value="3.7000"/>
      <inertia ixx="0.014972358333333331" ixy="0" ixz="0" iyy="0.014972358333333331" iyz="0" izz="0.01040625"/>
    </inertial>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2125 0.0 0.11336" rpy="0 0 0"/>
      <mass value="8.3930"/>
      <inertia ixx="0.0151074" ixy="0" ixz="0" iyy="0.13388583541666665" iyz="0" izz="0.13388583541666665"/>
    </inertial>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.24225 0.0 0.0265" rpy="0 0 0"/>
      <mass value="2.33"/>
      <inertia ixx="0.004095" ixy="0" ixz="0" iyy="0.031216803515624995" iyz="0" izz="0.031216803515624995"/>
    </inertial>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0.0 -0.01634 -0.0018" rpy="0 0 0"/>
      <mass value="1.2190"/>
      <inertia ixx="0.002013889583333333" ixy="0" ixz="0" iyy="0.002013889583333333" iyz="0" izz="0.0021942"/>
    </inertial>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0.0 0.01634 -0.0018" rpy="0 0 0"/>
      <mass value="1.2190"/>
      <inertia ixx="0.0018310395833333333" ixy="0" ixz="0" iyy="0.0018310395833333333" iyz="0" izz="0.0021942"/>
    </inertial>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0.0 0.0 -0.001159" rpy="0 0 0"/>
      <mass value="0.1879"/>
      <inertia ixx="8.062475833333332e-05" ixy="0" ixz="0" iyy="8.062475833333332e-05" iyz="0" izz="0.0001321171875"/>
    </inertial>
  </link>
  <link name="tool0"/>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0.10915" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.09465 -1.941303950897609e-11" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.0823 -1.688001216681175e-11" rpy="1.570796326589793 3.141592653589793 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint-tool0" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
