"""The Dask chunk runner (armsync.sweep.dask_pool): results, errors, faults.

Every test checks by PID that the processes of its cluster are gone at its end: the worker
processes of a LocalCluster (children of the client), or the `dask scheduler` and
`dask worker` processes of an external cluster. The interpreter's multiprocessing resource
tracker (one per process, alive as long as the process) is not a cluster process.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest

import dask_tasks
from armsync.errors import ArmsyncError
from armsync.sweep.dask_pool import ChunkRunner, usable_cores

TESTS = Path(__file__).resolve().parent
# Seconds for processes to exit once their cluster is closed or their client killed
# (the workers poll their parent twice a second; a nanny kills a worker after 5 s).
EXIT_WAIT_S = 10.0
# Seconds to wait for something a worker does (start a task, write a file).
WORKER_WAIT_S = 60.0


def cluster_children() -> list[psutil.Process]:
    """This process's descendants, less the multiprocessing resource tracker."""
    return [p for p in psutil.Process().children(recursive=True)
            if "resource_tracker" not in " ".join(_cmdline(p))]


def _cmdline(p):
    try:
        return p.cmdline()
    except psutil.Error:
        return []


def survivors(processes, timeout=EXIT_WAIT_S) -> list[int]:
    """PIDs of ``processes`` (psutil.Process) still running (zombies count as gone) after
    waiting up to ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        alive = [p.pid for p in processes if _alive(p)]
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.1)


def _alive(p: psutil.Process) -> bool:
    try:  # is_running also compares the creation time: a reused PID is not our process
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def wait_for(predicate, what, timeout=WORKER_WAIT_S):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def test_bad_arguments_are_refused():
    with pytest.raises(ArmsyncError, match="--workers 0: expected an integer >= 1"):
        ChunkRunner(workers=0)
    with pytest.raises(ArmsyncError, match="retries -1: expected an integer >= 0"):
        ChunkRunner(retries=-1)
    with pytest.raises(ArmsyncError, match="not open"):
        list(ChunkRunner(workers=1).run(dask_tasks.square, [(1,)]))


def test_results_order_errors_and_no_process_left(tmp_path):
    gate = tmp_path / "gate"
    lines = []
    with ChunkRunner(workers=2, log=lines.append) as runner:
        assert runner.n_workers == 2
        assert any("LocalCluster of 2" in line for line in lines)
        processes = cluster_children()
        assert len(processes) >= 2, processes
        # each worker on a core of its own, before JAX makes its CPU client
        affinity = runner.client.run(os.sched_getaffinity, 0)
        assert all(len(cores) == 1 for cores in affinity.values()), affinity
        if len(usable_cores()) >= 2:
            assert len(set().union(*affinity.values())) == 2, affinity
        assert list(runner.run(dask_tasks.jax_float64, [()])) == [(0, "float64")]

        # task 0 waits for the file task 3 makes: it must come last, the others before it
        tasks = [(0, gate, None), (1, None, None), (2, None, None), (3, None, gate)]
        done = list(runner.run(dask_tasks.gated_square, tasks))
        assert dict(done) == {0: 0, 1: 1, 2: 4, 3: 9}
        assert len(done) == 4 and done[-1][0] == 0
        assert runner.running == 0

        with pytest.raises(ArmsyncError, match="run b failed: ValueError: -2 is negative"):
            list(runner.run(dask_tasks.square_or_fail, [(1,), (-2,), (3,)],
                            names=["run a", "run b", "run c"]))
        assert runner.running == 0
        # the runner goes on after a failed task
        assert sorted(runner.run(dask_tasks.square, [(5,), (6,)])) == [(0, 25), (1, 36)]
    assert runner.client is None and runner.cluster is None
    assert survivors(processes) == []


def test_worker_killed_mid_run_reruns_its_task_once(tmp_path):
    lines, killed = [], []

    def kill_the_worker_of_task_0():
        wait_for(lambda: list(tmp_path.glob("start-0-*")), "task 0 to start")
        pid = int(next(tmp_path.glob("start-0-*")).name.split("-")[-1])
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    seconds = {0: 4.0, 1: 0.5, 2: 0.5, 3: 0.5}
    tasks = [(str(tmp_path), x, seconds[x]) for x in range(4)]
    with ChunkRunner(workers=2, log=lines.append) as runner:
        processes = cluster_children()
        killer = threading.Thread(target=kill_the_worker_of_task_0)
        killer.start()
        done = list(runner.run(dask_tasks.logged_square, tasks))
        killer.join()
        # the nanny starts a fresh worker; on a loaded machine that can take longer than
        # the remaining tasks, so wait for it rather than look once
        wait_for(lambda: runner.n_workers == 2, "the nanny's fresh worker")
        processes += cluster_children()
    assert sorted(i for i, _ in done) == [0, 1, 2, 3]          # each yielded once
    assert dict(done) == {x: x * x for x in range(4)}
    finished = [p.name.split("-")[1] for p in tmp_path.glob("done-*")]
    assert sorted(finished) == ["0", "1", "2", "3"]            # each finished once
    starts_of_0 = [p.name.split("-")[2] for p in tmp_path.glob("start-0-*")]
    assert len(starts_of_0) == 2 and str(killed[0]) in starts_of_0
    assert any("died holding task 0; running it again (1 of 3 retries)" in line
               for line in lines), lines
    assert survivors(processes) == []


CLIENT = """
import json, sys
import psutil
sys.path.insert(0, {tests!r})
import dask_tasks
from armsync.sweep.dask_pool import ChunkRunner
with ChunkRunner(workers=2, log=lambda line: None) as runner:
    print(json.dumps([p.pid for p in psutil.Process().children(recursive=True)]), flush=True)
    for _ in runner.run(dask_tasks.logged_square, [({folder!r}, x, 120.0) for x in range(4)]):
        pass
