"""adam-robotics (adam.jax.KinDynComputations) benchmark: M, C dq + g, EE pos + Jacobian for arm7.urdf.

Run (after make_ref.py):  <venv>/bin/python benchmarks/routes/adam_bench.py [--n 2000]
  venvs: adam (adam 0.5.0 + jax 0.6.0), adam10 (adam 0.3.4 + jax 0.10.2), adam5j10 (adam 0.5.0 + jax 0.10.2, pin bypassed)
adam is floating-base: M is (6+n)^2, bias (6+n), J 6x(6+n) (MIXED repr: [lin; ang]); we take joint blocks with
base_transform = I4, base_velocity = 0, which equals the fixed-base quantities.
"""
import pathlib
HERE = pathlib.Path(__file__).resolve().parent
import argparse, os, time, warnings
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import importlib.metadata as md
from adam.jax import KinDynComputations

if os.environ.get("ADAM_PATCH_DEVICE") == "1":
    # workaround for adam 0.5.0 + jax >= 0.7-ish: array-api-compat's device(ref) gives a Sharding that
    # jnp.asarray(..., device=...) rejects under tracing ('SingleDeviceSharding' has no attribute 'spec')
    import dataclasses, adam.jax.computations as _c
    _orig = _c.spec_from_reference
    _c.spec_from_reference = lambda ref: dataclasses.replace(_orig(ref), device=None)
    print("ADAM_PATCH_DEVICE: spec_from_reference device -> None")

ap = argparse.ArgumentParser()
ap.add_argument("--n", type=int, default=2000)
ap.add_argument("--max_s", type=float, default=1e9)
args = ap.parse_args()
print(f"jax {jax.__version__} adam-robotics {md.version('adam-robotics')} backend {jax.default_backend()} "
      f"x64 {jax.config.jax_enable_x64}  XLA_FLAGS={os.environ.get('XLA_FLAGS')}")
ref = np.load(str(HERE / "ref.npz"))
g = np.concatenate([ref["gravity"], np.zeros(3)])            # MuJoCo's 9.81 (adam default is 9.80665)
joints = [f"joint{i}" for i in range(1, 8)]
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    kd = KinDynComputations(str(HERE / "arm7.urdf"), joints, gravity=jnp.asarray(g))
    print(f"model build {time.perf_counter()-t0:.3f} s, NDoF {kd.NDoF}")

H = jnp.eye(4, dtype=jnp.float64); v0 = jnp.zeros(6, dtype=jnp.float64)

def one(q, dq):
    M = kd.mass_matrix(H, q)[6:, 6:]
    h = kd.bias_force(H, q, v0, dq)[6:]
    T = kd.forward_kinematics("ee", H, q)
    J = kd.jacobian("ee", H, q)[:, 6:]
    return M, h, T[:3, 3], J[:3], J[3:]

f1 = jax.jit(one); fb = jax.jit(jax.vmap(one))

def bench(f, *a, n):
    t0 = time.perf_counter(); out = jax.block_until_ready(f(*a)); tc = time.perf_counter() - t0
    for _ in range(50): jax.block_until_ready(f(*a))
    ts = []; start = time.perf_counter()
    for _ in range(n):
        t = time.perf_counter(); jax.block_until_ready(f(*a)); ts.append(time.perf_counter() - t)
        if time.perf_counter() - start > args.max_s: break
    ts = np.array(ts) * 1e6
    return out, tc, np.median(ts), np.percentile(ts, 10), np.percentile(ts, 90), len(ts)

names = ["M", "bias", "ee_pos", "jacp", "jacr"]
qb = jnp.asarray(ref["qpos"]); vb = jnp.asarray(ref["qvel"])
o1, c1, m1, a1, b1, n1 = bench(f1, qb[0], vb[0], n=args.n)
ob, cb, mb, ab, bb, nb = bench(fb, qb, vb, n=args.n)
print("dtypes: " + ", ".join(f"{k}:{o.dtype}" for k, o in zip(names, ob)))
print(f"  1 arm : compile {c1:7.3f} s   median {m1:8.1f} us  (p10 {a1:.1f}, p90 {b1:.1f}, {n1} calls)")
print(f"  6 arms: compile {cb:7.3f} s   median {mb:8.1f} us  (p10 {ab:.1f}, p90 {bb:.1f}, {nb} calls)  = {mb/6:.1f} us/arm")
err = {k: max(float(np.max(np.abs(np.asarray(ob[j]) - ref[k]))),
              float(np.max(np.abs(np.asarray(o1[j]) - ref[k][0])))) for j, k in enumerate(names)}
print("  max abs err vs MuJoCo C: " + ", ".join(f"{k} {v:.2e}" for k, v in err.items()))
