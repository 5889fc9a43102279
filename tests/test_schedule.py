"""Tests of armsync.schedules: the paper's schedule, validation, random schedules, JAX
indicator, the registry of kinds, and a kind defined in this file run from a TOML scenario."""

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from decimal import Decimal
from importlib import resources
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as st

from armsync.errors import ScenarioError, ScheduleError
from armsync.scenario import load_scenario, run_scenario
from armsync.schedules import (
    SCHEDULE_KINDS,
    AlwaysOn,
    Explicit,
    Periodic,
    RandomAperiodic,
    Schedule,
    check_real,
    merge_intervals,
    paper_schedule,
    register_schedule,
    schedule_from_dict,
    schedule_from_table,
    table_arguments,
    work_indicator,
)

# omega1/omega2 are differences of boundaries; the brief asks 1e-12 (they are in fact exact).
OMEGA_TOL = 1e-12
# Work fractions sum interval lengths that are float differences (1.8 - 1.15 is
# 0.6500000000000001), so they match the decimal value to a few ulps, not exactly.
FRACTION_RTOL = 1e-12

# The paper's work time (Section 5) on [0, 5] and its switching instants. Compared EXACTLY:
# Periodic computes each boundary as the float nearest the decimal value, so a literal such
# as 3.35 must come out bit for bit (naive tiling gives 2.2 + 1.15 = 3.3499999999999996).
PAPER_INTERVALS = [[0.0, 0.6], [1.15, 1.8], [2.2, 2.8], [3.35, 4.0], [4.4, 5.0]]
PAPER_SWITCHES = [0.6, 1.15, 1.8, 2.2, 2.8, 3.35, 4.0, 4.4]


_INDICATOR = jax.jit(work_indicator)


def indicator_jit():
    return _INDICATOR


def boundary_probes(schedule, t0, t1):
    """Times at, just before and just after every boundary, plus a uniform grid."""
    b = schedule.work_intervals(t0, t1).ravel()
    probes = np.concatenate([b, np.nextafter(b, -np.inf), np.nextafter(b, np.inf),
                             np.linspace(t0 - 1.0, t1 + 1.0, 997)])
    return probes


# ------------------------------------------------------------------ the paper's schedule


def test_paper_omegas():
    s = paper_schedule()
    assert abs(s.omega1() - 0.6) <= OMEGA_TOL
    assert abs(s.omega2() - 1.15) <= OMEGA_TOL
    # Horizon-independent for a periodic schedule.
    assert s.omega1(0.0, 1.0) == s.omega1(0.0, 1000.0) == s.omega1()


def test_paper_work_fraction():
    assert math.isclose(paper_schedule().work_fraction(0.0, 2.2), 1.25 / 2.2, rel_tol=FRACTION_RTOL)
    assert math.isclose(paper_schedule().work_fraction(0.0, 22.0), 1.25 / 2.2, rel_tol=FRACTION_RTOL)


def test_paper_switch_times_exact():
    # 2.2 ends a rest and starts a work interval: it is a switch; (1.8, 2.2) is rest.
    assert paper_schedule().switch_times(0.0, 5.0).tolist() == PAPER_SWITCHES


def test_paper_intervals_exact():
    assert paper_schedule().work_intervals(0.0, 5.0).tolist() == PAPER_INTERVALS


def test_paper_rest_between_1_8_and_2_2():
    s = paper_schedule()
    assert s.is_work([1.8, 2.2]).all()
    assert not s.is_work(np.linspace(1.81, 2.19, 50)).any()


def test_periodic_boundaries_do_not_drift_far_out():
    # Period k of the pattern: boundaries are the floats nearest 2.2 k + a, exactly.
    s = paper_schedule()
    iv = s.work_intervals(0.0, 2200.0)
    assert iv.shape == (2000, 2)
    for k in (1, 3, 7, 100, 999):
        for col, (a, b) in enumerate([("0", "0.6"), ("1.15", "1.8")]):
            want_start = float(Decimal("2.2") * k + Decimal(a))
            want_end = float(Decimal("2.2") * k + Decimal(b))
            assert iv[2 * k + col].tolist() == [want_start, want_end]
    assert 3 * 2.2 != 6.6  # the drift the exact path avoids
    assert iv[6, 0] == 6.6


