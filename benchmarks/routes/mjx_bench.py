"""MJX (mujoco.mjx, JAX impl) benchmark: M, C dq + g, EE site pos + Jacobian for a 7-DoF URDF arm.

Run:  <venv>/bin/python benchmarks/routes/mjx_bench.py [--n 2000]
      XLA_FLAGS=--xla_cpu_use_fusion_emitters=false <venv>/bin/python benchmarks/routes/mjx_bench.py
Variants:
  public          mjx.fwd_position + mjx.fwd_velocity (default model: joint limits on)
  public_nocons   same, model.opt.disableflags |= CONSTRAINT|LIMIT|CONTACT
  minimal         private mujoco.mjx._src.smooth: kinematics, com_pos, crb, com_vel, rne only
"""
import pathlib
HERE = pathlib.Path(__file__).resolve().parent
import argparse, os, time
import numpy as np
import jax
jax.config.update("jax_enable_x64", os.environ.get("MJX_X64", "1") == "1")  # MJX_X64=0 only for diagnosis
import jax.numpy as jnp
import mujoco
from mujoco import mjx
from mujoco.mjx._src import smooth

URDF = str(HERE / "arm7.urdf")
ap = argparse.ArgumentParser()
ap.add_argument("--n", type=int, default=2000)
ap.add_argument("--max_s", type=float, default=1e9, help="cap on timing-loop seconds per measurement")
ap.add_argument("--variants", default="public,public_nocons,minimal")
args = ap.parse_args()


def build_model(nocons=False):
    spec = mujoco.MjSpec.from_file(URDF)          # URDF has no sites: add one at the flange body
    ee = spec.body("ee")
    ee.add_site(name="ee_site", pos=[0.0, 0.0, 0.0])
    m = spec.compile()
    if nocons:
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
                                  | mujoco.mjtDisableBit.mjDSBL_LIMIT
                                  | mujoco.mjtDisableBit.mjDSBL_CONTACT)
    assert np.all(m.dof_damping == 0) and np.all(m.dof_armature == 0)
    return m


def make_fn(mx, dx0, sid, bid, variant):
    def one(qpos, qvel):
        d = dx0.replace(qpos=qpos, qvel=qvel)
        if variant == "minimal":
            d = smooth.kinematics(mx, d)
            d = smooth.com_pos(mx, d)
            d = smooth.crb(mx, d)
            d = smooth.com_vel(mx, d)
            d = smooth.rne(mx, d)
        else:
            d = mjx.fwd_position(mx, d)
            d = mjx.fwd_velocity(mx, d)
        M = mjx.full_m(mx, d)
        p = d.site_xpos[sid]
        jacp, jacr = mjx.jac(mx, d, p, bid)
        return M, d.qfrc_bias, p, jacp.T, jacr.T
    return jax.jit(one), jax.jit(jax.vmap(one))


def bench(f, *a, n):
    t0 = time.perf_counter()
    out = jax.block_until_ready(f(*a))
    t_compile = time.perf_counter() - t0
    for _ in range(50):
        jax.block_until_ready(f(*a))
    ts = []
    start = time.perf_counter()
    for i in range(n):
        t = time.perf_counter()
        jax.block_until_ready(f(*a))
        ts.append(time.perf_counter() - t)
        if time.perf_counter() - start > args.max_s:
            break
    ts = np.array(ts)
    return out, t_compile, np.median(ts) * 1e6, np.percentile(ts, 10) * 1e6, np.percentile(ts, 90) * 1e6, len(ts)


def c_reference(m, qpos, qvel, sid):
    d = mujoco.MjData(m)
    d.qpos[:] = qpos; d.qvel[:] = qvel
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv)); mujoco.mj_fullM(m, d, M)
    jp_ = np.zeros((3, m.nv)); jr_ = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp_, jr_, sid)
    return M, d.qfrc_bias.copy(), d.site_xpos[sid].copy(), jp_, jr_


print(f"jax {jax.__version__} jaxlib {jax.lib.__version__ if hasattr(jax.lib,'__version__') else ''} "
      f"mujoco {mujoco.__version__} backend {jax.default_backend()} x64 {jax.config.jax_enable_x64}")
print("XLA_FLAGS =", os.environ.get("XLA_FLAGS"))
rng = np.random.default_rng(0)
B = 6
qpos_b = rng.uniform(-2.0, 2.0, (B, 7)); qvel_b = rng.uniform(-2.0, 2.0, (B, 7))
names = ["M", "bias", "ee_pos", "jacp", "jacr"]
for variant in args.variants.split(","):
    m = build_model(nocons=(variant == "public_nocons"))
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee_site")
    bid = int(m.site_bodyid[sid])
    mx = mjx.put_model(m, impl="jax")
    dx0 = mjx.make_data(mx, impl="jax")
    f1, fb = make_fn(mx, dx0, sid, bid, variant)
    q1, v1 = jnp.asarray(qpos_b[0]), jnp.asarray(qvel_b[0])
    qb, vb = jnp.asarray(qpos_b), jnp.asarray(qvel_b)
    out1, c1, med1, p10_1, p90_1, n1 = bench(f1, q1, v1, n=args.n)
    outb, cb, medb, p10_b, p90_b, nb = bench(fb, qb, vb, n=args.n)
    print(f"\n[{variant}] sparse={mjx.is_sparse(mx)}  dtypes: " +
          ", ".join(f"{k}:{o.dtype}" for k, o in zip(names, outb)) + f"  mx.body_mass:{mx.body_mass.dtype}")
    print(f"  1 arm : compile {c1:7.3f} s   median {med1:8.1f} us  (p10 {p10_1:.1f}, p90 {p90_1:.1f}, {n1} calls)")
    print(f"  6 arms: compile {cb:7.3f} s   median {medb:8.1f} us  (p10 {p10_b:.1f}, p90 {p90_b:.1f}, {nb} calls)  "
          f"= {medb/B:.1f} us/arm")
    # accuracy vs MuJoCo C
    err = {k: 0.0 for k in names}
    for i in range(B):
        ref = c_reference(m, qpos_b[i], qvel_b[i], sid)
        for k, o, r in zip(names, outb, ref):
            err[k] = max(err[k], float(np.max(np.abs(np.asarray(o[i]) - r))))
    for k, o, r in zip(names, out1, c_reference(m, qpos_b[0], qvel_b[0], sid)):
        err[k] = max(err[k], float(np.max(np.abs(np.asarray(o) - r))))
    print("  max abs err vs MuJoCo C (mj_forward, mj_fullM, mj_jacSite): " +
          ", ".join(f"{k} {v:.2e}" for k, v in err.items()))
