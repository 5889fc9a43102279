"""`armsync compare`: two small networked scenarios (tests/test_networked.py's three arms
over 1.5 s) side by side, its table, compare.json and compare.png; the choice of one T0; the
cumulative message count; bad input."""

import io
import json
import math
import re
from pathlib import Path
from contextlib import redirect_stderr, redirect_stdout
from types import SimpleNamespace

import numpy as np
import pytest
from test_networked import scenario_text

from armsync.cli import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_STOPPED, main
from armsync.communication.log import Channel, CommunicationLog
from armsync.errors import ArmsyncError
from armsync.report.compare import common_settle_time, cumulative_messages
from armsync.schedules.always import AlwaysOn
from armsync.schedules.explicit import Explicit

T1 = 1.5
PERIOD = 0.05
# Hand counts are sums of a few float64 products: exact to round-off.
COUNT_RTOL = 1e-12

PERIODIC = 'send = "periodic"\nperiod = 0.05'
EVENT_LEADER = 'send = "event"\nthreshold = 0.02\nmin_interval = 0.01\npredictor = "first-order"'
EVENT_NEIGHBOURS = 'send = "event"\nthreshold = 0.05\nmin_interval = 0.01'


def scenario_file(folder, name, leader, neighbours='send = "continuous"', extra=""):
    text = scenario_text(leader, neighbours)
    for old, new in (('name = "networked check"', f'name = "{name}"'),
                     ("t1 = 2.01", f"t1 = {T1}")):
        assert text.count(old) == 1
        text = text.replace(old, new)
    path = folder / f"{name}.toml"
    path.write_text(text + extra)
    return path