def test_paper_summary():
    d = paper_schedule().summary(0.0, 5.0)
    assert d["kind"] == "periodic" and d["n_switches"] == 8
    assert d["first_intervals"] == PAPER_INTERVALS
    assert d["parameters"] == {"period": 2.2, "work": [[0.0, 0.6], [1.15, 1.8]], "offset": 0.0}


# ------------------------------------------------------------------ periodic details


def test_periodic_offset_rests_before_it():
    s = Periodic(1.0, [[0.0, 0.5]], offset=0.25)
    assert s.work_intervals(0.0, 2.0).tolist() == [[0.25, 0.75], [1.25, 1.75]]
    assert not s.is_work(0.0)
    assert s.switch_times(0.0, 2.0).tolist() == [0.25, 0.75, 1.25, 1.75]


def test_periodic_pattern_wrapping_the_period_merges():
    s = Periodic(1.0, [[0.0, 0.3], [0.8, 1.0]])
    assert s.work_intervals(0.0, 3.5).tolist() == [[0.0, 0.3], [0.8, 1.3], [1.8, 2.3], [2.8, 3.3]]
    assert abs(s.omega1() - 0.3) <= OMEGA_TOL  # the first [0, 0.3] is a full work interval
    assert abs(s.omega2() - 1.0) <= OMEGA_TOL
    assert 1.0 not in s.switch_times(0.0, 3.5).tolist()


def test_periodic_touching_pattern_intervals_merge():
    s = Periodic(2.0, [[0.0, 0.5], [0.5, 1.0]])
    assert s.work_intervals(0.0, 4.0).tolist() == [[0.0, 1.0], [2.0, 3.0]]
    assert s.omega1() == 1.0 and s.omega2() == 2.0


def test_periodic_full_pattern_is_always_on():
    s = Periodic(1.0, [[0.0, 1.0]])
    assert s.switch_times(0.0, 10.0).size == 0
    assert s.omega1() == math.inf and s.work_fraction(0.0, 10.0) == 1.0


def test_periodic_horizon_not_starting_at_zero():
    s = paper_schedule()
    assert s.work_intervals(2.5, 4.2).tolist() == [[2.5, 2.8], [3.35, 4.0]]
    assert s.switch_times(2.2, 4.0).tolist() == [2.8, 3.35]


def test_periodic_non_decimal_parameters_use_float_path():
    p = 0.1 + 0.2  # 0.30000000000000004: 17 decimals, beyond the exact path
    s = Periodic(p, [[0.0, p / 2]])
    iv = s.work_intervals(0.0, 3.0)
    assert iv.shape == (10, 2)
    assert np.allclose(iv[:, 0], p * np.arange(10), rtol=0, atol=1e-12)


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    "work, match",
    [
        ([[0.0, 0.3], [0.4, 0.3]], r"schedule\.work\[2\] = \[0\.4, 0\.3\]: ends before it starts"),
        ([[0.0, 0.6], [0.5, 0.8]],
         r"schedule\.work\[2\] starts at 0\.5, before schedule\.work\[1\] ends at 0\.6 "
         r"\(intervals must be sorted and not overlap\)"),
        ([[1.0, 1.5], [0.0, 0.5]], r"schedule\.work\[2\] starts at 0\.0, before schedule\.work\[1\]"),
        ([[0.5, 0.5]], r"schedule\.work\[1\] = \[0\.5, 0\.5\]: has zero length"),
        ([[0.0, float("nan")]], r"schedule\.work\[1\]\[2\] = nan: expected a finite number"),
        ([[0.0]], r"schedule\.work\[1\] = \[0\.0\]: expected a pair"),
        ("0 1", r"schedule\.work = '0 1': expected a list"),
    ],
)
def test_bad_intervals_rejected(work, match):
    with pytest.raises(ScheduleError, match=match):
        Explicit(work)
    with pytest.raises(ScheduleError, match=match):
        Periodic(10.0, work)


