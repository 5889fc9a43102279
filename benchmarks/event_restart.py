"""What a law's non-terminal event costs: the held-x_d law of tests/test_plugin_law.py (its
trigger refreshes the held value when x_d has moved more than delta) on its three point
masses, for several delta, against the same law with a delta it never reaches (no events)
in the same process. Each event ends one diffrax solve and starts the next inside the same
compiled program (no recompilation): its cost is the restart (initial step estimate, solver
init, the level checks) plus the smaller steps after it.

    python benchmarks/event_restart.py
"""

import platform
import statistics
import sys
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import jax  # noqa: E402

import test_plugin_law as plugin  # noqa: E402  (registers the law and the robot)
from armsync.scenario import load_scenario, run_scenario  # noqa: E402
from armsync.versions import versions  # noqa: E402

REPEATS = 7


def timed(delta: float):
    text = plugin.SCENARIO.replace("delta = 0.05", f"delta = {delta!r}").replace(
        "t1 = 3.0", "t1 = 30.0")
    scenario = load_scenario(tomllib.loads(text))
    first = run_scenario(scenario)  # compiles (once for every delta: a value, not a shape)
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        result = run_scenario(scenario)
        times.append(time.perf_counter() - start)
    return first, result, statistics.median(times)


def main():
    print(f"{platform.processor() or platform.machine()}, {jax.device_count()} device(s), "
          f"jax {versions().get('jax')}")
    _, base, base_s = timed(1e3)
    print(f"no events (delta = 1e3): {base.stats['num_steps']} steps, "
          f"{1e3 * base.timings['run_s']:.2f} ms solve, {1e3 * base_s:.1f} ms per run")
    for delta in (0.1, 0.05, 0.02, 0.01):
        first, result, run_s = timed(delta)
        events = result.stats["num_law_events"]
        extra_steps = result.stats["num_steps"] - base.stats["num_steps"]
        extra_solve = result.timings["run_s"] - base.timings["run_s"]
        print(f"delta = {delta}: {events} events, {result.stats['num_steps']} steps "
              f"(+{extra_steps / events:.1f} per event), solve "
              f"{1e3 * result.timings['run_s']:.2f} ms = {result.timings['run_s'] / base.timings['run_s']:.2f}x "
              f"the run without events, +{1e6 * extra_solve / events:.0f} us per event; "
              f"compile reused: {first.timings['compile_reused']}")


if __name__ == "__main__":
    main()
