"""The desired end-effector trajectory x_d(t) in task space, with x_d' and x_d'' by autodiff.

Users write one expression in ``t`` (seconds) per task coordinate (metres), e.g. the paper's
``["2*sin(3*t + 1)", "cos(2*t + 6)"]``. The grammar is a strict whitelist, checked by walking
the tree that :func:`ast.parse` returns; user text is never evaluated or compiled:

- numbers: int and float literals (not bool, complex or strings), and ``pi``;
- the time ``t`` and the names of user parameters (``params``, e.g. an amplitude ``A``);
- binary ``+ - * / **`` (``**`` is right-associative), unary ``-`` and ``+``, parentheses;
- ``sin cos tan exp log sqrt abs`` called with exactly one positional argument.

Anything else (attributes, other names or functions, comparisons, indexing, ``//``, ``%``,
keyword arguments, empty text, more than 1000 characters, nesting deeper than 100) raises
:class:`~armsync.errors.ExpressionError` naming the field, the offending piece and its column.
The tree is translated into nested closures over ``jnp`` functions, so an expression is
traceable, jit-able, vmap-able and differentiable in ``t`` and in its parameters.
"""


import ast
import dataclasses
import keyword
import math
from collections.abc import Callable, Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from armsync.errors import ExpressionError

MAX_LENGTH = 1000
MAX_DEPTH = 100
FUNCTIONS = {"sin": jnp.sin, "cos": jnp.cos, "tan": jnp.tan, "exp": jnp.exp,
             "log": jnp.log, "sqrt": jnp.sqrt, "abs": jnp.abs}
RESERVED = ("t", "pi", *FUNCTIONS)
_BINARY = {ast.Add: jnp.add, ast.Sub: jnp.subtract, ast.Mult: jnp.multiply,
           ast.Div: jnp.divide, ast.Pow: jnp.power}
_UNARY = {ast.USub: jnp.negative, ast.UAdd: jnp.positive}
_OP_TEXT = {ast.FloorDiv: "//", ast.Mod: "%", ast.MatMult: "@", ast.LShift: "<<",
            ast.RShift: ">>", ast.BitOr: "|", ast.BitXor: "^", ast.BitAnd: "&",
            ast.Not: "not", ast.Invert: "~"}
_WHAT = {ast.Attribute: "attribute access", ast.Compare: "comparison", ast.BoolOp: "logic",
         ast.IfExp: "conditional", ast.Lambda: "lambda", ast.Subscript: "indexing",
         ast.NamedExpr: "assignment"}
# Exact repeated multiplication for small integer exponents keeps (-2)**3 real and every
# derivative of t**2 finite at t = 0 (pow's derivative rule gives 0 * inf there).
_MAX_INTEGER_POWER = 1024


@dataclasses.dataclass(frozen=True)
class Expression:
    """A parsed scalar expression: ``expr(t, params) -> float64 array of t's shape``.

    ``t`` in seconds; ``params`` has shape ``(len(param_names),)``, in that order. Equal
    texts with equal parameter names compare and hash equal, so jit caches are shared.
    """

    text: str
    param_names: tuple[str, ...]
    _fn: Callable = dataclasses.field(compare=False, repr=False)

    def __call__(self, t, params=()):
        t = jnp.asarray(t, dtype=jnp.float64)
        params = jnp.asarray(params, dtype=jnp.float64)
        if params.shape != (len(self.param_names),):
            raise ValueError(f"{self.text!r} takes params of shape ({len(self.param_names)},) "
                             f"for {self.param_names}, got shape {params.shape}.")
        value = jnp.asarray(self._fn(t, params), dtype=jnp.float64)
        return jnp.broadcast_to(value, t.shape)


def _check_param_names(params, field: str) -> tuple[str, ...]:
    if isinstance(params, str):
        raise ExpressionError(f"{field}: params must be a sequence of names, got the string "
                              f"{params!r}.")
    names = tuple(params)
    for name in names:
        if not (isinstance(name, str) and name.isascii() and name.isidentifier()):
            raise ExpressionError(f"{field}: parameter name {name!r} is not an identifier.")
        if name in RESERVED or keyword.iskeyword(name):
            raise ExpressionError(f"{field}: parameter name {name!r} is reserved (reserved are "
                                  f"{', '.join(RESERVED)} and Python keywords).")
    if len(set(names)) != len(names):
        raise ExpressionError(f"{field}: parameter names {names} are not distinct.")
    return names


# Characters ast.parse would skip silently, and why each is refused.
IGNORED_BY_PARSER = {"#": "a comment: the text after it would be ignored",
                     "\\": "a line continuation"}