def test_periodic_pattern_beyond_period_rejected():
    with pytest.raises(ScheduleError, match=r"schedule\.work\[2\] = \[1\.15, 2\.5\]: lies outside \[0, period\]"):
        Periodic(2.2, [[0.0, 0.6], [1.15, 2.5]])
    with pytest.raises(ScheduleError, match=r"work\[1\] = \[-0\.1, 0\.5\]: lies outside"):
        Periodic(2.2, [[-0.1, 0.5]])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"period": 0.0, "work": [[0, 1]]}, r"sched\.period = 0\.0: must be > 0"),
        ({"period": "2", "work": [[0, 1]]}, r"sched\.period = '2': expected a number"),
        ({"period": 2.0, "work": []}, r"sched\.work = \[\]: .* at least one"),
        ({"period": 2.0, "work": [[0, 1]], "offset": math.inf}, r"sched\.offset = inf"),
    ],
)
def test_bad_periodic_parameters_with_field(kwargs, match):
    with pytest.raises(ScheduleError, match=match):
        Periodic(**kwargs, field="sched")


@pytest.mark.parametrize(
    "args, match",
    [
        ((0.0, 1.0, 0.1, 0.2, 0), r"schedule\.work_min = 0\.0: must be > 0"),
        ((0.5, 0.4, 0.1, 0.2, 0), r"schedule\.work_max = 0\.4: must be >= schedule\.work_min = 0\.5"),
        ((0.1, 0.4, 0.3, 0.2, 0), r"schedule\.rest_max = 0\.2: must be >="),
        ((0.1, 0.4, 0.1, 0.2, -1), r"schedule\.seed = -1"),
        ((0.1, 0.4, 0.1, 0.2, 1.5), r"schedule\.seed = 1\.5"),
    ],
)
def test_bad_random_parameters(args, match):
    with pytest.raises(ScheduleError, match=match):
        RandomAperiodic(*args)


def test_bad_horizon():
    with pytest.raises(ScheduleError, match=r"t1 must be > t0"):
        paper_schedule().work_intervals(1.0, 1.0)


# ------------------------------------------------------------------ explicit schedules


def test_explicit_touching_intervals_merge_and_outside_is_rest():
    s = Explicit([[1.0, 2.0], [2.0, 3.0], [4.0, 5.0]])
    assert s.work_intervals(0.0, 10.0).tolist() == [[1.0, 3.0], [4.0, 5.0]]
    assert s.switch_times(0.0, 10.0).tolist() == [1.0, 3.0, 4.0, 5.0]
    assert s.is_work([0.5, 1.0, 2.0, 3.0, 3.5, 5.0, 6.0]).tolist() == [False, True, True, True, False, True, False]


def test_explicit_omegas_over_the_horizon():
    s = Explicit([[0.0, 1.0], [1.5, 2.0], [4.0, 4.25]])
    # Last rest extends to t1: omega2 = max(1.5, 2.5, 6 - 4) = 2.5.
    assert s.omega1(0.0, 6.0) == 0.25 and s.omega2(0.0, 6.0) == 2.5
    # A horizon that cuts an interval counts its clipped length.
    assert s.omega1(0.0, 1.75) == 0.25


def test_explicit_empty_is_always_rest():
    s = Explicit([])
    assert s.work_intervals(0.0, 1.0).shape == (0, 2)
    assert s.omega1(0.0, 1.0) == 0.0 and s.omega2(0.0, 1.0) == math.inf
    assert s.work_fraction(0.0, 1.0) == 0.0
    starts, ends = s.as_arrays(0.0, 1.0)
    assert starts.shape == (0,)
    assert not bool(indicator_jit()(0.5, starts, ends))
    assert not indicator_jit()(jnp.linspace(-1, 2, 7), starts, ends).any()