def call(*argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("compare-scenarios")
    return dict(
        # Own settle times 1.0 and 0.75 (the default: half the horizon).
        periodic=scenario_file(folder, "leader-periodic", PERIODIC,
                               extra="\n[output]\nsettle_time = 1.0\n"),
        event=scenario_file(folder, "leader-event", EVENT_LEADER, EVENT_NEIGHBOURS),
        # The periodic one with a step budget spent at t ~ 0.13 s (same compiled solve).
        stopped=scenario_file(folder, "stopped", PERIODIC,
                              extra="\n[solver]\nmax_steps = 40\n"),
        folder=folder,
    )


@pytest.fixture(scope="module")
def compared(files, tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "out"
    code, stdout, stderr = call("compare", files["periodic"], files["event"], "--out", out)
    return code, stdout, stderr, out


def table(stdout):
    """The table's rows as lists of cells (columns are 2+ spaces apart)."""
    lines = stdout.splitlines()
    assert set(lines[1]) <= {"-", " "}
    rows = [re.split(r"\s{2,}", ln.strip()) for ln in lines]
    return rows[0], [r for r in rows[2:] if len(r) == len(rows[0])]


def test_compare_exits_0_and_prints_one_row_per_scenario(compared):
    code, stdout, stderr, out = compared
    assert code == EXIT_OK, stderr
    header, rows = table(stdout)
    assert header == ["scenario", "law", "status", "max err t>=1 s [m]", "worst",
                      "leader [% of 1 kHz]", "neighbours [% of 1 kHz]", "sent", "lost",
                      "effort"]
    assert [r[:3] for r in rows] == [["leader-periodic", "networked", "ok"],
                                     ["leader-event", "networked", "ok"]]
    data = json.loads((out / "compare.json").read_text())
    for cells, row in zip(rows, data["rows"]):
        assert float(cells[3]) == pytest.approx(row["max_error_after_t0"], rel=1e-3)
        assert int(cells[4]) == row["worst_agent_after_t0"]
        assert float(cells[5]) == pytest.approx(100 * row["traffic"]["leader"], rel=1e-2)
        assert float(cells[6]) == pytest.approx(100 * row["traffic"]["neighbour"], rel=1e-2)
        assert int(cells[7]) == round(row["messages_sent"])
        assert int(cells[8]) == round(row["messages_lost"])
        assert float(cells[9]) == pytest.approx(row["control_effort"], rel=1e-3)
    # x_d every 0.05 s to each of 3 agents (message 0 at t0 and 29 more: none at t1), s_j
    # streamed.
    assert rows[0][5:9] == ["2", "100", "6090", "0"]
    assert (f"wrote {out / 'compare.json'}, {out / 'compare.png'}, "
            f"{out / 'leader-periodic-messages.png'}, {out / 'leader-event-messages.png'}"
            in stdout)
    assert "running leader-periodic" in stderr and "running leader-event" in stderr


def test_compare_uses_the_largest_settle_time_and_says_so(compared):
    _, stdout, _, out = compared
    assert ("note: the scenarios' settle times differ (leader-periodic 1 s, leader-event "
            "0.75 s): using the largest, T0 = 1 s, for all") in stdout
    data = json.loads((out / "compare.json").read_text())
    assert data["settle_time"] == 1.0 and data["settle_time_source"] == "scenarios"
    assert "differ" in data["note"]
    assert all(r["metrics"]["settle_time"] == 1.0 for r in data["rows"])


def test_compare_json_holds_the_rows_and_each_runs_metrics(compared):
    _, _, _, out = compared
    data = json.loads((out / "compare.json").read_text())
    periodic, event = data["rows"]
    assert (periodic["name"], event["name"]) == ("leader-periodic", "leader-event")
    assert periodic["law"] == event["law"] == "networked"
    assert periodic["status"] == event["status"] == "ok"
    for row in data["rows"]:
        m = row["metrics"]
        assert row["max_error_after_t0"] == m["overall"]["max_error_after_t0"]
        assert row["max_error_after_t0"] == max(a["max_error_after_t0"] for a in m["agents"])
        worst = m["agents"][row["worst_agent_after_t0"] - 1]
        assert worst["max_error_after_t0"] == row["max_error_after_t0"]
        assert row["control_effort"] == pytest.approx(
            sum(a["control_effort"] for a in m["agents"]), rel=1e-12)
        s = m["communication"]["summary"]
        assert row["messages_sent"] == s["leader"]["sent"] + s["neighbour"]["sent"]
        assert row["traffic"] == {"leader": s["leader"]["traffic_mean"],
                                  "neighbour": s["neighbour"]["traffic_mean"]}
    per = {c["channel"]: c for c in periodic["metrics"]["communication"]["channels"]}
    assert per["leader->3"]["sent"] == round(T1 / PERIOD)  # message 0, none at t1
    assert per["1->2"]["streamed_s"] == T1
    # Event-triggered, the leader sends far less than every 0.05 s.
    assert event["traffic"]["leader"] < periodic["traffic"]["leader"]
    assert event["messages_sent"] < periodic["messages_sent"]


def test_compare_writes_one_png_and_the_messages_of_each_run(compared):
    _, _, _, out = compared
    assert sorted(p.name for p in out.iterdir()) == [
        "compare.json", "compare.png", "leader-event-messages.png",
        "leader-periodic-messages.png"]
    for name in ("compare.png", "leader-event-messages.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_with_a_stopped_run_exits_1_and_keeps_one_settle_time(files, tmp_path):
    out = tmp_path / "out"
    code, stdout, stderr = call("compare", files["periodic"], files["stopped"],
                                "--settle-time", "0.5", "--out", out)
    assert code == EXIT_RUN_STOPPED, stderr
    header, rows = table(stdout)
    assert header[3] == "max err t>=0.5 s [m]"
    assert rows[0][:3] == ["leader-periodic", "networked", "ok"]
    assert rows[1][:5] == ["stopped", "networked", "max_steps", "n/a", "n/a"]  # before T0
    assert "note:" not in stdout
    data = json.loads((out / "compare.json").read_text())
    assert data["settle_time"] == 0.5 and data["settle_time_source"] == "--settle-time"
    assert data["rows"][1]["status"] == "max_steps"
    assert (out / "compare.png").is_file()


@pytest.mark.parametrize("name", ["../../escape/x", "/tmp/armsync-compare-escape"])
def test_compare_writes_every_file_inside_out_and_lists_it(files, tmp_path, name):
    """A scenario's name becomes one safe file-name component (armsync.io.file_component):
    nothing is written outside --out, absolute names included, and every file is listed."""
    hostile = files["stopped"].read_text().replace('name = "stopped"', f"name = {name!r}")
    assert hostile != files["stopped"].read_text()
    (tmp_path / "in" / "deeper").mkdir(parents=True)
    path = tmp_path / "in" / "deeper" / "hostile.toml"
    path.write_text(hostile)
    out = tmp_path / "in" / "deeper" / "out"
    code, stdout, stderr = call("compare", files["periodic"], path, "--out", out)
    assert code == EXIT_RUN_STOPPED, stderr
    written = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")
                     if p.is_file())
    stem = "_.._escape_x" if name.startswith("..") else "_tmp_armsync-compare-escape"
    assert written == sorted(["in/deeper/hostile.toml", *(
        f"in/deeper/out/{f}" for f in ["compare.json", "compare.png",
                                       "leader-periodic-messages.png",
                                       f"{stem}-messages.png"])])
    assert not Path("/tmp/armsync-compare-escape-messages.png").exists()
    assert str(out / f"{stem}-messages.png") in stdout


def _one_error_line(stderr):
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    assert lines[0].startswith("armsync: error: ")
    return lines[0]


def test_compare_with_a_missing_file_exits_2_before_running(files, tmp_path):
    out = tmp_path / "out"
    code, stdout, stderr = call("compare", files["periodic"], tmp_path / "missing.toml",
                                "--out", out)
    assert code == EXIT_BAD_INPUT
    assert "missing.toml' does not exist" in _one_error_line(stderr)
    assert stdout == "" and not out.exists()


def test_compare_with_a_settle_time_outside_a_horizon_exits_2(files, tmp_path):
    code, _, stderr = call("compare", files["periodic"], "paper-fig4",
                                "--settle-time", "3", "--out", tmp_path / "out")
    assert code == EXIT_BAD_INPUT
    assert "T0 = 3 s, --settle-time, lies outside leader-periodic's horizon [0, 1.5] s" in \
        _one_error_line(stderr)
    code, _, stderr = call("compare", files["periodic"], "paper-fig4", "--out", tmp_path / "o")
    assert code == EXIT_BAD_INPUT  # the largest own T0 is paper-fig4's 5 s
    assert "T0 = 5 s, the largest of the scenarios' output.settle_time" in _one_error_line(
        stderr)


# --- the pieces, without runs --------------------------------------------------------------
def _scenario(name, settle, t_span=(0.0, 2.0)):
    return SimpleNamespace(name=name, settle_time=settle, t_span=t_span)


def test_common_settle_time():
    same = [_scenario("a", 1.0), _scenario("b", 1.0)]
    assert common_settle_time(same) == (1.0, None)
    t0, note = common_settle_time([_scenario("a", 0.5), _scenario("b", 1.5)])
    assert t0 == 1.5 and "using the largest, T0 = 1.5 s" in note
    assert common_settle_time([_scenario("a", 0.5), _scenario("b", 1.5)], 0.25) == (0.25, None)
    with pytest.raises(ArmsyncError, match="outside b's horizon"):
        common_settle_time([_scenario("a", 0.5), _scenario("b", 0.5, (0.0, 1.0))], 1.5)
    with pytest.raises(ArmsyncError, match="finite"):
        common_settle_time(same, math.nan)


def _log(channels, sent, streamed, messages, duration=2.0):
    sent = np.asarray(sent, dtype=float)
    return CommunicationLog(
        channels=tuple(channels), rate=1000.0, duration=duration, t0=0.0, sent=sent,
        delivered=sent.copy(), lost=np.zeros(len(channels)),
        streamed=np.asarray(streamed, dtype=float),
        messages={k: np.asarray(v) for k, v in messages.items()})


def test_cumulative_messages_counts_messages_and_streams():
    # A leader channel sending at t0 and at 0.5, 1.0 (one lost) and a neighbour channel
    # streaming in the work time [0, 0.5] U [1, 1.25] of the schedule.
    channels = [Channel("leader", 0, 1, 2), Channel("neighbour", 1, 2, 2)]
    log = _log(channels, sent=[3, 750.0], streamed=[0, 0.75],
               messages=dict(channel=[0, 0], sent=[0.5, 1.0], arrived=[0.5, np.nan]))
    schedule = Explicit(work=((0.0, 0.5), (1.0, 1.25)))
    result = SimpleNamespace(communication=log, t=np.linspace(0.0, 2.0, 9))
    t, counts = cumulative_messages(SimpleNamespace(schedule=schedule), result)
    assert t[0] == 0.0 and t[-1] == 2.0 and np.all(np.diff(t) > 0)
    work = np.clip(t, 0, 0.5) + np.clip(t - 1.0, 0, 0.25)
    expected = 1 + (t >= 0.5) + (t >= 1.0) + 1000.0 * work
    np.testing.assert_allclose(counts, expected, rtol=COUNT_RTOL)
    assert counts[-1] == pytest.approx(log.sent.sum(), rel=COUNT_RTOL)


def test_cumulative_messages_of_a_stream_outside_the_schedule_is_linear():
    # Streams all the time (law (28)) whatever the schedule: rate x elapsed time.
    log = _log([Channel("leader", 0, 1, 2)], sent=[2000.0], streamed=[2.0],
               messages=dict(channel=np.zeros(0, int), sent=np.zeros(0), arrived=np.zeros(0)))
    result = SimpleNamespace(communication=log, t=np.linspace(0.0, 2.0, 5))
    for schedule in (AlwaysOn(), Explicit(work=((0.0, 0.5),))):
        t, counts = cumulative_messages(SimpleNamespace(schedule=schedule), result)
        np.testing.assert_allclose(counts, 1000.0 * t, rtol=COUNT_RTOL)
    assert cumulative_messages(None, SimpleNamespace(communication=None)) is None
