"""MuJoCo-C reference (mj_forward) for 6 random states of arm7.urdf -> ref.npz (used by adam_bench.py)."""
import pathlib
HERE = pathlib.Path(__file__).resolve().parent
import numpy as np, mujoco
spec = mujoco.MjSpec.from_file(str(HERE / "arm7.urdf"))
spec.body("ee").add_site(name="ee_site", pos=[0, 0, 0])
m = spec.compile(); sid = 0
rng = np.random.default_rng(0)
qpos = rng.uniform(-2.0, 2.0, (6, 7)); qvel = rng.uniform(-2.0, 2.0, (6, 7))
out = {k: [] for k in ["M", "bias", "ee_pos", "jacp", "jacr"]}
for i in range(6):
    d = mujoco.MjData(m); d.qpos[:] = qpos[i]; d.qvel[:] = qvel[i]; mujoco.mj_forward(m, d)
    M = np.zeros((7, 7)); mujoco.mj_fullM(m, d, M)
    jp_ = np.zeros((3, 7)); jr_ = np.zeros((3, 7)); mujoco.mj_jacSite(m, d, jp_, jr_, sid)
    for k, v in zip(out, [M, d.qfrc_bias.copy(), d.site_xpos[sid].copy(), jp_, jr_]):
        out[k].append(v)
np.savez(str(HERE / "ref.npz"), qpos=qpos, qvel=qvel, gravity=m.opt.gravity, **{k: np.array(v) for k, v in out.items()})
print("wrote ref.npz; gravity", m.opt.gravity)