def test_always_on():
    s = AlwaysOn()
    assert s.work_intervals(0.0, 3.0).tolist() == [[0.0, 3.0]]
    assert s.switch_times(0.0, 3.0).size == 0
    assert s.omega1() == s.omega2() == math.inf
    assert s.work_fraction(0.0, 3.0) == 1.0
    assert s.is_work([-5.0, 0.0, 1e9]).all()


# ------------------------------------------------------------------ random schedules


def test_random_reproducible_by_seed_and_prefix_stable():
    a = RandomAperiodic(0.2, 0.5, 0.1, 0.3, seed=3)
    b = RandomAperiodic(0.2, 0.5, 0.1, 0.3, seed=3)
    long_first = b.work_intervals(0.0, 1000.0)
    short = a.work_intervals(0.0, 10.0)
    assert np.array_equal(short[:-1], long_first[: short.shape[0] - 1])
    assert np.array_equal(a.work_intervals(0.0, 1000.0), long_first)
    c = RandomAperiodic(0.2, 0.5, 0.1, 0.3, seed=4)
    assert not np.array_equal(c.work_intervals(0.0, 10.0), short)


@pytest.mark.parametrize("seed", range(5))
def test_random_within_bounds(seed):
    s = RandomAperiodic(0.2, 0.5, 0.1, 0.3, seed)
    iv = s.work_intervals(0.0, 500.0)[:-1]  # the last one may be cut by t1
    assert iv[0, 0] == 0.0
    work, rest = iv[:, 1] - iv[:, 0], iv[1:, 0] - iv[:-1, 1]
    tol = 1e-12 * 500.0  # boundaries are running sums: errors grow with t
    assert work.min() >= 0.2 - tol and work.max() <= 0.5 + tol
    assert rest.min() >= 0.1 - tol and rest.max() <= 0.3 + tol
    lo, hi = s.omega_bounds()
    assert (lo, hi) == (0.2, 0.8)
    assert s.omega2(0.0, 500.0) <= hi + tol and s.omega1(0.0, iv[-1, 1]) >= lo - tol
    # Uniform draws: with ~1000 intervals, both ends of each range are approached.
    assert work.min() < 0.21 and work.max() > 0.49


# ------------------------------------------------------------------ JAX indicator


@pytest.mark.parametrize(
    "schedule",
    [
        paper_schedule(),
        Periodic(1.0, [[0.0, 0.3], [0.8, 1.0]], offset=0.5),
        Explicit([[0.1, 0.2], [0.2, 0.7], [3.0, 4.5]]),
        RandomAperiodic(0.05, 0.4, 0.05, 0.4, 11),
        AlwaysOn(),
    ],
    ids=["paper", "wrap-offset", "explicit", "random", "always"],
)
def test_work_indicator_jit_agrees_with_is_work(schedule):
    t0, t1 = 0.0, 7.0
    starts, ends = schedule.as_arrays(t0, t1)
    assert starts.dtype == jnp.float64
    probes = boundary_probes(schedule, t0, t1)
    probes = probes[(probes >= t0) & (probes <= t1)]  # the arrays describe [t0, t1] only
    want = schedule.is_work(probes)
    got = np.asarray(indicator_jit()(jnp.asarray(probes), starts, ends))
    assert np.array_equal(got, want)
    # Closed intervals: every boundary is work, and both readings agree one by one (scalars).
    for b in schedule.work_intervals(t0, t1).ravel()[:6]:
        assert bool(indicator_jit()(b, starts, ends)) and bool(schedule.is_work(b))


def test_work_indicator_padding_does_not_change_the_answer():
    s = paper_schedule()
    starts, ends = s.as_arrays(0.0, 5.0)
    ps, pe = s.as_arrays(0.0, 5.0, size=16)
    assert ps.shape == (16,)
    t = jnp.asarray(boundary_probes(s, 0.0, 5.0))
    assert np.array_equal(np.asarray(indicator_jit()(t, ps, pe)), np.asarray(indicator_jit()(t, starts, ends)))
    assert not bool(indicator_jit()(jnp.inf, ps, pe))
    with pytest.raises(ScheduleError, match="size = 3"):
        s.as_arrays(0.0, 5.0, size=3)


