"""The error-traffic front of the distributed observer (docs/observer.md): ``obs-event``
with the neighbours' event threshold swept, static (threshold a) and decaying
(a + 0.1 exp(-t / 0.4 s), the built-in's rule), and for each run the worst agent's
max ||x_i - x_d|| for t >= 2 s against the total traffic on all channels (leader and agent
to agent, as a share of 1 kHz streaming on each).

    python benchmarks/observer_front.py [--out benchmarks/figures]

Writes observer_front.json and observer_front.png (PNG, 150 dpi) under --out.
"""

import argparse
import copy
import json
from pathlib import Path

import numpy as np

from armsync.scenario import load_scenario, run_scenario

SETTLE = 2.0
STATIC = [0.0005, 0.001, 0.002, 0.004, 0.008, 0.016, 0.032]
DECAYING = [0.00025, 0.0005, 0.001, 0.002, 0.004, 0.008]
FAMILIES = {"static threshold a": (STATIC, False),
            "decaying a + 0.1 exp(-t / 0.4 s)": (DECAYING, True)}


def run(threshold, decaying):
    raw = copy.deepcopy(load_scenario("obs-event").raw)
    table = raw["control"]["neighbours"]
    table["threshold"] = threshold
    if not decaying:
        table.pop("threshold_initial")
        table.pop("threshold_time")
    result = run_scenario(load_scenario(raw))
    after = result.t >= SETTLE
    log = result.communication
    est = np.linalg.norm(result.reference - result.xd[:, None, :], axis=-1)
    return dict(threshold=threshold, decaying=decaying, status=result.status.code,
                max_error=float(result.error[after].max()),
                max_estimation_error=float(est[after].max()),
                total_traffic=float(log.sent.sum() / (log.rate * log.duration
                                                      * len(log.channels))),
                neighbour_messages=float(log.sent[log.of_kind("neighbour")].sum()))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/figures")
    args = parser.parse_args()
    rows = []
    for name, (values, decaying) in FAMILIES.items():
        for a in values:
            rows.append(dict(run(a, decaying), family=name))
            r = rows[-1]
            print(f"{name:36s} a = {a:<8g} {r['status']:4s} max error {r['max_error']:.5f} m "
                  f"(estimate {r['max_estimation_error']:.5f} m), total traffic "
                  f"{100 * r['total_traffic']:.3f} %", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "observer_front.json").write_text(json.dumps(rows, indent=1))
    draw(rows, out / "observer_front.png")
    print(f"wrote {out / 'observer_front.json'} and {out / 'observer_front.png'}")


def draw(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import PercentFormatter

    fig, ax = plt.subplots(figsize=(7.5, 4.5), layout="constrained")
    for name in FAMILIES:
        mine = [r for r in rows if r["family"] == name]
        x = [r["total_traffic"] for r in mine]
        y = [r["max_error"] for r in mine]
        line, = ax.plot(x, y, "o-", label=f"{name}: tracking")
        ax.plot(x, [r["max_estimation_error"] for r in mine], "s:", color=line.get_color(),
                label=f"{name}: estimate ||C w_i - x_d||")
        for r, xi, yi in zip(mine, x, y, strict=True):
            ax.annotate(f"{r['threshold']:g}", (xi, yi), textcoords="offset points",
                        xytext=(4, 4), fontsize=7, color=line.get_color())
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_major_formatter(PercentFormatter(1.0))
    ax.axhline(0.003, color="0.5", lw=0.8)
    ax.axvline(0.01, color="0.5", lw=0.8)
    ax.set_xlabel("total traffic, all 12 channels (share of 1 kHz streaming on each)")
    ax.set_ylabel("worst agent, max over t >= 2 s [m]")
    ax.set_title("obs-event: error against traffic over the neighbours' threshold a\n"
                 "(grey: O1's 0.003 m and 1 %; labels: a)", fontsize=9)
    ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=7)
    fig.savefig(path, dpi=150)


if __name__ == "__main__":
    main()
