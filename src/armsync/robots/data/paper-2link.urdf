<?xml version="1.0"?>
<!--
  paper-2link.urdf: robots 1, 3 and 5 of the paper's Section 5.

  Robot: the 2-link revolute planar arm of Section 5 ("Application Examples and Simulation
  Results") of the paper in shared/paper/tracking-synchronization-intermittent-control.md
  (robots 1, 3, 5). The paper takes the dynamics from its reference [30] and gives the numbers in
  the text of Section 5:
    m_11 = 2.2 kg, m_12 = 1.8 kg, l_11 = 1.5 m, l_12 = 1.2 m, l_1c1 = 0.6 m,
    l_1c2 = 0.5 m, I_11 = m_11 l_1c1^2 / 3, I_12 = m_12 l_1c2^2 / 3.
  Values written (float64): l = (1.5, 1.2) m, m = (2.2, 1.8) kg,
  lc = (0.6, 0.5) m, I = (0.264, 0.15) kg m^2.
  These are exactly the numbers of armsync.robots.planar.paper_arms() (first arm), and the
  inertias are armsync PlanarArm's default I_k = m_k lc_k^2 / 3 (computed in float64 and
  written with full precision, so that the file reproduces them bit for bit).

  Units: SI (m, kg, kg m^2, rad).

  Geometry (same convention as armsync's closed-form PlanarArm): the arm moves in the x-y
  plane of "base"; both joints rotate about +z. joint1 at the base origin, joint2 at
  x = l1 on link1's x axis, the tip "tool" fixed at x = l2 on link2's x axis. Link k's centre
  of mass at x = lc_k on its x axis. Gravity is not part of the file (armsync's planar model
  has it along -y; URDF scenarios pass a gravity vector).

  Inertia about the centre of mass: izz = I_k (the only entry that matters for motion about
  z). The paper gives no out-of-plane moments; to make a valid rigid body the link is taken as
  a thin rod along x: iyy = izz = I_k, ixx = 1e-4 * I_k (positive definite, and the
  principal moments satisfy the triangle inequality). ixx and iyy are this file's choice, not
  the paper's; they have no effect on planar motion about z.

  Joints are "continuous": the paper's arm has no joint limits. (Pinocchio models a
  continuous joint with nq = 2 (cos, sin) and nv = 1; build with revolute joints there if
  plain angles are needed.) The paper gives no effort or velocity limits; none are written.
-->
<robot name="paper_2link">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.6 0 0" rpy="0 0 0"/>
      <mass value="2.2"/>
      <inertia ixx="2.64e-05" ixy="0" ixz="0" iyy="0.264" iyz="0" izz="0.264"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="1.5e-05" ixy="0" ixz="0" iyy="0.15" iyz="0" izz="0.15"/>
    </inertial>
  </link>
  <link name="tool"/>
  <joint name="joint1" type="continuous">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="1.2 0 0" rpy="0 0 0"/>
  </joint>
</robot>