"""


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killed_client_leaves_no_process(tmp_path, sig):
    code = CLIENT.format(tests=str(TESTS), folder=str(tmp_path))
    client = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        pids = json.loads(client.stdout.readline())
        wait_for(lambda: len(list(tmp_path.glob("start-*"))) == 2, "both workers to start")
        processes = [psutil.Process(pid) for pid in pids]
        assert len(processes) >= 3   # two workers and the resource tracker
        os.kill(client.pid, sig)
        code = client.wait(timeout=WORKER_WAIT_S)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait()
    # SIGTERM unwinds through ChunkRunner.__exit__ (SystemExit 128 + 15)
    assert code == (-signal.SIGKILL if sig == signal.SIGKILL else 128 + signal.SIGTERM)
    assert survivors(processes) == []
    assert list(tmp_path.glob("done-*")) == []   # no orphan went on with the queue


def test_existing_scheduler_and_worker(tmp_path):
    dask = str(Path(sys.executable).parent / "dask")
    info = tmp_path / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(TESTS)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    started = []
    try:
        started.append(subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(info)], env=env, stderr=subprocess.DEVNULL))
        wait_for(lambda: info.exists() and info.stat().st_size > 0, "the scheduler")
        address = json.loads(info.read_text())["address"]
        started.append(subprocess.Popen(
            [dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
             "--no-dashboard"], env=env, stderr=subprocess.DEVNULL))
        lines = []
        with ChunkRunner(scheduler=address, workers=3, log=lines.append) as runner:
            assert runner.n_workers == 1
            assert runner.cluster is None
            done = dict(runner.run(dask_tasks.square, [(x,) for x in range(5)]))
            assert done == {x: x * x for x in range(5)}
            # the plugin configured armsync in a worker that never imported it itself
            assert list(runner.run(dask_tasks.jax_float64, [()])) == [(0, "float64")]
        assert any("--workers 3 ignored" in line for line in lines)
        processes = [psutil.Process(p.pid) for p in started]
        processes += [c for p in processes for c in p.children(recursive=True)]
    finally:
        for p in reversed(started):
            p.terminate()
        for p in reversed(started):
            try:
                p.wait(timeout=EXIT_WAIT_S)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    assert survivors(processes) == []


# Columns that time a chunk's work, not its results.
TIMING_COLUMNS = ("compile_s", "chunk_run_s")


@pytest.mark.slow
def test_sweep_with_a_worker_killed_matches_an_undisturbed_sweep(tmp_path, monkeypatch):
    import copy

    import pandas as pd

    from armsync.scenario import load_scenario
    from armsync.sweep import parse_vary, run_sweep

    raw = copy.deepcopy(load_scenario("paper-continuous").raw)
    raw["simulation"]["t1"] = 0.3
    raw["output"]["settle_time"] = 0.1
    scenario = load_scenario(raw)
    varies = [parse_vary("control.k=linspace(100,400,8)")]

    opened, killed = [], []
    enter = ChunkRunner.__enter__

    def recording_enter(self):
        opened.append(enter(self))
        return opened[-1]

    monkeypatch.setattr(ChunkRunner, "__enter__", recording_enter)

    def kill_a_busy_worker():
        """SIGKILL the first worker seen running one task for 0.5 s (its first chunk
        compiles for seconds, so the kill lands mid-task)."""
        wait_for(lambda: opened, "the sweep's runner")
        client, since = opened[0].client, {}
        while client is not None and not killed:
            now = time.monotonic()
            for address, keys in client.processing().items():
                for key in keys:
                    if now - since.setdefault((address, key), now) >= 0.5:
                        pid = client.run(os.getpid, workers=[address])[address]
                        os.kill(pid, signal.SIGKILL)
                        killed.append(pid)
                        return
            time.sleep(0.05)

    lines = []
    killer = threading.Thread(target=kill_a_busy_worker, daemon=True)
    killer.start()
    run_sweep(scenario, varies, tmp_path / "killed", seed=3, chunk_size=2, workers=2,
              progress=False, log=lines.append)
    killer.join(timeout=1)
    assert killed, "no worker was killed"
    assert any("died holding chunk-" in line for line in lines), lines
    run_sweep(scenario, varies, tmp_path / "calm", seed=3, chunk_size=2, workers=1,
              progress=False, log=lines.append)
    disturbed, calm = (pd.read_parquet(tmp_path / name / "runs.parquet").drop(
        columns=list(TIMING_COLUMNS)) for name in ("killed", "calm"))
    assert sorted(disturbed["run"]) == list(range(8))          # every run once
    pd.testing.assert_frame_equal(disturbed, calm, check_exact=True)


@pytest.mark.slow
def test_an_address_without_a_scheduler_is_a_clear_error():
    with socket.socket() as probe:   # a local port nobody listens on
        probe.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{probe.getsockname()[1]}"
    with pytest.raises(ArmsyncError, match=f"--scheduler '{address}': could not connect"):
        with ChunkRunner(scheduler=address, log=lambda line: None):
            pass


SWEEP_CLIENT = """
import copy, json, sys
import psutil
from armsync.scenario import load_scenario
from armsync.sweep import parse_vary, run_sweep
raw = copy.deepcopy(load_scenario("paper-continuous").raw)
raw["simulation"]["t1"] = 0.3
raw["output"]["settle_time"] = 0.1