def test_work_indicator_vmaps():
    starts, ends = paper_schedule().as_arrays(0.0, 5.0)
    ts = jnp.array([0.3, 0.9, 2.2, 4.9])
    out = jax.vmap(lambda t: work_indicator(t, starts, ends))(ts)
    assert out.tolist() == [True, False, True, True]


# ------------------------------------------------------------------ hypothesis: explicit


@st.composite
def explicit_schedules(draw):
    n = draw(st.integers(0, 12))
    # Rests of at least 0.01 keep the intervals apart (touching ones would merge, and a
    # one-ulp rest has no midpoint to probe).
    gaps = draw(st.lists(st.floats(0.01, 3.0), min_size=n, max_size=n))
    lengths = draw(st.lists(st.floats(0.01, 3.0), min_size=n, max_size=n))
    t, work = draw(st.floats(-5.0, 5.0)), []
    for g, ln in zip(gaps, lengths):
        a = t + g
        work.append([a, a + ln])
        t = a + ln
    return work


@settings(max_examples=300, deadline=None)
@given(explicit_schedules(), st.floats(0.1, 5.0), st.floats(0.1, 5.0))
def test_explicit_work_fraction_and_alternating_switches(work, before, after):
    s = Explicit(work)
    t0 = (work[0][0] if work else 0.0) - before
    t1 = (work[-1][1] if work else 1.0) + after
    lengths = [b - a for a, b in work]
    assert math.isclose(s.work_fraction(t0, t1), math.fsum(lengths) / (t1 - t0),
                        rel_tol=FRACTION_RTOL, abs_tol=1e-15)
    sw = s.switch_times(t0, t1)
    assert sw.size == 2 * len(work)
    assert np.all(np.diff(sw) > 0)
    # Between consecutive switches the state alternates rest, work, rest, ...
    edges = np.concatenate([[t0], sw, [t1]])
    mids = (edges[:-1] + edges[1:]) / 2
    state = s.is_work(mids)
    assert not state[0] and not state[-1]
    assert np.all(state[1:] != state[:-1])


@settings(max_examples=200, deadline=None)
@given(explicit_schedules(), st.lists(st.floats(-20.0, 60.0), min_size=1, max_size=50))
def test_explicit_indicator_matches_definition(work, ts):
    s = Explicit(work)
    ts = np.array(ts)
    want = np.array([any(a <= t <= b for a, b in work) for t in ts])
    assert np.array_equal(s.is_work(ts), want)
    # Fixed shapes (padded times and intervals) so the jitted indicator compiles once.
    starts, ends = s.as_arrays(-20.0, 60.0, size=12)
    padded = np.concatenate([ts, np.full(50 - ts.size, np.nan)])
    got = np.asarray(_INDICATOR(jnp.asarray(padded), starts, ends))[: ts.size]
    assert np.array_equal(got, want)


# ------------------------------------------------------------------ loader


def test_loader_builds_each_kind():
    assert schedule_from_dict({"kind": "always"}) == AlwaysOn()
    p = schedule_from_dict({"kind": "periodic", "period": 2.2, "work": [[0, 0.6], [1.15, 1.8]]})
    assert p == paper_schedule()
    assert schedule_from_dict({"kind": "explicit", "work": [[0, 1]]}) == Explicit([[0.0, 1.0]])
    r = schedule_from_dict({"kind": "random", "work_min": 0.1, "work_max": 0.2,
                            "rest_min": 0.1, "rest_max": 0.3, "seed": 5})
    assert r == RandomAperiodic(0.1, 0.2, 0.1, 0.3, 5)


