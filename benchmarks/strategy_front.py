"""S3: the error-traffic front of every strategy on 100 random initial conditions.

Design A on the paper's arms, Fig. 2 digraph and x_d (docs/communication.md), the
neighbours' s_j streamed so that the front is the leader's channel alone; each agent's
q0 is the paper scenarios' plus a uniform draw in [-0.1, 0.1] rad per joint (seed 0), at
rest; 4 s (errors for t >= 2 s). For each strategy and parameter, over the 100 runs: the
median, 95th percentile and worst of the largest error of any agent for t >= 2 s, and the
leader's traffic. A run that stops (singular) counts as an infinite error.

    python benchmarks/strategy_front.py [--runs 100] [--t1 4] [--out benchmarks/figures]
    (or in parts: --only FAMILY ... --out DIR, then --merge DIR ... --out benchmarks/figures)
"""

import argparse
import copy
import json
import time
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from armsync.scenario import load_scenario, run_scenario

SETTLE = 2.0
FAMILIES = {
    "hold, periodic": ({"send": "periodic", "predictor": "hold", "period": 0.02},
                       "leader.link.period", [0.005, 0.02]),
    "2nd order, periodic": ({"send": "periodic", "predictor": "second-order", "period": 0.02},
                            "leader.link.period", [0.01, 0.02, 0.05]),
    "2nd order, event": ({"send": "event", "predictor": "second-order", "threshold": 1e-4,
                          "min_interval": 0.001},
                         "leader.link.threshold", [1e-5, 1e-4, 1e-3]),
    "1st order, event": ({"send": "event", "predictor": "first-order", "threshold": 1e-4,
                          "min_interval": 0.001},
                         "leader.link.threshold", [1e-4, 1e-3]),
}


def base_data(t1):
    data = tomllib.loads(resources.files("armsync.scenario.builtin")
                         .joinpath("net-continuous.toml").read_text())
    data["simulation"]["t1"] = t1
    return data


def front(name, leader, parameter, values, q0s, t1):
    """One strategy at each parameter value over the initial conditions ``q0s``, run by run
    (one compiled program for all: the parameter and q0 are values, not shapes).

    Not as one vmapped batch: a batch steps its members in lockstep, and members whose
    messages fall at different instants restart at each other's events; 8 members took 87 s
    that way against about 2 s each alone on this machine."""
    key = parameter.split(".")[-1]
    out = []
    for value in values:
        data = copy.deepcopy(base_data(t1))
        data["control"]["leader"] = dict(leader, **{key: value})
        scenario = load_scenario(data)
        start = time.perf_counter()
        errors, traffic, ok = [], [], 0
        for q0 in q0s:
            result = run_scenario(scenario.replace({"agents.q0": np.asarray(q0)}))
            after = result.t >= SETTLE
            ok += result.status.ok
            errors.append(float(np.max(result.error[after])) if result.status.ok
                          else np.inf)
            traffic.append(result.communication.summary()["leader"]["traffic_mean"])
        errors, traffic = np.array(errors), np.array(traffic)
        wall = time.perf_counter() - start
        out.append(dict(strategy=name, parameter=parameter, value=value, ok=int(ok),
                        runs=len(q0s), error_median=float(np.median(errors)),
                        error_p95=float(np.percentile(errors, 95)),
                        error_worst=float(errors.max()), worst_run=int(np.argmax(errors)),
                        traffic_median=float(np.median(traffic)),
                        traffic_max=float(traffic.max()), wall_s=wall))
        r = out[-1]
        print(f"{name:22} {key}={value:<8g} ok {r['ok']:3d}/{len(q0s)} "
              f"traffic {r['traffic_median']:7.2%} error median {r['error_median']:.3g} "
              f"p95 {r['error_p95']:.3g} worst {r['error_worst']:.3g} m ({wall:.0f} s)",
              flush=True)
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--t1", type=float, default=4.0)
    parser.add_argument("--out", default="benchmarks/figures")
    parser.add_argument("--only", nargs="*", help="strategy families to run")
    parser.add_argument("--merge", nargs="*", help="folders of partial runs to draw together")
    args = parser.parse_args()
    out = Path(args.out)
    if args.merge:
        rows = [r for folder in args.merge
                for r in json.loads((Path(folder) / "strategy_front.json").read_text())]
        out.mkdir(parents=True, exist_ok=True)
        (out / "strategy_front.json").write_text(json.dumps(rows, indent=1))
        draw(rows, out / "strategy_front.png")
        print(f"wrote {out / 'strategy_front.json'} and {out / 'strategy_front.png'}")
        return
    scenario = load_scenario(base_data(args.t1))
    rng = np.random.default_rng(0)
    q0s = scenario.q0[None] + rng.uniform(-0.1, 0.1, (args.runs, *scenario.q0.shape))
    rows = []
    for name, (leader, parameter, values) in FAMILIES.items():
        if args.only and name not in args.only:
            continue
        rows += front(name, leader, parameter, values, q0s, args.t1)
    out.mkdir(parents=True, exist_ok=True)
    (out / "strategy_front.json").write_text(json.dumps(rows, indent=1))
    draw(rows, out / "strategy_front.png")
    print(f"wrote {out / 'strategy_front.json'} and {out / 'strategy_front.png'}")


def draw(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    for name in dict.fromkeys(r["strategy"] for r in rows):
        mine = [r for r in rows if r["strategy"] == name]
        x = [r["traffic_median"] for r in mine]
        line, = ax.plot(x, [r["error_median"] for r in mine], "o-", label=f"{name}: median")
        ax.plot(x, [r["error_p95"] for r in mine], "s--", color=line.get_color(),
                label=f"{name}: 95th pct")
        ax.plot(x, [r["error_worst"] for r in mine], "x:", color=line.get_color())
    from matplotlib.ticker import NullFormatter, PercentFormatter

    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_major_formatter(PercentFormatter(1.0))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xticks([0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0])
    ax.axhline(0.01, color="0.5", lw=0.8)
    ax.set_xlabel("leader traffic (share of the 1 kHz stream)")
    ax.set_ylabel("max ||x_i - x_d||, t >= 2 s [m]")
    ax.set_title("Error-traffic front of the leader's channel, 100 initial conditions\n"
                 "(o median, s 95th percentile, x worst; grey: 0.01 m)", fontsize=9)
    ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=7)
    fig.savefig(path, dpi=150)


if __name__ == "__main__":
    main()