def _reject(field: str, piece: str, at: str, why: str, allowed: str):
    why = f" ({why})" if why else ""
    raise ExpressionError(f"{field}: {piece!r} at {at} is not allowed{why}; {allowed}.")


def _at(lineno: int, col: int) -> str:
    """1-based position from a 1-based line and 0-based column."""
    return f"column {col + 1}" if lineno == 1 else f"line {lineno}, column {col + 1}"


class _Translator:
    """Walks one parsed expression, checking the whitelist and building closures."""

    def __init__(self, text: str, field: str, params: tuple[str, ...]):
        self.field = field
        self.index = {name: i for i, name in enumerate(params)}
        self.allowed = ("expressions may use numbers, + - * / **, "
                        f"{' '.join(FUNCTIONS)}, pi, t")
        if params:
            self.allowed += f", and the parameters {' '.join(params)}"
        # ast rejects leading whitespace as an indent; parse without it, report columns with it.
        self.body = text.lstrip()
        skipped = text[: len(text) - len(self.body)]
        self.line_shift = skipped.count("\n")
        self.col_shift = len(skipped) - (skipped.rfind("\n") + 1)

    def where(self, lineno: int, col: int) -> str:
        """Position in the user's text from ast's line and 0-based column in ``body``."""
        return _at(lineno + self.line_shift, col + self.col_shift if lineno == 1 else col)

    def reject(self, piece: str, lineno: int, col: int, why: str = ""):
        _reject(self.field, piece, self.where(lineno, col), why, self.allowed)

    def reject_node(self, node: ast.AST, why: str = ""):
        self.reject(ast.get_source_segment(self.body, node), node.lineno, node.col_offset, why)

    def reject_operator(self, node: ast.AST, after: ast.AST | None):
        symbol = _OP_TEXT.get(type(node.op), type(node.op).__name__)
        lineno, col = node.lineno, node.col_offset
        if after is not None:  # ast gives no operator position: find it after the left operand
            lines = self.body.splitlines(keepends=True)
            start = sum(map(len, lines[: after.end_lineno - 1])) + after.end_col_offset
            at = self.body.find(symbol, start)
            lineno, col = self.body.count("\n", 0, at) + 1, at - (self.body.rfind("\n", 0, at) + 1)
        self.reject(symbol, lineno, col, "use ** for powers" if symbol == "^" else "")

    def translate(self, node: ast.AST, depth: int) -> Callable:
        if depth > MAX_DEPTH:
            raise ExpressionError(f"{self.field}: the expression nests deeper than {MAX_DEPTH} "
                                  f"levels at {self.where(node.lineno, node.col_offset)}.")
        if isinstance(node, ast.Constant):
            value = node.value
            if type(value) not in (int, float):
                what = "a boolean" if isinstance(value, bool) else f"a {type(value).__name__}"
                self.reject_node(node, f"{what}, not a real number")
            try:
                value = float(value)
            except OverflowError:
                value = math.inf
            if not math.isfinite(value):
                self.reject_node(node, "not a finite float64 number")
            return lambda t, p: value
        if isinstance(node, ast.Name):
            if node.id == "t":
                return lambda t, p: t
            if node.id == "pi":
                return lambda t, p: math.pi
            if node.id in self.index:
                i = self.index[node.id]
                return lambda t, p: p[i]
            self.reject_node(node, "a function must be called" if node.id in FUNCTIONS
                             else "unknown name")
        if isinstance(node, ast.UnaryOp):
            if type(node.op) not in _UNARY:
                self.reject_operator(node, None)
            f, a = _UNARY[type(node.op)], self.translate(node.operand, depth + 1)
            return lambda t, p: f(a(t, p))
        if isinstance(node, ast.BinOp):
            if type(node.op) not in _BINARY:
                self.reject_operator(node, node.left)
            f = _BINARY[type(node.op)]
            a, b = self.translate(node.left, depth + 1), self.translate(node.right, depth + 1)
            n = _integer_literal(node.right) if f is jnp.power else None
            if n is not None:
                return lambda t, p: lax.integer_pow(jnp.asarray(a(t, p), jnp.float64), n)
            return lambda t, p: f(a(t, p), b(t, p))
        if isinstance(node, ast.Call):
            if not (isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS):
                self.reject_node(node.func, "not one of the functions")
            if node.keywords:
                self.reject_node(node, "keyword arguments")
            if len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
                self.reject_node(node, "a function takes exactly one argument")
            f, a = FUNCTIONS[node.func.id], self.translate(node.args[0], depth + 1)
            return lambda t, p: f(a(t, p))
        self.reject_node(node, _WHAT.get(type(node), ""))


