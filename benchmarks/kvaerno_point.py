"""The implicit solver on B1's first case: Kvaerno5 against the same reference.

    python benchmarks/kvaerno_point.py

Completes the work-precision table of docs/solvers.md with armsync's implicit method
(diffrax Kvaerno5, Newton on the full Jacobian) at two tolerances.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import baseline as bl  # noqa: E402
from b1_single_run import case  # noqa: E402

from armsync.scenario import run_scenario  # noqa: E402
from armsync.scenario.run import replace_solver  # noqa: E402

sc = case("paper-fig4-damped")
prob = bl.BaselineProblem.from_scenario(sc)
t_eval = np.round(np.arange(0.0, 10.0 + 1e-9, sc.save_dt), 12)
ref = bl.simulate_baseline(prob, t_eval, rtol=1e-13, atol=1e-15)
xr = np.stack([prob.positions(q) for q in ref[1]])
for rtol in (1e-8, 1e-10):
    s2 = replace_solver(sc, method="kvaerno5", rtol=rtol, atol=rtol * 1e-2)
    first = run_scenario(s2)
    second = run_scenario(s2)
    err = float(np.nanmax(np.linalg.norm(second.x - xr, axis=-1)))
    st = second.stats
    print(f"kvaerno5 rtol {rtol:g}: run {second.timings['run_s']:.2f} s (compile "
          f"{first.timings['compile_s']:.2f} s), error {err:.2e} m, {st.get('num_steps')} "
          f"steps, {st.get('num_rejected_steps')} rejected, {second.status.code}", flush=True)
