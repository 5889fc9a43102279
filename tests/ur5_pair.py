"""A two-UR5 scenario (URDF arms, 3-D position task, 0.2 s) shared by the 3-D figure and
animation tests."""

UR5_PAIR = """
name = "ur5-pair"
[robots.left]
kind = "urdf"
model = "ur5"
[robots.right]
kind = "urdf"
model = "ur5"
base_xyz = [1.25, 0.2184, 0.0]
base_rpy = [0.0, 0.0, 3.141593]
[[agents]]
robot = "left"
q0 = [0.0, -1.2, 1.5, -1.9, -1.57, 0.0]
[[agents]]
robot = "right"
q0 = [0.0, -1.2, 1.5, -1.9, -1.57, 0.0]
[graph]
edges = [{from = 1, to = 2}]
[desired]
x = ["0.6 + 0.05*sin(2*t)", "0.1 + 0.05*cos(2*t)", "0.3 + 0.03*sin(4*t)"]
[control]
law = "continuous"
lambda = 10
c = 20
pin_count = 1
k = 50
[simulation]
t0 = 0.0
t1 = 0.2
"""