def _integer_literal(node: ast.AST) -> int | None:
    """The value of a literal integer exponent such as ``2``, ``-3`` or ``2.0``, else None."""
    sign = 1
    while isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        sign = -sign if isinstance(node.op, ast.USub) else sign
        node = node.operand
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        value = node.value
        if float(value).is_integer() and abs(value) <= _MAX_INTEGER_POWER:
            return sign * int(value)
    return None


def parse_expression(text: str, *, field: str = "expression",
                     params: Sequence[str] = ()) -> Expression:
    """Parse ``text`` under the module's whitelist into a JAX-traceable :class:`Expression`.

    ``field`` names the input in error messages (e.g. ``"desired.x[1]"``); ``params`` are the
    names of scalar parameters the text may use. Raises :class:`ExpressionError`.
    """
    names = _check_param_names(params, field)
    if not isinstance(text, str):
        raise ExpressionError(f"{field}: must be a string such as '2*sin(3*t + 1)', got "
                              f"{type(text).__name__} {text!r}.")
    translator = _Translator(text, field, names)
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"{field}: the expression is {len(text)} characters long; the "
                              f"limit is {MAX_LENGTH}.")
    if not text.strip():
        raise ExpressionError(f"{field}: the expression is empty; {translator.allowed}.")
    for i, char in enumerate(text):
        at = _at(text.count("\n", 0, i) + 1, i - (text.rfind("\n", 0, i) + 1))
        if not (" " <= char <= "~" or char in "\t\n\r"):
            _reject(field, char, at, "only printable ASCII characters", translator.allowed)
        # Python's parser would drop a comment and join lines at a backslash without a word:
        # every character of the text must count.
        if char in IGNORED_BY_PARSER:
            _reject(field, char, at, IGNORED_BY_PARSER[char], translator.allowed)
    try:
        tree = ast.parse(translator.body, mode="eval")
    except SyntaxError as error:
        at = ("the end" if not error.offset or error.offset < 1
              else translator.where(error.lineno, error.offset - 1))
        raise ExpressionError(f"{field}: {text!r} is not a valid expression ({error.msg} at "
                              f"{at}); {translator.allowed}.") from None
    except (RecursionError, MemoryError):
        raise ExpressionError(f"{field}: the expression nests too deeply.") from None
    return Expression(text, names, translator.translate(tree.body, 1))


@dataclasses.dataclass(frozen=True)
class _Stacked:
    """``fn(t, params) -> (dim,)`` from one :class:`Expression` per coordinate."""

    expressions: tuple[Expression, ...]

    def __call__(self, t, params):
        return jnp.stack([expression(t, params) for expression in self.expressions])


@dataclasses.dataclass(frozen=True)
class _Wrapped:
    """``fn(t, params)`` from a user callable that may not take params."""

    fn: Callable
    takes_params: bool

    def __call__(self, t, params):
        return self.fn(t, params) if self.takes_params else self.fn(t)


def _param_values(params: Mapping[str, float] | None, field: str):
    params = {} if params is None else dict(params)
    names = _check_param_names(params, field)
    for name, value in params.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                             np.integer)) \
                or not math.isfinite(value):
            raise ExpressionError(f"{field}: parameter {name} = {value!r} is not a finite "
                                  "real number.")
    return names, jnp.asarray([float(v) for v in params.values()], dtype=jnp.float64)


