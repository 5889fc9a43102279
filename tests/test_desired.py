"""Tests of armsync.desired: the whitelist parser and the desired trajectory x_d(t)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armsync.desired import Trajectory, paper_trajectory, parse_expression
from armsync.errors import ArmsyncError, ExpressionError

# The paper's formulas are O(20) at most; float64 rounding of sin/cos there is ~1e-14 worst.
PAPER_TOL = 1e-12
# XLA's float64 sin/exp/log/pow are within 2 ulp of NumPy's on random inputs (measured).
LIBM_RTOL = 1e-14
# Central differences with h = 1e-5: truncation ~h^2 |f'''| ~ 1e-9, rounding ~eps/h ~ 1e-11.
FD_STEP = 1e-5
FD_TOL = 1e-7
# The same formula computed two ways (eager vs jit, expression vs callable): XLA may fuse or
# reorder, which moves a result by a few ulp.
SAME_RTOL = 1e-14
SAME_ATOL = 1e-15
# Rounding allowance per operation in the reference evaluator, in units of eps: each side
# rounds, and XLA's transcendental functions differ from NumPy's by up to 2 ulp.
ULPS = 8
U = ULPS * np.finfo(np.float64).eps

TS = np.linspace(-5.0, 5.0, 101)


def test_paper_trajectory_matches_hand_derivatives():
    x, dx, ddx = jax.vmap(paper_trajectory().evaluate)(jnp.asarray(TS))
    want_x = np.stack([2 * np.sin(3 * TS + 1), np.cos(2 * TS + 6)], axis=1)
    want_dx = np.stack([6 * np.cos(3 * TS + 1), -2 * np.sin(2 * TS + 6)], axis=1)
    want_ddx = np.stack([-18 * np.sin(3 * TS + 1), -4 * np.cos(2 * TS + 6)], axis=1)
    for got, want in ((x, want_x), (dx, want_dx), (ddx, want_ddx)):
        assert got.dtype == jnp.float64 and got.shape == (TS.size, 2)
        np.testing.assert_allclose(got, want, rtol=0, atol=PAPER_TOL)
    tr = paper_trajectory()
    np.testing.assert_allclose(jax.vmap(tr.velocity)(TS), want_dx, rtol=0, atol=PAPER_TOL)
    np.testing.assert_allclose(jax.vmap(tr.acceleration)(TS), want_ddx, rtol=0, atol=PAPER_TOL)
    assert tr.expressions == ("2*sin(3*t + 1)", "cos(2*t + 6)") and tr.dim == 2


@pytest.mark.parametrize("name, ts", [
    ("sin", TS), ("cos", TS), ("tan", np.linspace(-1.5, 1.5, 31)), ("exp", TS),
    ("log", np.linspace(0.01, 9, 31)), ("sqrt", np.linspace(0, 9, 31)), ("abs", TS)])
def test_each_function_matches_numpy(name, ts):
    got = jax.vmap(parse_expression(f"{name}(t)"))(jnp.asarray(ts))
    np.testing.assert_allclose(got, getattr(np, name)(ts), rtol=LIBM_RTOL, atol=0)


@pytest.mark.parametrize("text, want", [
    ("t + 2.5", lambda t: t + 2.5), ("t - 2", lambda t: t - 2), ("t * 3", lambda t: t * 3),
    ("t / 4", lambda t: t / 4), ("t ** 2", lambda t: t**2), ("t ** -3", lambda t: t**-3.0),
    ("abs(t) ** 0.5", lambda t: np.abs(t) ** 0.5), ("2 ** t", lambda t: 2.0**t),
    ("-t", lambda t: -t), ("+t", lambda t: t), ("pi * t", lambda t: np.pi * t),
    ("1 + 2 * t", lambda t: 1 + 2 * t), ("(1 + 2) * t", lambda t: 3 * t),
    ("2 * t ** 2", lambda t: 2 * t**2), ("t / 2 / 4", lambda t: t / 8),
    ("t - 1 - 1", lambda t: t - 2), ("-t ** 2", lambda t: -(t**2)),
    ("t ** 2 ** 0.5", lambda t: t ** (2**0.5)),
    ("(-t) ** 2", lambda t: t**2), ("1e-3 * t", lambda t: 1e-3 * t),
])
def test_operators_and_precedence_match_numpy(text, want):
    ts = np.linspace(0.25, 3.0, 12)
    with np.errstate(all="ignore"):
        expected = want(ts)
    got = jax.vmap(parse_expression(text))(jnp.asarray(ts))
    np.testing.assert_allclose(got, expected, rtol=LIBM_RTOL, atol=0)


def test_power_is_right_associative_and_unary_minus_binds_looser():
    assert float(parse_expression("2**3**2")(0.0)) == 512.0
    assert float(parse_expression("-t**2")(3.0)) == -9.0
    assert float(parse_expression("-2**2")(0.0)) == -4.0
    assert float(parse_expression("(-2)**3")(0.0)) == -8.0
    assert float(parse_expression("2**-1")(0.0)) == 0.5


@pytest.mark.parametrize("text", [
    "2*sin(3*t + 1)", "exp(-t**2/2)*cos(5*t)", "sqrt(1 + t**2)", "log(2 + sin(t))",
    "tan(t/3) - 1/(1 + t**2)", "abs(t - 10)*t**3", "t**t", "2**(t/2) * pi"])
def test_autodiff_matches_central_differences(text):
    tr = Trajectory.from_expressions([text])
    for t in np.linspace(0.3, 1.7, 8):
        x_plus, x_minus = tr.position(t + FD_STEP), tr.position(t - FD_STEP)
        v_plus, v_minus = tr.velocity(t + FD_STEP), tr.velocity(t - FD_STEP)
        _, dx, ddx = tr.evaluate(t)
        np.testing.assert_allclose(dx, (x_plus - x_minus) / (2 * FD_STEP), rtol=FD_TOL,
                                   atol=FD_TOL)
        np.testing.assert_allclose(ddx, (v_plus - v_minus) / (2 * FD_STEP), rtol=FD_TOL,
                                   atol=FD_TOL)


def test_derivative_with_respect_to_parameters():
    expr = parse_expression("A*sin(w*t) + A**2", params=["A", "w"])
    t, p = 0.7, jnp.array([1.5, 3.0])
    grad = jax.grad(expr, argnums=1)(t, p)
    want = [np.sin(3.0 * t) + 2 * 1.5, 1.5 * t * np.cos(3.0 * t)]
    np.testing.assert_allclose(grad, want, rtol=LIBM_RTOL)
    tr = Trajectory.from_expressions(["A*sin(w*t) + A**2", "w"], params={"A": 1.5, "w": 3.0})
    d_tr = jax.grad(lambda tr: tr.position(t)[0])(tr)
    np.testing.assert_allclose(d_tr.params, want, rtol=LIBM_RTOL)
    # and d/dA of the velocity, w cos(w t), by autodiff through the jvp
    d_vel = jax.grad(lambda tr: tr.velocity(t)[0])(tr).params[0]
    np.testing.assert_allclose(d_vel, 3.0 * np.cos(3.0 * t), rtol=LIBM_RTOL)


def test_jit_and_vmap_over_t_and_params():
    tr = Trajectory.from_expressions(["A*sin(3*t + 1)", "cos(2*t + 6)"], params={"A": 2.0})
    eager = [tr.evaluate(t) for t in TS[:5]]
    jitted = jax.jit(Trajectory.evaluate)
    for t, want in zip(TS[:5], eager):
        for got, w in zip(jitted(tr, t), want):
            np.testing.assert_allclose(got, w, rtol=SAME_RTOL, atol=SAME_ATOL)
    paper = jax.vmap(paper_trajectory().position)(TS)
    np.testing.assert_allclose(jax.vmap(tr.position)(TS), paper, rtol=SAME_RTOL, atol=SAME_ATOL)
    amplitudes = jnp.array([[0.5], [1.0], [2.0]])
    batch = eqx.tree_at(lambda tr: tr.params, tr, amplitudes)
    x = jax.jit(jax.vmap(Trajectory.position, in_axes=(0, None)))(batch, 0.4)
    np.testing.assert_allclose(x[:, 0], amplitudes[:, 0] * np.sin(3 * 0.4 + 1), rtol=LIBM_RTOL)
    np.testing.assert_allclose(x[:, 1], np.cos(2 * 0.4 + 6), rtol=LIBM_RTOL)


def test_equal_expressions_share_the_static_function():
    # jit caches key on static fields: re-parsing the same text must not force a recompile.
    assert paper_trajectory().fn == paper_trajectory().fn
    assert hash(paper_trajectory().fn) == hash(paper_trajectory().fn)
    assert parse_expression("t") != parse_expression("t", params=["A"])


REJECTED = [
    ("__import__('os')", "__import__", "column 1"),
    ("__import__('os').system('echo no')", "__import__('os').system", "column 1"),
    ("t.real", "t.real", "column 1"),
    ("2*x", "x", "column 3"),
    ("sin(t, 1)", "sin(t, 1)", "column 1"),
    ("sin(t=1)", "sin(t=1)", "column 1"),
    ("1 + open(1)", "open", "column 5"),
    ("t if t else 1", "t if t else 1", "column 1"),
    ("t > 1", "t > 1", "column 1"),
    ("[t]", "[t]", "column 1"),
    ("t[0]", "t[0]", "column 1"),
    ("t // 2", "//", "column 3"),
    ("(t) % 2", "%", "column 5"),
    ("t ^ 2", "^", "column 3"),
    ("True", "True", "column 1"),
    ("'a'", "'a'", "column 1"),
    ("1j", "1j", "column 1"),
    ("lambda: 1", "lambda: 1", "column 1"),
    ("sin", "sin", "column 1"),
    ("not t", "not", "column 1"),
    ("1e400", "1e400", "column 1"),
    ("2 * \u03c0", "\u03c0", "column 5"),
    ("  cos(t) + y", "y", "column 12"),
    ("(t\n + z)", "z", "line 2, column 4"),
]


@pytest.mark.parametrize("text, piece, where", REJECTED)
def test_rejected_inputs_name_field_piece_and_column(text, piece, where):
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, field="desired.x[2]")
    message = str(info.value)
    assert message.startswith("desired.x[2]: ")
    assert f"{piece!r} at {where} is not allowed" in message
    assert "sin cos tan exp log sqrt abs, pi, t" in message


@pytest.mark.parametrize("text, quoted", [
    ("", "is empty"), ("   ", "is empty"), ("1 +", "'1 +'"), ("sin(", "'sin('"),
    ("t t", "'t t'"), ("t = 1", "'t = 1'"), ("x" * 1001, "1001 characters"),
    ("-" * 100 + "t", "deeper than 100"), ("sin(" * 101 + "t" + ")" * 101, "deeper than 100"),
    (3.0, "must be a string")])
def test_malformed_inputs_name_the_field(text, quoted):
    with pytest.raises(ExpressionError, match=r"^desired\.x\[1\]: ") as info:
        parse_expression(text, field="desired.x[1]")
    assert quoted in str(info.value)


def test_limits_are_inclusive():
    assert float(parse_expression("-" * 99 + "t")(2.0)) == -2.0
    assert float(parse_expression("t" + " " * 999)(2.0)) == 2.0
    assert isinstance(ExpressionError("x"), (ArmsyncError, ValueError))


@pytest.mark.parametrize("names", [["t"], ["pi"], ["sin"], ["1a"], ["a b"], ["lambda"],
                                   ["A", "A"], "A"])
def test_bad_parameter_names(names):
    with pytest.raises(ExpressionError, match="^f: "):
        parse_expression("1", field="f", params=names)


def test_parameters_are_used_only_where_declared():
    assert float(parse_expression("A*t", params=["A"])(2.0, jnp.array([1.5]))) == 3.0
    with pytest.raises(ExpressionError, match="'A' at column 1"):
        parse_expression("A*t")
    with pytest.raises(ValueError, match="shape"):
        parse_expression("A*t", params=["A"])(2.0)
    with pytest.raises(ExpressionError, match=r"desired\.x\[2\]: 'B'"):
        Trajectory.from_expressions(["A*t", "B"], params={"A": 1.0})
    for bad in ({"A": float("nan")}, {"A": True}, {"A": "1"}):
        with pytest.raises(ExpressionError, match="desired.x: parameter A"):
            Trajectory.from_expressions(["A*t"], params=bad)
    for bad in ("sin(t)", [], None):
        with pytest.raises(ExpressionError, match="desired.x: expected a non-empty list"):
            Trajectory.from_expressions(bad)


def test_constant_expression_is_float64_with_zero_derivatives():
    x, dx, ddx = Trajectory.from_expressions(["1", "pi"]).evaluate(0)
    assert x.dtype == dx.dtype == ddx.dtype == jnp.float64
    np.testing.assert_array_equal(x, [1.0, np.pi])
    np.testing.assert_array_equal(dx, [0.0, 0.0])
    np.testing.assert_array_equal(ddx, [0.0, 0.0])


def test_from_callable():
    tr = Trajectory.from_callable(
        lambda t: jnp.stack([2 * jnp.sin(3 * t + 1), jnp.cos(2 * t + 6)]), 2)
    for got, want in zip(tr.evaluate(0.9), paper_trajectory().evaluate(0.9)):
        np.testing.assert_allclose(got, want, rtol=SAME_RTOL, atol=SAME_ATOL)
    assert tr.expressions is None
    tr = Trajectory.from_callable(lambda t, p: p[0] * jnp.array([t, t**2]), 2, params={"A": 3.0})
    np.testing.assert_allclose(tr.acceleration(1.0), [0.0, 6.0], rtol=SAME_RTOL, atol=SAME_ATOL)
    with pytest.raises(ExpressionError, match=r"shape \(3,\).*expected \(2,\)"):
        Trajectory.from_callable(lambda t: jnp.zeros(3), 2)
    with pytest.raises(ExpressionError, match="the callable fails"):
        Trajectory.from_callable(lambda t: jnp.zeros(3), 3, params={"A": 1.0})  # fn takes no p


@pytest.mark.parametrize("text, coordinate, quantity, time", [
    ("log(t-1)", 2, "position", "t = 0 s"), ("sqrt(-1-t)", 2, "position", "t = 0 s"),
    ("1/(t-1)", 2, "position", "t = 1 s"), ("sqrt(t)", 2, "velocity", "t = 0 s"),
    ("abs(t - 1)**1.5", 2, "acceleration", "t = 1 s")])
def test_check_finite_names_coordinate_and_first_time(text, coordinate, quantity, time):
    tr = Trajectory.from_expressions(["2*sin(3*t + 1)", text])
    with pytest.raises(ExpressionError) as info:
        tr.check_finite(0.0, 2.0)
    message = str(info.value)
    assert message.startswith("desired: coordinate 2 ")
    assert f"({text!r}) has a non-finite {quantity}" in message and time in message
    paper_trajectory().check_finite(0.0, 20.0)


# --- property test: random whitelisted expressions against a NumPy reference evaluator ---

PREC = {"+": 1, "-": 1, "*": 2, "/": 2, "neg": 3, "pos": 3, "**": 4}
ATOM = 5
NP_FUNCTIONS = {  # name: (function, derivative from (x, value))
    "sin": (np.sin, lambda x, v: np.cos(x)), "cos": (np.cos, lambda x, v: np.sin(x)),
    "tan": (np.tan, lambda x, v: 1 + v * v), "exp": (np.exp, lambda x, v: v),
    "log": (np.log, lambda x, v: 1 / x), "sqrt": (np.sqrt, lambda x, v: 0.5 / v),
    "abs": (np.abs, lambda x, v: 1.0)}

leaves = st.one_of(st.sampled_from([("t",), ("A",), ("pi",)]),
                   st.sampled_from([0, 1, 2, 3, 0.5, 2.5, 10]).map(lambda c: ("num", c)))
trees = st.recursive(leaves, lambda kids: st.one_of(
    st.tuples(st.sampled_from(["+", "-", "*", "/", "**"]), kids, kids),
    st.tuples(st.sampled_from(["neg", "pos"]), kids),
    st.tuples(st.just("call"), st.sampled_from(sorted(NP_FUNCTIONS)), kids)), max_leaves=8)


def render(node):
    """Text with the fewest parentheses Python's precedence needs, and its precedence."""
    kind = node[0]
    if kind == "num":
        return repr(node[1]), ATOM
    if kind == "call":
        return f"{node[1]}({render(node[2])[0]})", ATOM
    if kind in ("neg", "pos"):
        text, prec = render(node[1])
        return ("-" if kind == "neg" else "+") + (f"({text})" if prec < 3 else text), 3
    if len(node) == 1:
        return kind, ATOM
    (left, lp), (right, rp) = render(node[1]), render(node[2])
    # ** is right-associative and binds tighter than a unary minus on its left only.
    need_left, need_right = (ATOM, 3) if kind == "**" else (PREC[kind], PREC[kind] + 1)
    left = f"({left})" if lp < need_left else left
    right = f"({right})" if rp < need_right else right
    return f"{left} {kind} {right}", PREC[kind]


