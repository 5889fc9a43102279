"""armsync's own route (armsync.robots.UrdfArm, JAX): M, C dq + g, the end-effector
position and its Jacobian for benchmarks/routes/arm7.urdf, timed as mjx_bench.py and
adam_bench.py time theirs (a jitted call per evaluation, median of --n calls after warm-up,
1 arm and 6 arms vmapped), and checked against Pinocchio.

Run: python benchmarks/routes/armsync_bench.py [--n 2000]   (the project's environment)
"""
import argparse
import pathlib
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import armsync  # noqa: F401  (float64)
from armsync.robots import UrdfArm, stack_arms

HERE = pathlib.Path(__file__).resolve().parent
ap = argparse.ArgumentParser()
ap.add_argument("--n", type=int, default=2000)
args = ap.parse_args()

arm = UrdfArm.from_file(HERE / "arm7.urdf", tip="ee")


def one(a, q, dq):
    x, jac, mass, cdq, g = a.full_dynamics(q, dq)
    return mass, cdq + g, x, jac


def timed(fn, *inputs):
    start = time.perf_counter()
    jax.block_until_ready(fn(*inputs))
    compile_s = time.perf_counter() - start
    times = []
    for _ in range(args.n):
        start = time.perf_counter()
        jax.block_until_ready(fn(*inputs))
        times.append(time.perf_counter() - start)
    return compile_s, statistics.median(times) * 1e6


rng = np.random.default_rng(0)
q, dq = jnp.asarray(rng.uniform(-1, 1, 7)), jnp.asarray(rng.normal(size=7))
six = stack_arms([arm] * 6)
qs, dqs = jnp.asarray(rng.uniform(-1, 1, (6, 7))), jnp.asarray(rng.normal(size=(6, 7)))
print(f"jax {jax.__version__}, {platform.machine()}, {platform.processor() or 'cpu'}")
c1, t1 = timed(jax.jit(lambda q, dq: one(arm, q, dq)), q, dq)
c6, t6 = timed(jax.jit(jax.vmap(one)), six, qs, dqs)
print(f"1 arm : compile {c1:7.3f} s   median {t1:8.1f} us")
print(f"6 arms: compile {c6:7.3f} s   median {t6:8.1f} us  = {t6 / 6:.1f} us/arm")

import pinocchio as pin  # noqa: E402

model = pin.buildModelFromUrdf(str(HERE / "arm7.urdf"))
data = model.createData()
frame = model.getFrameId("ee")
worst = {}
for _ in range(6):
    qa, va = rng.uniform(-1, 1, 7), rng.normal(size=7)
    mass, bias, x, jac = (np.asarray(v) for v in one(arm, jnp.asarray(qa), jnp.asarray(va)))
    pin.computeJointJacobians(model, data, qa)
    pin.updateFramePlacements(model, data)
    ref = dict(M=pin.crba(model, data, qa), bias=pin.nonLinearEffects(model, data, qa, va),
               x=data.oMf[frame].translation,
               J=pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3])
    ref["M"] = np.triu(ref["M"]) + np.triu(ref["M"], 1).T
    for key, got in dict(M=mass, bias=bias, x=x, J=jac).items():
        worst[key] = max(worst.get(key, 0.0), float(np.max(np.abs(got - ref[key]))))
print("max abs difference from Pinocchio:", ", ".join(f"{k} {v:.2e}" for k, v in worst.items()))
