# Writes arm7.urdf: 7-revolute Panda-like chain (modified-DH style origins), no meshes.
import pathlib
HERE = pathlib.Path(__file__).resolve().parent
import math
pi2 = math.pi / 2
# (xyz, rpy) of each joint origin relative to parent link frame (Panda URDF convention)
joints = [
    ((0, 0, 0.333), (0, 0, 0)),
    ((0, 0, 0), (-pi2, 0, 0)),
    ((0, -0.316, 0), (pi2, 0, 0)),
    ((0.0825, 0, 0), (pi2, 0, 0)),
    ((-0.0825, 0.384, 0), (-pi2, 0, 0)),
    ((0, 0, 0), (pi2, 0, 0)),
    ((0.088, 0, 0), (pi2, 0, 0)),
]
masses = [4.0, 3.5, 3.0, 2.5, 2.5, 2.0, 1.5]
# com offsets (in each link's own frame) and diagonal inertias (valid: triangle inequality)
coms = [(0, -0.03, -0.05), (0, -0.05, 0.03), (0.03, 0.02, -0.05), (-0.03, 0.05, 0.03),
        (0, 0.04, -0.1), (0.04, 0, 0), (0, 0, 0.05)]
inert = [(0.03, 0.028, 0.01), (0.025, 0.02, 0.012), (0.02, 0.018, 0.01), (0.015, 0.014, 0.008),
         (0.02, 0.018, 0.006), (0.006, 0.005, 0.004), (0.004, 0.004, 0.003)]
lines = ['<?xml version="1.0"?>', '<robot name="arm7">',
         '  <mujoco><compiler discardvisual="true" fusestatic="false" angle="radian"/></mujoco>',
         '  <link name="link0"><inertial><origin xyz="0 0 0.05"/><mass value="5.0"/>'
         '<inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.02"/></inertial></link>']
for i, ((xyz, rpy), m, c, I) in enumerate(zip(joints, masses, coms, inert), start=1):
    lines.append(f'  <link name="link{i}"><inertial><origin xyz="{c[0]} {c[1]} {c[2]}" rpy="0 0 0"/>'
                 f'<mass value="{m}"/><inertia ixx="{I[0]}" ixy="0" ixz="0" iyy="{I[1]}" iyz="0" izz="{I[2]}"/>'
                 f'</inertial></link>')
    lines.append(f'  <joint name="joint{i}" type="revolute"><parent link="link{i-1}"/><child link="link{i}"/>'
                 f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
                 f'<axis xyz="0 0 1"/><limit lower="-2.9" upper="2.9" effort="87" velocity="2.5"/>'
                 f'<dynamics damping="0" friction="0"/></joint>')
# end-effector flange link (fixed joint), d_F = 0.107, with an inertial so it is kept as a body
lines.append('  <link name="ee"><inertial><origin xyz="0 0 0"/><mass value="0.1"/>'
             '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>')
lines.append('  <joint name="ee_joint" type="fixed"><parent link="link7"/><child link="ee"/>'
             '<origin xyz="0 0 0.107" rpy="0 0 0"/></joint>')
lines.append('</robot>')
open(str(HERE / "arm7.urdf"), 'w').write('\n'.join(lines) + '\n')
print('wrote arm7.urdf')