def result(value, terms):
    """(value, bound): each input's error times |d value / d input|, plus rounding. The bound
    is inf where rounding can decide the outcome (overflow, underflow, a sign, a domain)."""
    if any(e == math.inf for _, e in terms):
        return value, math.inf
    if np.isnan(value):
        return value, 0.0
    if value != 0 and not 1e-300 < abs(value) < 1e300:
        return value, math.inf
    bound = sum(abs(d) * e for d, e in terms if e > 0) + U * abs(value)
    return value, (math.inf if np.isnan(bound) else bound)


def reference(node, t, a):
    """NumPy evaluation of a tree with a first-order bound on its rounding error."""
    kind = node[0]
    if kind in ("t", "A", "pi", "num"):
        return np.float64({"t": t, "A": a, "pi": np.pi}.get(kind, node[-1])), 0.0
    if kind in ("neg", "pos"):
        value, e = reference(node[1], t, a)
        return (-value if kind == "neg" else value), e
    if kind == "call":
        f, df = NP_FUNCTIONS[node[1]]
        x, e = reference(node[2], t, a)
        if node[1] in ("log", "sqrt") and 0 < e and abs(x) <= e:
            return f(x), math.inf
        value = f(x)
        return result(value, [(df(x, value), e + U * abs(x))])
    (x, ex), (y, ey) = reference(node[1], t, a), reference(node[2], t, a)
    if kind in ("+", "-"):
        return result(x + y if kind == "+" else x - y, [(1, ex), (1, ey)])
    if kind == "*":
        return result(x * y, [(y, ex), (x, ey)])
    if kind == "/":
        if 0 < ey and abs(y) <= ey:
            return x / y, math.inf
        return result(x / y, [(1 / y, ex), (x / y / y, ey)])
    if (0 < ex and abs(x) <= ex) or (x < 0 and ey > 0):
        return np.power(x, y), math.inf
    value = np.power(x, y)
    return result(value, [(y * np.power(x, y - 1), ex + U * abs(x)),
                          (value * np.log(x), ey + U * abs(y))])


@settings(max_examples=300, deadline=None)
@given(tree=trees, t=st.floats(-3, 3, allow_subnormal=False),
       a=st.floats(-2, 2, allow_subnormal=False))
def test_random_expressions_match_numpy_reference(tree, t, a):
    text = render(tree)[0]
    got = float(parse_expression(text, params=["A"])(t, jnp.array([a])))
    with np.errstate(all="ignore"):
        want, bound = reference(tree, np.float64(t), np.float64(a))
    if bound == math.inf:
        return  # too ill-conditioned to compare
    if np.isnan(want):
        assert np.isnan(got), (text, t, a, got)
    else:
        assert abs(got - want) <= bound, (text, t, a, got, want, bound)