@pytest.mark.parametrize(
    "d, match",
    [
        ({"kind": "sometimes"}, r"scenario\.schedule\.kind = 'sometimes': unknown; expected one of"),
        ({"period": 1.0}, r"scenario\.schedule: missing 'kind'"),
        ({"kind": "periodic", "period": 1.0, "work": [[0, 1]], "phase": 0.1},
         r"scenario\.schedule: unknown key\(s\) \['phase'\] for kind = 'periodic'; allowed: "
         r"\['kind', 'period', 'work', 'offset'\]"),
        ({"kind": "random", "work_min": 0.1}, r"missing key\(s\) \['work_max', 'rest_min', 'rest_max', 'seed'\]"),
        ({"kind": "always", "period": 1.0}, r"unknown key\(s\) \['period'\]"),
        ({"kind": "periodic", "period": 1.0, "work": [[0.5, 0.2]]},
         r"scenario\.schedule\.work\[1\] = \[0\.5, 0\.2\]: ends before it starts"),
        ([1, 2], r"scenario\.schedule = \[1, 2\]: expected a table"),
    ],
)
def test_loader_errors_name_the_field(d, match):
    with pytest.raises(ScheduleError, match=match):
        schedule_from_dict(d, field="scenario.schedule")


def test_loader_is_the_registry():
    assert {k: SCHEDULE_KINDS[k] for k in ("always", "periodic", "explicit", "random")} == {
        "always": AlwaysOn, "periodic": Periodic, "explicit": Explicit, "random": RandomAperiodic}
    assert schedule_from_table({"kind": "explicit", "work": [[0, 1]]}, "s") == Explicit([[0, 1]])
    with pytest.raises(ScheduleError, match=r"^s\.kind = 'weekly': unknown; expected one of "
                                            r"\[.*'always'.*'random'.*\]"):
        schedule_from_table({"kind": "weekly"}, "s")


def test_register_schedule_refuses_what_is_not_a_kind():
    with pytest.raises(TypeError, match="not a Schedule subclass"):
        register_schedule(type("NotASchedule", (), {"kind": "nothing"}))
    with pytest.raises(TypeError, match="non-empty string"):
        register_schedule(type("NoKind", (Explicit,), {"kind": ""}))
    assert "nothing" not in SCHEDULE_KINDS and "" not in SCHEDULE_KINDS


# ------------------------------------------------------------------ a kind defined here


@dataclasses.dataclass(frozen=True)
class Burst(Schedule):
    """Work bursts of one ``length`` starting at the instants ``starts`` (increasing, each at
    least ``length`` after the one before); rest elsewhere."""

    starts: tuple
    length: float
    field: str = dataclasses.field(default="schedule", kw_only=True, repr=False, compare=False)
    kind: ClassVar[str] = "burst-test"

    def __post_init__(self):
        f = self.field
        length = check_real(self.length, f"{f}.length")
        if length <= 0:
            raise ScheduleError(f"{f}.length = {length!r}: must be > 0")
        if not isinstance(self.starts, list | tuple) or not self.starts:
            raise ScheduleError(f"{f}.starts = {self.starts!r}: expected a non-empty list")
        starts = tuple(check_real(s, f"{f}.starts[{k + 1}]") for k, s in enumerate(self.starts))
        for k in range(1, len(starts)):
            if starts[k] < starts[k - 1] + length:
                raise ScheduleError(
                    f"{f}.starts[{k + 1}] = {starts[k]!r}: before the burst from "
                    f"{f}.starts[{k}] ends at {starts[k - 1] + length!r}")
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "length", length)

    @classmethod
    def from_table(cls, table: Mapping, field: str) -> "Burst":
        return cls(**table_arguments(table, field, cls.kind, ("starts", "length")), field=field)

    def parameters(self) -> dict:
        return {"starts": list(self.starts), "length": self.length}

    def intervals(self, t0, t1):
        s = np.asarray(self.starts, dtype=np.float64)
        iv = merge_intervals(np.stack([s, s + self.length], axis=1))
        return iv[(iv[:, 1] >= t0) & (iv[:, 0] <= t1)]


BURST_STARTS = [0.0, 0.5, 1.2]
BURST_LENGTH = 0.2
BURST_T1 = 1.5


