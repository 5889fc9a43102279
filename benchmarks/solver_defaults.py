"""Accuracy and cost of candidate default solvers on the paper's six runs.

For each built-in (exact inverse, and damped inverse) the task-space trajectory of each
candidate is compared with a Dopri8 reference at rtol 1e-13, atol 1e-14 over the instants
both reached; the singular stop time is compared too. Run times are warm (second call).

    python benchmarks/solver_defaults.py
"""

import platform

import numpy as np

from armsync.scenario import load_scenario, run_scenario
from armsync.scenario.run import replace_solver
from armsync.versions import versions

CANDIDATES = [
    dict(method="tsit5", rtol=1e-9, atol=1e-11),
    dict(method="tsit5", rtol=1e-10, atol=1e-12),
    dict(method="tsit5", rtol=1e-11, atol=1e-13),
    dict(method="dopri8", rtol=1e-10, atol=1e-12),
    dict(method="dopri8", rtol=1e-11, atol=1e-13),
]
REFERENCE = dict(method="dopri8", rtol=1e-13, atol=1e-14)


def main():
    print(f"machine: {platform.machine()} {platform.processor() or ''}, versions: {versions()}")
    print("| scenario | inverse | status | solver | rtol | max |x - x_ref| [m] | t_stop - t_ref [s] "
          "| warm run [s] | steps |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in ("paper-fig4", "paper-fig5", "paper-continuous"):
        for inverse in ("exact", "damped"):
            scenario = load_scenario(name).with_inverse(inverse)
            ref = run_scenario(replace_solver(scenario, **REFERENCE))
            for cand in CANDIDATES:
                run_scenario(replace_solver(scenario, **cand))  # compile
                res = run_scenario(replace_solver(scenario, **cand))
                n = min(res.t.size, ref.t.size) - 1
                err = np.abs(res.x[:n] - ref.x[:n]).max()
                print(f"| {name} | {inverse} | {res.status.code} | {cand['method']} | "
                      f"{cand['rtol']:.0e} | {err:.1e} | {res.status.t - ref.status.t:.1e} | "
                      f"{res.timings['run_s']:.2f} | {res.stats['num_steps']} |")


if __name__ == "__main__":
    main()
