"""The three-arm observer scenario the observer tests share (law = "observer"): agents 1-3
of the paper's arm_a on the edges 1 -> 2, 2 -> 3, 1 -> 3, only agent 1 hearing the leader,
x_d = (1.7 + 0.2 sin 2t, 0.9 + 0.2 cos 2t) as an exosystem, both banks event-triggered
with model prediction (docs/observer.md)."""

ARMS = """
[robots.a]
link_lengths = [1.5, 1.2]
link_masses = [2.2, 1.8]
com_distances = [0.6, 0.5]
[[agents]]
robot = "a"
q0 = [-0.0905, 1.2416]
[[agents]]
robot = "a"
q0 = [-0.0063, 1.2025]
[[agents]]
robot = "a"
q0 = [0.0136, 1.5296]
[graph]
edges = [{from = 1, to = 2}, {from = 2, to = 3}, {from = 1, to = 3}]
"""


def example_text(t1: float = 2.0) -> str:
    """The example's TOML, with the horizon [0, t1]."""
    return f"""
name = "observer check"
{ARMS}
[desired]
kind = "exosystem"
S = [[0.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, -2.0, 0.0]]
C = [[1.7, 0.2, 0.0], [0.9, 0.0, 0.2]]
w0 = [1.0, 0.0, 1.0]
[control]
law = "observer"
lambda = 5.0
c = 0
k = 40.0
pinned = [1]
inverse = "exact"
[control.observer]
mu = 4.0
[control.leader]
send = "event"
predictor = "model"
threshold = 1e-3
[control.neighbours]
send = "event"
predictor = "model"
threshold = 0.02
min_interval = 0.001
[simulation]
t0 = 0.0
t1 = {t1}
"""
