"""S1, S2 and S4 of the communication-strategies issue, on the built-in strategy scenarios
(the paper's six arms, Fig. 2 digraph, x_d and initial conditions; docs/communication.md).

- S1: every built-in strategy: status, the largest error of any agent for t >= 2 s, leader
  and neighbour traffic (share of the 1 kHz stream), messages, events. Targets: within
  0.01 m, status ok, leader <= 5 %, neighbours <= 10 %.
- S2: net-lossy (10 ms delay, 10 % loss, 1e-4 rad noise, 1 kHz sampled control): within
  0.03 m.
- S4: cost. The warm run (compiled, second call) of net-event, which has some hundreds to
  thousands of events, against the warm run of net-continuous on the same arms, in the same
  process. Target: at most 3x.

    python benchmarks/strategies.py [--json PATH]
"""

import argparse
import json
import platform
import statistics
import time

import jax

from armsync.communication.theory import leader_guarantees
from armsync.scenario import build_control, load_scenario, run_scenario
from armsync.versions import versions

STRATEGIES = ["net-continuous", "net-paper", "net-intermittent", "net-sampled-hold",
              "net-periodic", "net-event", "net-model", "net-lossy"]
SETTLE = 2.0
REPEATS = 5


def row(name):
    scenario = load_scenario(name)
    result = run_scenario(scenario)
    after = result.t >= SETTLE
    worst = float(result.error[after].max()) if after.any() else float("nan")
    per_agent = result.error[after].max(axis=0).tolist() if after.any() else []
    summary = result.communication.summary()
    theory = leader_guarantees(build_control(scenario).leader.link, scenario.desired,
                               scenario.t_span)
    return dict(scenario=name, status=result.status.code, t_end=result.status.t,
                max_error_after_2s=worst, per_agent=per_agent,
                leader_traffic=summary["leader"]["traffic_mean"],
                neighbour_traffic=summary["neighbour"]["traffic_mean"],
                leader_sent=summary["leader"]["sent"], leader_lost=summary["leader"]["lost"],
                neighbour_sent=summary["neighbour"]["sent"],
                neighbour_lost=summary["neighbour"]["lost"],
                events=result.stats["num_law_events"], steps=result.stats["num_steps"],
                run_s=result.timings["run_s"], theory=theory)


def warm(name):
    scenario = load_scenario(name)
    result = run_scenario(scenario)  # compiles
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        result = run_scenario(scenario)
        times.append(time.perf_counter() - start)
    return statistics.median(times), result.stats["num_law_events"], result.stats["num_steps"]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {jax.device_count()} device(s), "
          f"{versions()}")
    rows = [row(name) for name in STRATEGIES]
    print(f"{'scenario':18} {'status':8} {'max err t>=2s':>13} {'leader':>8} {'nbrs':>8} "
          f"{'L sent':>7} {'L lost':>6} {'N sent':>7} {'events':>7} {'run s':>6}")
    for r in rows:
        print(f"{r['scenario']:18} {r['status']:8} {r['max_error_after_2s']:13.4g} "
              f"{r['leader_traffic']:8.2%} {r['neighbour_traffic']:8.2%} "
              f"{r['leader_sent']:7.0f} {r['leader_lost']:6.0f} {r['neighbour_sent']:7.0f} "
              f"{r['events']:7d} {r['run_s']:6.2f}")
    for r in rows:
        th = r["theory"]
        if th and "min_interval_guaranteed" in th:
            print(f"  {r['scenario']}: leader guaranteed min inter-event "
                  f"{th['min_interval_guaranteed'] * 1e3:.2f} ms (at most "
                  f"{1e-3 / th['min_interval_guaranteed']:.1%} of the stream), prediction "
                  f"error <= {th['prediction_error_bound']:.3g} m")
    base_s, _, base_steps = warm("net-continuous")
    event_s, events, steps = warm("net-event")
    print(f"S4: warm net-continuous {base_s:.3f} s ({base_steps} steps), warm net-event "
          f"{event_s:.3f} s ({events} events, {steps} steps): {event_s / base_s:.2f}x")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(dict(rows=rows, s4=dict(continuous_s=base_s, event_s=event_s,
                                              events=events, ratio=event_s / base_s)),
                      fh, indent=1, default=str)


if __name__ == "__main__":
    main()