def log(line):
    if line.startswith("dask:"):   # the cluster is up: say who its processes are
        print(json.dumps([p.pid for p in psutil.Process().children(recursive=True)]),
              flush=True)

run_sweep(load_scenario(raw), [parse_vary("control.k=linspace(100,400,8)")], {out!r},
          seed=3, chunk_size=2, workers=2, progress=False, log=log)
"""


@pytest.mark.slow
def test_a_sweep_whose_client_is_killed_leaves_no_process_and_resumes(tmp_path):
    import pandas as pd

    out = tmp_path / "sweep"
    client = subprocess.Popen([sys.executable, "-c", SWEEP_CLIENT.format(out=str(out))],
                              stdout=subprocess.PIPE, text=True)
    try:
        processes = [psutil.Process(pid) for pid in json.loads(client.stdout.readline())]
        wait_for(lambda: len(list((out / "chunks").glob("chunk-*.parquet"))) >= 1,
                 "a first chunk file", timeout=120)
        os.kill(client.pid, signal.SIGKILL)   # mid-sweep: the other chunks are not done
        client.wait(timeout=WORKER_WAIT_S)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait()
    assert survivors(processes) == []
    done_before = len(list((out / "chunks").glob("chunk-*.parquet")))
    assert 1 <= done_before < 4

    from armsync.scenario import load_scenario
    from armsync.sweep import parse_vary, run_sweep

    import copy

    raw = copy.deepcopy(load_scenario("paper-continuous").raw)
    raw["simulation"]["t1"] = 0.3
    raw["output"]["settle_time"] = 0.1
    scenario = load_scenario(raw)
    varies = [parse_vary("control.k=linspace(100,400,8)")]
    lines = []
    summary = run_sweep(scenario, varies, out, seed=3, chunk_size=2, workers=1,
                        progress=False, log=lines.append)
    assert summary["work"]["runs_resumed"] >= 2 * min(done_before, 1), summary["work"]
    assert any("resuming" in line for line in lines), lines
    calm = run_sweep(scenario, varies, tmp_path / "calm", seed=3, chunk_size=2, workers=1,
                     progress=False, log=lambda *_: None)
    assert calm["n_runs"] == 8
    resumed, undisturbed = (pd.read_parquet(folder / "runs.parquet").drop(
        columns=list(TIMING_COLUMNS)) for folder in (out, tmp_path / "calm"))
    assert sorted(resumed["run"]) == list(range(8))
    pd.testing.assert_frame_equal(resumed, undisturbed, check_exact=True)
