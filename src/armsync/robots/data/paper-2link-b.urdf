<?xml version="1.0"?>
<!--
  paper-2link-b.urdf: robots 2, 4 and 6 of the paper's Section 5.

  Robot: the 2-link revolute planar arm of Section 5 ("Application Examples and Simulation
  Results") of the paper in shared/paper/tracking-synchronization-intermittent-control.md
  (robots 2, 4, 6). The paper takes the dynamics from its reference [30] and gives the numbers in
  the text of Section 5:
    m_21 = (1 - 0.1) m_11, m_22 = (1 + 0.1) m_12, l_21 = (1 - 0.1) l_11,
    l_22 = (1 + 0.1) l_12, l_2c1 = (1 - 0.05) l_1c1, l_2c2 = (1 + 0.05) l_1c2,
    I_21 = m_21 l_2c1^2 / 3, I_22 = m_22 l_2c2^2 / 3, with robot 1's m_11 = 2.2 kg,
    m_12 = 1.8 kg, l_11 = 1.5 m, l_12 = 1.2 m, l_1c1 = 0.6 m, l_1c2 = 0.5 m.
  Values written (float64): l = (1.35, 1.32) m, m = (1.9800000000000002, 1.9800000000000002) kg,
  lc = (0.57, 0.525) m, I = (0.214434, 0.18191250000000003) kg m^2.
  These are exactly the numbers of armsync.robots.planar.paper_arms() (second arm), and the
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
<robot name="paper_2link_b">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.57 0 0" rpy="0 0 0"/>
      <mass value="1.9800000000000002"/>
      <inertia ixx="2.1443400000000002e-05" ixy="0" ixz="0" iyy="0.214434" iyz="0" izz="0.214434"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.525 0 0" rpy="0 0 0"/>
      <mass value="1.9800000000000002"/>
      <inertia ixx="1.8191250000000003e-05" ixy="0" ixz="0" iyy="0.18191250000000003" iyz="0" izz="0.18191250000000003"/>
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
    <origin xyz="1.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="1.32 0 0" rpy="0 0 0"/>
  </joint>
</robot>
