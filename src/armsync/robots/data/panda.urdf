<?xml version="1.0"?>
<!--
  panda.urdf: Franka Emika (Franka Robotics) Panda, 7 revolute joints (redundant), no hand,
  tip = panda_link8 (the flange). No meshes; inertials, joints and limits only.

  Kinematics and joint limits: github.com/frankaemika/franka_ros, snapshot at commit
  c11f000c2737acc22ed8dfeff40555b2644a4294 (2023-12-20):
    - franka_description/robots/common/franka_arm.xacro: joint origins of panda_joint1..7 and
      the fixed panda_joint8 (flange, 0.107 m along z of panda_link7); all axes 0 0 1.
      These are Franka's documented modified-DH parameters (Craig): d1 = 0.333, d3 = 0.316,
      a4 = 0.0825, a5 = -0.0825, d5 = 0.384, a7 = 0.088, d_F = 0.107 m, alpha = 0, -pi/2,
      pi/2, pi/2, -pi/2, pi/2, pi/2 (also in github.com/marcocognetti/FrankaEmikaPandaDynModel
      matlab/utils/Load_Franka_DH.m). pi/2 is written as 1.5707963267948966.
    - franka_description/robots/panda/joint_limits.yaml: position limits [rad], velocity
      limits [rad/s] and efforts [N m] of joints 1..7 (Franka's datasheet values).

  Inertials of panda_link0..7: franka_description/robots/common/inertial.yaml of the same
  commit, copied verbatim. That file says: "This file does not contain official inertial
  properties of panda robot. The values are from the identification results published in"
  C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic Identification of
  the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using Penalty-Based
  Optimization", IEEE Robotics and Automation Letters 4(4), 2019. Checked against the
  paper's supplementary material (Tables VIII and IX, column p-hat, "revised version:
  October 15th, 2019", pdf/RA-L_2019_PandaDynIdent_SUPPLEMENTARY_MATERIAL.pdf, and
  matlab/ConvertDynPars2VREP/DynPars2VREP.m in github.com/marcocognetti/FrankaEmikaPandaDynModel
  at commit 24d85ce4e648e2e894c832bfeee9b16711eb1a1a): masses, centres of mass and tensors of
  links 1..7 agree digit for digit. The tensors are barycentric (about the centre of mass),
  with axes parallel to the link frame (= the modified-DH frame), which is what a URDF
  <inertia> with rpy 0 0 0 means.
  Two values are not from the paper:
    - link1's centre-of-mass z (-0.04762 m) is franka_ros's choice: the paper reports c1z as
      "*" (don't care), since it cannot affect the dynamics of a fixed-base arm (link 1 turns
      about its own z axis, which stays vertical);
    - link0's inertial (fixed to the ground, no effect on the dynamics) is franka_ros's, not
      identified in the paper.
  Every moving link's tensor is positive definite and satisfies the triangle inequality of
  principal moments (smallest relative margin: link2, 5.5e-5); nothing had to be fixed.
  Friction (identified in the paper, Table I of the supplement) and the joint elasticity /
  damping of the xacro's <dynamics> are not included. No gripper (panda_hand) mass.
  Units: SI (m, kg, kg m^2, rad, rad/s, N m).

  At q = 0 (outside joint 4's limits, but the reference configuration of the DH table)
  panda_link8 is at (0.088, 0, 0.926) m in panda_link0 with its z axis pointing down.
-->
<robot name="panda">
  <link name="panda_link0">
    <inertial>
      <origin xyz="-0.041018 -0.00014 0.049974" rpy="0 0 0"/>
      <mass value="0.629769"/>
      <inertia ixx="0.00315" ixy="8.2904E-07" ixz="0.00015" iyy="0.00388" iyz="8.2299E-06" izz="0.004285"/>
    </inertial>
  </link>
  <link name="panda_link1">
    <inertial>
      <origin xyz="0.003875 0.002081 -0.04762" rpy="0 0 0"/>
      <mass value="4.970684"/>
      <inertia ixx="0.70337" ixy="-0.00013900" ixz="0.0067720" iyy="0.70661" iyz="0.019169" izz="0.0091170"/>
    </inertial>
  </link>
  <link name="panda_link2">
    <inertial>
      <origin xyz="-0.003141 -0.02872 0.003495" rpy="0 0 0"/>
      <mass value="0.646926"/>
      <inertia ixx="0.0079620" ixy="-3.9250e-3" ixz="1.0254e-02" iyy="2.8110e-02" iyz="7.0400e-04" izz="2.5995e-02"/>
    </inertial>
  </link>
  <link name="panda_link3">
    <inertial>
      <origin xyz="2.7518e-02 3.9252e-02 -6.6502e-02" rpy="0 0 0"/>
      <mass value="3.228604"/>
      <inertia ixx="3.7242e-02" ixy="-4.7610e-03" ixz="-1.1396e-02" iyy="3.6155e-02" iyz="-1.2805e-02" izz="1.0830e-02"/>
    </inertial>
  </link>
  <link name="panda_link4">
    <inertial>
      <origin xyz="-5.317e-02 1.04419e-01 2.7454e-02" rpy="0 0 0"/>
      <mass value="3.587895"/>
      <inertia ixx="2.5853e-02" ixy="7.7960e-03" ixz="-1.3320e-03" iyy="1.9552e-02" iyz="8.6410e-03" izz="2.8323e-02"/>
    </inertial>
  </link>
  <link name="panda_link5">
    <inertial>
      <origin xyz="-1.1953e-02 4.1065e-02 -3.8437e-02" rpy="0 0 0"/>
      <mass value="1.225946"/>
      <inertia ixx="3.5549e-02" ixy="-2.1170e-03" ixz="-4.0370e-03" iyy="2.9474e-02" iyz="2.2900e-04" izz="8.6270e-03"/>
    </inertial>
  </link>
  <link name="panda_link6">
    <inertial>
      <origin xyz="6.0149e-02 -1.4117e-02 -1.0517e-02" rpy="0 0 0"/>
      <mass value="1.666555"/>
      <inertia ixx="1.9640e-03" ixy="1.0900e-04" ixz="-1.1580e-03" iyy="4.3540e-03" iyz="3.4100e-04" izz="5.4330e-03"/>
    </inertial>
  </link>
  <link name="panda_link7">
    <inertial>
      <origin xyz="1.0517e-02 -4.252e-03 6.1597e-02" rpy="0 0 0"/>
      <mass value="7.35522e-01"/>
      <inertia ixx="1.2516e-02" ixy="-4.2800e-04" ixz="-1.1960e-03" iyy="1.0027e-02" iyz="-7.4100e-04" izz="4.8150e-03"/>
    </inertial>
  </link>
  <link name="panda_link8"/>

  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87.0" velocity="2.1750"/>
  </joint>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87.0" velocity="2.1750"/>
  </joint>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87.0" velocity="2.1750"/>
  </joint>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87.0" velocity="2.1750"/>
  </joint>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12.0" velocity="2.6100"/>
  </joint>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12.0" velocity="2.6100"/>
  </joint>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12.0" velocity="2.6100"/>
  </joint>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
</robot>
