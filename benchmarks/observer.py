"""O1 and O2 of the distributed-observer issue, and the observer against giving every arm a
leader channel (docs/observer.md).

- O1: ``obs-event`` (leader channels to agents 1-5 only, event-triggered estimates, exact
  inverse): every arm, agent 6 included, within 0.003 m for all t >= 2 s, status ok, and
  the total traffic over all channels (leader and agent to agent) at most 1 % of 1 kHz
  streaming on each of them.
- O2: ``obs-lossy``, the same under a 10 ms delay and 10 % loss on every channel: every arm
  within 0.01 m; and with the neighbours' event rule refreshing every 0.5 s and 0.25 s
  (``refresh``), which repairs lost messages.
- The comparison: obs-event with the estimates of agents 1-5 starting from the leader's
  message 0; the same design with a leader channel to every arm (pin_count = 6, the
  estimates still starting uninformed; and starting from message 0), and the communication-strategies issue's best designs
  (``net-model``, ``net-event``: every arm hears the leader, law (28) with s_j messages).

    python benchmarks/observer.py [--json PATH]
"""

import argparse
import copy
import json
import platform

import jax
import numpy as np

from armsync.scenario import load_scenario, run_scenario
from armsync.versions import versions

SETTLE = 2.0
TARGETS = {"O1": 0.003, "O2": 0.01}
TRAFFIC_TARGET = 0.01


def variant(name, **control):
    """Built-in ``name`` with ``control`` keys (dotted below [control]) replaced."""
    raw = copy.deepcopy(load_scenario(name).raw)
    for key, value in control.items():
        table = raw["control"]
        *path, last = key.split(".")
        for part in path:
            table = table.setdefault(part, {})
        table[last] = value
    return load_scenario(raw)


def row(label, scenario):
    result = run_scenario(scenario)
    after = result.t >= SETTLE
    error = result.error[after]
    log = result.communication
    summary = log.summary()
    out = dict(run=label, scenario=scenario.name, law=scenario.control.law,
               status=result.status.code, t_end=float(result.t[-1]),
               max_error_after_2s=float(error.max()) if after.any() else float("nan"),
               per_agent=error.max(axis=0).tolist() if after.any() else [],
               channels=len(log.channels),
               total_traffic=float(log.sent.sum() / (log.rate * log.duration
                                                     * len(log.channels))),
               leader_traffic=summary["leader"]["traffic_mean"],
               neighbour_traffic=summary["neighbour"]["traffic_mean"],
               sent=float(log.sent.sum()), lost=float(log.lost.sum()),
               steps=result.stats["num_steps"], run_s=result.timings["run_s"])
    if result.reference is not None:
        est = np.linalg.norm(result.reference - result.xd[:, None, :], axis=-1)[after]
        out["max_estimation_error_after_2s"] = float(est.max())
        out["estimation_per_agent"] = est.max(axis=0).tolist()
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the rows here")
    args = parser.parse_args()
    runs = [("O1", load_scenario("obs-event")),
            ("O2", load_scenario("obs-lossy")),
            ("O2 with a refresh every 0.5 s", variant("obs-lossy",
                                                      **{"neighbours.refresh": 0.5})),
            ("O2 with a refresh every 0.25 s", variant("obs-lossy",
                                                       **{"neighbours.refresh": 0.25})),
            ("agents 1-5 start from the leader's message 0",
             variant("obs-event", **{"observer.initial": "leader"})),
            ("every arm a leader channel", variant("obs-event", pin_count=6)),
            ("every arm a leader channel, estimates from message 0",
             variant("obs-event", pin_count=6, **{"observer.initial": "leader"})),
            ("strategies' best: net-model", load_scenario("net-model")),
            ("strategies' best: net-event", load_scenario("net-event"))]
    rows = []
    for label, scenario in runs:
        rows.append(row(label, scenario))
        r = rows[-1]
        verdict = ""
        if label in TARGETS:
            ok = (r["status"] == "ok" and r["max_error_after_2s"] <= TARGETS[label]
                  and (label != "O1" or r["total_traffic"] <= TRAFFIC_TARGET))
            verdict = "  MET" if ok else "  MISSED"
        print(f"{label:55s} {r['status']:9s} max error t>=2 s {r['max_error_after_2s']:.5f} m"
              f"  total traffic {100 * r['total_traffic']:.3f} % of {r['channels']} channels"
              f" (leader {100 * r['leader_traffic']:.3f} %, neighbours "
              f"{100 * r['neighbour_traffic']:.3f} %), {r['sent']:.0f} messages, "
              f"{r['lost']:.0f} lost{verdict}", flush=True)
        print("    per agent", np.round(r["per_agent"], 5).tolist(),
              "estimate", np.round(r.get("estimation_per_agent", []), 5).tolist())
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(rows=rows, machine=platform.processor() or platform.machine(),
                           devices=str(jax.devices()), versions=versions()), f, indent=1)


if __name__ == "__main__":
    main()