class Trajectory(eqx.Module):
    """Desired task-space trajectory ``x_d(t)``: metres, with ``t`` in seconds.

    ``fn(t, params) -> (dim,)`` is static; ``params`` (float64, shape ``(n_params,)``) is a
    pytree leaf, so a batch of runs may vary it. Build with :meth:`from_expressions` or
    :meth:`from_callable`; ``expressions`` holds the texts, or None for a callable.
    """

    fn: Callable = eqx.field(static=True)
    params: jax.Array
    param_names: tuple[str, ...] = eqx.field(static=True)
    dim: int = eqx.field(static=True)
    expressions: tuple[str, ...] | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if jnp.shape(self.params) != (len(self.param_names),):
            raise ExpressionError(f"desired: params has shape {jnp.shape(self.params)}, "
                                  f"expected ({len(self.param_names)},) for {self.param_names}.")

    @classmethod
    def from_expressions(cls, exprs: Sequence[str], *, params: Mapping[str, float] | None = None,
                         field: str = "desired.x") -> "Trajectory":
        """One expression per coordinate; coordinate k is reported as ``f"{field}[{k}]"``,
        k from 1. ``params`` maps parameter names to their values."""
        if isinstance(exprs, str) or not isinstance(exprs, Sequence) or not exprs:
            raise ExpressionError(f"{field}: expected a non-empty list of expressions, one per "
                                  f"task coordinate, got {exprs!r}.")
        names, values = _param_values(params, field)
        parsed = tuple(parse_expression(text, field=f"{field}[{k}]", params=names)
                       for k, text in enumerate(exprs, start=1))
        return cls(_Stacked(parsed), values, names, len(parsed), tuple(exprs))

    @classmethod
    def from_callable(cls, fn: Callable, dim: int, *,
                      params: Mapping[str, float] | None = None) -> "Trajectory":
        """Any JAX-traceable ``fn(t) -> (dim,)``, or ``fn(t, params) -> (dim,)`` when
        ``params`` is given, with ``params`` a float64 array in the mapping's order."""
        if isinstance(dim, bool) or not isinstance(dim, int) or dim < 1:
            raise ExpressionError(f"desired: dim must be a positive int, got {dim!r}.")
        names, values = _param_values(params, "desired.params")
        wrapped = _Wrapped(fn, params is not None)
        try:
            shape = jax.eval_shape(wrapped, jnp.float64(0.0), values).shape
        except Exception as error:
            raise ExpressionError(f"desired: the callable fails on a scalar t: {error}") from error
        if shape != (dim,):
            raise ExpressionError(f"desired: the callable returns shape {shape} for a scalar t, "
                                  f"expected ({dim},).")
        return cls(wrapped, values, names, dim, None)

    def position(self, t) -> jax.Array:
        """``x_d(t)``, shape ``(dim,)``, metres, for a scalar ``t`` in seconds."""
        t = jnp.asarray(t, dtype=jnp.float64)
        return jnp.asarray(self.fn(t, self.params), dtype=jnp.float64)

    def velocity(self, t) -> jax.Array:
        """``x_d'(t)``, shape ``(dim,)``, m/s."""
        t = jnp.asarray(t, dtype=jnp.float64)
        return jax.jvp(self.position, (t,), (jnp.ones_like(t),))[1]

    def acceleration(self, t) -> jax.Array:
        """``x_d''(t)``, shape ``(dim,)``, m/s^2."""
        t = jnp.asarray(t, dtype=jnp.float64)
        return jax.jvp(self.velocity, (t,), (jnp.ones_like(t),))[1]

    def evaluate(self, t) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``(x_d, x_d', x_d'')`` at scalar ``t``, each ``(dim,)``, by one nested jvp."""
        t = jnp.asarray(t, dtype=jnp.float64)
        one = jnp.ones_like(t)

        def position_and_velocity(s):
            return jax.jvp(self.position, (s,), (one,))

        (x, dx), (_, ddx) = jax.jvp(position_and_velocity, (t,), (one,))
        return x, dx, ddx

    def check_finite(self, t0: float, t1: float, *, n: int = 201, field: str = "desired"):
        """Raise :class:`ExpressionError` at the first of ``n`` evenly spaced times in
        ``[t0, t1]`` (seconds) where a coordinate of ``x_d``, ``x_d'`` or ``x_d''`` is not
        finite. A grid can miss an isolated singularity between its points."""
        if not (math.isfinite(t0) and math.isfinite(t1) and t0 <= t1):
            raise ValueError(f"{field}: need finite t0 <= t1, got t0={t0!r}, t1={t1!r}.")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"{field}: n must be a positive int, got {n!r}.")
        ts = np.linspace(t0, t1, n)
        values = np.stack(jax.device_get(jax.vmap(self.evaluate)(jnp.asarray(ts))))
        bad = ~np.isfinite(values)  # (quantity, time, coordinate)
        if not bad.any():
            return
        i = int(np.argmax(bad.any(axis=(0, 2))))
        quantity, k = map(int, np.argwhere(bad[:, i, :])[0])
        text = f" ({self.expressions[k]!r})" if self.expressions is not None else ""
        name = ("position", "velocity", "acceleration")[quantity]
        raise ExpressionError(f"{field}: coordinate {k + 1}{text} has a non-finite {name} "
                              f"({values[quantity, i, k]}) at t = {ts[i]:.6g} s; x_d and its "
                              f"first two derivatives must be finite on [{t0}, {t1}] s.")


def paper_trajectory() -> Trajectory:
    """The paper's ``x_d(t) = (2 sin(3t + 1), cos(2t + 6))`` metres."""
    return Trajectory.from_expressions(["2*sin(3*t + 1)", "cos(2*t + 6)"])
