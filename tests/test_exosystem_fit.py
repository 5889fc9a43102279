"""The sum-of-sinusoids fit behind `armsync exosystem` sees the expressions' own content:
it fits and checks at random instants over a window of at least FIT_MIN_SPAN s, refuses a
frequency whose phase float64 times cannot resolve there, and reports the real misfit
(issue 30; docs/communication.md, "The leader as an exosystem")."""

from __future__ import annotations

import re

import numpy as np
import pytest

from armsync.desired import Trajectory
from armsync.errors import ExpressionError
from armsync.exosystem import FIT_MIN_SPAN, PHASE_TOL, fit_sinusoids, sinusoids


def xd(*expressions):
    return Trajectory.from_expressions(list(expressions), field="x_d")


def misfit_of(message: str) -> float:
    return float(re.search(r"off by (\S+) at t = ", message).group(1))


def test_a_frequency_far_above_the_content_is_refused_with_the_real_misfit():
    """sin(t) at omega = 1e6: over four periods of 1e6 (25 us) sin(t) looked like a line,
    refused as off by 1.26e-05; over FIT_MIN_SPAN s it is off by its own size."""
    with pytest.raises(ExpressionError) as info:
        fit_sinusoids(xd("sin(t)", "cos(t)"), [1e6])
    message = str(info.value)
    assert message.startswith("x_d is not a sum of sinusoids at omegas = [1000000.0] rad/s")
    assert 0.5 < misfit_of(message) < 2.0, message
    assert f"random instants on [0, {FIT_MIN_SPAN:g}] s" in message


def test_a_frequency_whose_phase_float64_times_cannot_resolve_is_refused():
    """omega = 1e300 over 2.5e-299 s saw a constant and wrote x_d = (0, 1)."""
    with pytest.raises(ExpressionError, match=r"^omega = 1e\+300 rad/s: float64 times on the "
                                              r"fit window \[0, 100\] s resolve its phase only "
                                              r"to 2\.22e\+286 rad .*omega <= 4\.5e\+07 rad/s"):
        fit_sinusoids(xd("sin(t)", "cos(t)"), [1e300])
    # At the limit's edge: omega max|t| eps against PHASE_TOL.
    edge = PHASE_TOL / (FIT_MIN_SPAN * np.finfo(float).eps)
    with pytest.raises(ExpressionError, match="resolve its phase"):
        fit_sinusoids(xd("sin(t)"), [1.01 * edge])
    # A later t0 moves the window, and the round-off with it.
    with pytest.raises(ExpressionError, match=r"fit window \[1e\+12, 1e\+12 \+ 100\] s"):
        fit_sinusoids(xd("sin(t)"), [1.0], t0=1e12)


@pytest.mark.parametrize("omegas", [[float("nan")], [float("inf")], [0.0], [-1.0], []])
def test_frequencies_must_be_finite_and_positive(omegas):
    with pytest.raises(ExpressionError, match="expected finite frequencies > 0"):
        fit_sinusoids(xd("sin(t)"), omegas)


def test_content_slower_than_the_slowest_frequency_is_seen():
    # 1e-3 sin(0.01 t) moves by ~1e-3 over 100 s: not part of a fit at omega = 1.
    with pytest.raises(ExpressionError, match="not a sum of sinusoids"):
        fit_sinusoids(xd("sin(t) + 1e-3*sin(0.01*t)"), [1.0])


def test_an_exact_sum_is_fitted_at_low_and_high_frequencies():
    offsets, amplitudes, phases = fit_sinusoids(xd("2*sin(3*t + 1)", "cos(2*t + 6)"),
                                                [3.0, 2.0])
    np.testing.assert_allclose(offsets, 0.0, atol=1e-12)
    np.testing.assert_allclose(amplitudes, [[2.0, 0.0], [0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(phases[0, 0], 1.0, atol=1e-12)
    # A fast one within the phase limit: fitted to its round-off (omega T eps = 2.2e-8).
    offsets, amplitudes, phases = fit_sinusoids(xd("0.5 + sin(1e6*t + 0.3)"), [1e6])
    np.testing.assert_allclose(offsets, 0.5, atol=1e-6)
    np.testing.assert_allclose(amplitudes, [[1.0]], atol=1e-6)
    np.testing.assert_allclose(phases, [[0.3]], atol=1e-6)


def test_the_fit_is_reproducible_and_its_exosystem_is_the_expressions():
    expressions = ("1.7 + 0.2*sin(2*t)", "0.9 + 0.2*cos(3*t)")
    first = fit_sinusoids(xd(*expressions), [2.0, 3.0])
    second = fit_sinusoids(xd(*expressions), [2.0, 3.0])
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)
    exo = sinusoids([2.0, 3.0], first[1], first[2], first[0])
    ts = np.linspace(0.0, 50.0, 101)
    got = np.array([np.asarray(exo.position(t)) for t in ts])
    want = np.stack([1.7 + 0.2 * np.sin(2 * ts), 0.9 + 0.2 * np.cos(3 * ts)], axis=1)
    np.testing.assert_allclose(got, want, atol=1e-11)


def test_a_non_finite_expression_is_refused_with_its_instant():
    with pytest.raises(ExpressionError, match=r"x_d is not finite at t = .* s \(on the fit "
                                              r"window \[0, 100\] s\)"):
        fit_sinusoids(xd("sqrt(t - 50)"), [1.0])


def test_the_cli_reports_the_misfit_and_writes_nothing(capsys):
    from armsync.cli import main

    assert main(["exosystem", "--omega", "1e6", "sin(t)", "cos(t)"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "not a sum of sinusoids at omegas = [1000000.0] rad/s" in err
    assert 0.5 < misfit_of(err) < 2.0, err
    assert main(["exosystem", "--omega", "1e300", "sin(t)", "cos(t)"]) == 2
    assert "resolve its phase only to" in capsys.readouterr().err