@pytest.fixture
def burst_kind():
    """Burst registered for the test and removed after it (the registry is process-wide)."""
    assert Burst.kind not in SCHEDULE_KINDS
    assert register_schedule(Burst) is Burst
    yield Burst
    del SCHEDULE_KINDS[Burst.kind]


def burst_toml(schedule: dict | None = None, **control) -> str:
    """The built-in paper-fig4 scenario as TOML text, with ``[schedule] kind = "burst-test"``,
    the damped inverse (so no run stops at a singular configuration) and t1 = 1.5 s."""
    text = resources.files("armsync.scenario.builtin").joinpath("paper-fig4.toml").read_text()
    data = tomllib.loads(text)
    data["name"] = "paper-fig4-burst"
    data["schedule"] = schedule or {"kind": Burst.kind, "starts": BURST_STARTS,
                                    "length": BURST_LENGTH}
    data["control"].update(inverse="damped", **control)
    data["simulation"]["t1"] = BURST_T1
    data["output"]["settle_time"] = 1.0
    return tomli_w.dumps(data)


def test_new_kind_runs_from_a_toml_scenario(burst_kind, tmp_path):
    path = tmp_path / "burst.toml"
    path.write_text(burst_toml())
    assert '[schedule]\nkind = "burst-test"' in path.read_text()
    scenario = load_scenario(path)
    assert isinstance(scenario.schedule, Burst)
    assert scenario.schedule == Burst(BURST_STARTS, BURST_LENGTH)
    result = run_scenario(scenario)
    assert result.status.ok, result.status
    assert result.t[-1] == BURST_T1
    assert result.metadata["schedule"]["kind"] == "burst-test"
    assert result.metadata["schedule"]["parameters"] == {"starts": BURST_STARTS,
                                                         "length": BURST_LENGTH}
    assert math.isclose(result.work_fraction, 3 * BURST_LENGTH / BURST_T1, rel_tol=1e-12)
    # The saved work mask is the bursts' closed intervals [0, 0.2], [0.5, 0.7], [1.2, 1.4]
    # (compared away from the boundaries, where a saved instant may sit an ulp either side).
    t, work = np.asarray(result.t), np.asarray(result.work, dtype=bool)
    bounds = np.array([[s, s + BURST_LENGTH] for s in BURST_STARTS]).ravel()
    away = np.min(np.abs(t[:, None] - bounds[None, :]), axis=1) > 1e-9
    want = np.any([(a <= t) & (t <= a + BURST_LENGTH) for a in BURST_STARTS], axis=0)
    np.testing.assert_array_equal(work[away], want[away])
    assert work[away].sum() > 100 and (~work[away]).sum() > 100


@pytest.mark.parametrize(
    "schedule, start, text",
    [
        ({"kind": "burst-test", "starts": [0.0, 0.1], "length": 0.2}, "schedule.starts[2] = 0.1",
         "before the burst from schedule.starts[1] ends at 0.2"),
        ({"kind": "burst-test", "starts": [0.0], "length": -1}, "schedule.length = -1.0",
         "must be > 0"),
        ({"kind": "burst-test", "starts": [0.0], "length": 0.2, "period": 1},
         "schedule: unknown key(s) ['period'] for kind = 'burst-test'",
         "allowed: ['kind', 'starts', 'length']"),
        ({"kind": "burst-test", "starts": [0.0]}, "schedule: missing key(s) ['length']", ""),
    ],
)
def test_new_kind_validates_its_table(burst_kind, schedule, start, text):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tomllib.loads(burst_toml(schedule)))
    assert str(info.value).startswith(start), str(info.value)
    assert text in str(info.value)


def test_new_kind_under_the_continuous_law_is_refused(burst_kind):
    with pytest.raises(ScenarioError, match=r"^schedule\.kind = 'burst-test': control\.law = "
                                            r"'continuous' applies law \(28\)"):
        load_scenario(tomllib.loads(burst_toml(law="continuous")))
