"""The `System` abstraction: a mechanical system of chapter 7 as data plus kernels.

A system is defined by its symbolic input vector fields G(q) (and a drift f(q) where the
model has one), written once in sympy (`System.symbolic`). Everything else derives from
that single source of truth:

* the analysis toolkit (Lie brackets, filtrations, ...) reads `symbolic()` directly;
* the reference numeric kernels `G_reference`, `f_reference`, `A_reference` are lambdified
  from it (slow, exact);
* a subclass may override `G`, `f`, `A` with hand-written batched numpy kernels for speed,
  and `tests/systems/test_systems.py` checks every such kernel against the reference.

All numeric kernels are batched: `q` has shape `(..., n)`, `u` has shape `(..., m)`, and
`G(q)` returns `(..., n, m)`. The single env, the vector env and the leaderboard all call
the same kernels with different leading shapes (principle 3 of DEVELOPERS.md).

Kinematic model (7.10) / (7.21):  qdot = G(q) u   (driftless), or
with drift (7.24):                qdot = f(q) + G(q) u.
Pfaffian constraints (7.2):       A(q)^T qdot = 0, with A(q)^T G(q) = 0.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Callable, ClassVar, Sequence

import numpy as np
import sympy as sp

from nonholonomic_envs.integrators import rk4_step
from nonholonomic_envs.kernels.binding import touched
from nonholonomic_envs.kernels.codegen import Wrap
from nonholonomic_envs.pickling import Rebuildable

__all__ = ["Params", "param", "SymbolicModel", "System", "wrap_angle", "check_positive", "check_range", "is_real",
           "real_array"]


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles to [-pi, pi): (a + pi) mod 2 pi - pi.

    The remainder is taken only where a + pi is outside [0, 2 pi), where it is the identity
    (fmod(x, y) = x exactly for 0 <= x < y): bitwise the same result, without the slow
    floating-point remainder on the angles that are already in range (most of them).
    """
    x = np.asarray(a) + np.pi
    if x.ndim == 0:
        return x % (2.0 * np.pi) - np.pi
    out = (x < 0.0) | (x >= 2.0 * np.pi)
    if out.any():
        x[out] = np.remainder(x[out], 2.0 * np.pi)
    x -= np.pi
    return x


def is_real(value: Any) -> bool:
    """A real number: int, float, a numpy integer/floating scalar or 0-d array. Not a bool,
    a string or a complex number, which float() would coerce (float(True) = 1.0,
    float("1.0") = 1.0) and which are wrong types for a numeric parameter."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, np.ndarray):
        return value.ndim == 0 and value.dtype.kind in "iuf"
    return isinstance(value, numbers.Real)


def real_array(value: Any) -> np.ndarray:
    """`value` (a number or a nested sequence of numbers) as a float array; ValueError if any
    entry is not a real number (bools, strings, complex, None and other objects are
    refused, not coerced: np.asarray(["1", True], dtype=float) would give [1.0, 1.0])."""
    raw = value if isinstance(value, np.ndarray) else np.asarray(value)
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"not real numbers: dtype {raw.dtype}")
    if raw.dtype.kind in "iu" or not isinstance(value, np.ndarray):
        # a python sequence mixing bools and floats has a float dtype: look at the entries
        if isinstance(value, (list, tuple)) and any(isinstance(v, (bool, np.bool_)) for v in np.ravel(np.asarray(value, dtype=object))):
            raise ValueError("not real numbers: a bool entry")
    return raw.astype(float, copy=False)


def check_positive(name: str, value: Any) -> None:
    """Raise ValueError naming `name` unless `value` is a finite number > 0."""
    try:
        ok = is_real(value) and math.isfinite(float(value)) and float(value) > 0.0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def check_range(name: str, value: Any, low: float, high: float, *, closed: tuple[bool, bool] = (True, True)) -> None:
    """Raise ValueError naming `name` unless low (<=|<) value (<=|<) high."""
    try:
        v = float(value) if is_real(value) else float("nan")
        ok = math.isfinite(v)
    except (TypeError, ValueError):
        ok = False
        v = float("nan")
    lo_ok = v >= low if closed[0] else v > low
    hi_ok = v <= high if closed[1] else v < high
    if not (ok and lo_ok and hi_ok):
        lb = "[" if closed[0] else "("
        rb = "]" if closed[1] else ")"
        raise ValueError(f"{name} must be in {lb}{low:g}, {high:g}{rb}, got {value!r}")


def param(default: Any, low: float | None = None, high: float | None = None, *, closed: tuple[bool, bool] = (True, True),
          doc: str = "", sequence: bool = False) -> Any:
    """A dataclass field of a `Params` class with its allowed range as metadata.

    `Params.validate` checks every field declared this way (scalars, or each element of a
    tuple), and the reliability tests read the same ranges to sample valid parameters and to
    sweep invalid ones, so the documented range, the check and the tests cannot drift apart.
    A field with a scalar default refuses a sequence unless `sequence=True` (one number or
    one per element, e.g. the trailer lengths).
    """
    meta = {"low": low, "high": high, "closed": closed, "doc": doc, "sequence": sequence}
    if isinstance(default, (list, tuple)):
        return dataclasses.field(default_factory=lambda: tuple(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclass(frozen=True)
class Params:
    """Base class of the frozen physical-parameter dataclasses (gymnax style).

    Subclasses add fields, preferably with `param(default, low, high)` so that the range is
    data; `validate()` checks those ranges and subclasses extend it (calling super) for
    cross-field conditions, raising `ValueError` naming the offending field. Parameters are
    data: a sweep or a robustness suite builds a mismatched model with
    `dataclasses.replace(params, l=1.1)`.
    """

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every ranged field; raise ValueError naming the field and its allowed range."""
        for f in dataclasses.fields(self):
            if f.metadata.get("low") is None and f.metadata.get("high") is None:
                continue
            low = -math.inf if f.metadata["low"] is None else f.metadata["low"]
            high = math.inf if f.metadata["high"] is None else f.metadata["high"]
            closed = (f.metadata["closed"][0] and math.isfinite(low), f.metadata["closed"][1] and math.isfinite(high))
            value = getattr(self, f.name)
            is_seq = isinstance(value, (list, tuple, np.ndarray))
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            if is_seq and is_real(default) and not f.metadata.get("sequence"):  # a scalar field
                raise ValueError(f"{f.name} must be a number, not a sequence, got {value!r}")
            # an integer default declares an integer field (a size such as n_bodies)
            integer = isinstance(f.default, (int, np.integer)) and not isinstance(f.default, bool)
            for i, v in enumerate(value if is_seq else (value,)):
                name = f"{f.name}[{i}]" if is_seq else f.name
                if integer and (isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer))):
                    lb, rb = ("[" if closed[0] else "("), ("]" if closed[1] else ")")
                    raise ValueError(f"{name} must be an integer in {lb}{low:g}, {high:g}{rb}, got {v!r}")
                check_range(name, v, low, high, closed=closed)

    @classmethod
    def ranges(cls) -> dict[str, tuple[float, float, tuple[bool, bool]]]:
        """{field: (low, high, closed)} for every ranged field."""
        out = {}
        for f in dataclasses.fields(cls):
            if f.metadata.get("low") is not None or f.metadata.get("high") is not None:
                low = -math.inf if f.metadata["low"] is None else f.metadata["low"]
                high = math.inf if f.metadata["high"] is None else f.metadata["high"]
                out[f.name] = (low, high, f.metadata["closed"])
        return out

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes: Any) -> "Params":
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class SymbolicModel:
    """The symbolic kinematic model: qdot = f(q) + G(q) u, A(q)^T qdot = 0 (sympy)."""

    q: tuple[sp.Symbol, ...]
    G: sp.Matrix  # n x m input vector fields g_1..g_m as columns
    A: sp.Matrix | None = None  # n x k Pfaffian constraint matrix (None if k = 0)
    f: sp.Matrix | None = None  # n x 1 drift, None for driftless systems

    @property
    def n(self) -> int:
        return len(self.q)

    @property
    def m(self) -> int:
        return self.G.shape[1]

    def vector_fields(self) -> list[sp.Matrix]:
        """The columns g_1, ..., g_m of G."""
        return [self.G[:, j] for j in range(self.m)]


def batched_lambdify(expr: sp.Matrix, q: Sequence[sp.Symbol]) -> Callable[[np.ndarray], np.ndarray]:
    """Lambdify a sympy matrix into a function of batched `q` (..., n) -> (..., r, c).

    Each entry is compiled separately and broadcast, so constant entries (0, 1, ...) do not
    break batching. Slow but exact: this is the reference the fast kernels are tested with.
    """
    rows, cols = expr.shape
    fns = [[sp.lambdify([tuple(q)], expr[i, j], modules="numpy") for j in range(cols)] for i in range(rows)]

    def evaluate(qv: np.ndarray) -> np.ndarray:
        qv = np.asarray(qv, dtype=float)
        batch = qv.shape[:-1]
        comps = tuple(qv[..., k] for k in range(qv.shape[-1]))
        out = np.empty(batch + (rows, cols))
        for i in range(rows):
            for j in range(cols):
                out[..., i, j] = np.broadcast_to(fns[i][j](comps), batch)
        return out

    return evaluate


class System(Rebuildable, ABC):
    """A kinematic (first-order) model of a nonholonomic mechanical system.

    Class attributes set by subclasses:
      name: short identifier.
      Params: the frozen parameter dataclass.
    Instance attributes:
      params: the validated parameters.
    Properties: n (configuration dimension), m (inputs), state_names, input_names,
    angle_mask (which coordinates of q are angles, wrapped to [-pi, pi)).
    """

    name: ClassVar[str] = "system"
    Params: ClassVar[type[Params]] = Params
    #: Substeps of RK4 per `step` call (systems with exact flows ignore it).
    substeps: int = 4

    def __setattr__(self, name: str, value: Any) -> None:
        # rebinding an attribute may change what a compiled step was built from (`kernels.binding`)
        object.__setattr__(self, name, value)
        touched()

    def __init__(self, params: Params | None = None, **kwargs: Any) -> None:
        if params is not None and kwargs:
            raise ValueError("pass either a Params instance or keyword parameters, not both")
        if params is None:
            unknown = set(kwargs) - set(self.Params.field_names())
            if unknown:
                raise ValueError(
                    f"unknown parameter(s) {sorted(unknown)} for {type(self).__name__}; "
                    f"allowed: {list(self.Params.field_names())}"
                )
            params = self.Params(**kwargs)
        elif not isinstance(params, self.Params):
            raise ValueError(f"params must be a {self.Params.__name__}, got {type(params).__name__}")
        self.params = params

    # ----- plant interface ------------------------------------------------------------
    # The env core integrates a *plant*: for the kinematic model (order 1) the plant is the
    # System itself and its state x is the configuration q; `systems.second_order` wraps a
    # System into the second-order model (7.43) or a reduced dynamic model (7.39)-(7.42),
    # whose state is x = (q, v). The env core only uses the members below plus
    # `step`, `n` (= dim x), `m`, `input_names`, `singular` and `singular_reason`.
    #: 1: kinematic model (x = q, inputs are velocities); 2: x = (q, v), see `SecondOrder`.
    order: ClassVar[int] = 1
    #: The env keyword that bounds this plant's inputs ("u_max", "a_max" or "tau_max").
    action_bound_name: ClassVar[str] = "u_max"

    @property
    def system(self) -> "System":
        """The kinematic system whose configuration q the task sees (order 1: self)."""
        return self

    @property
    def state_dim(self) -> int:
        """Dimension of the plant state x (order 1: n)."""
        return self.n

    def configuration(self, x: np.ndarray) -> np.ndarray:
        """The configuration q of a plant state x, (..., state_dim) -> (..., system.n)."""
        return np.asarray(x, dtype=float)

    # ----- description -------------------------------------------------------------
    @property
    @abstractmethod
    def state_names(self) -> tuple[str, ...]:
        """Names of the generalized coordinates q_1..q_n, in the chapter's order."""

    @property
    @abstractmethod
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs u_1..u_m."""

    @property
    @abstractmethod
    def angle_mask(self) -> tuple[bool, ...]:
        """True for each coordinate of q that is an angle (wrapped to [-pi, pi))."""

    @property
    def n(self) -> int:
        return len(self.state_names)

    @property
    def m(self) -> int:
        return len(self.input_names)

    @property
    def has_drift(self) -> bool:
        return self.symbolic().f is not None

    # ----- single source of truth --------------------------------------------------
    @abstractmethod
    def _build_symbolic(self) -> SymbolicModel:
        """Build the sympy model; parameters enter through `param_symbol`."""

    def symbolic(self) -> SymbolicModel:
        """The symbolic model with this instance's parameter values substituted (cached per instance)."""
        cached = self.__dict__.get("_symbolic_cache")
        if cached is None:
            cached = self._build_symbolic()
            self.__dict__["_symbolic_cache"] = cached
        return cached

    # ----- the compiled kernel's view of the model (nonholonomic_envs.kernels) --------------
    def param_symbol(self, name: str, value: float | None = None) -> sp.Expr:
        """The parameter `name` as `_build_symbolic` and the kernel expressions use it.

        For the analysis (`symbolic()`) it is the parameter's value as an exact decimal
        rational, so the model prints as in the chapter; while the compiled kernel is derived
        (`kernels.model.kernel_model`) it is a symbol, and the kernel takes the values as data,
        so one compiled kernel serves every parameter value. `value` overrides the field's
        value (for parameters derived from a field, e.g. one trailer's length)."""
        v = float(getattr(self.params, name) if value is None else value)
        symbols = self.__dict__.get("_kernel_param_symbols")
        if symbols is None:
            return sp.Rational(str(v))
        sym = symbols.get(name)
        if sym is None:
            sym = symbols[name] = (sp.Symbol(f"param_{name}", real=True), v)
        return sym[0]

    #: True for a model whose expressions keep parameter values as numbers (a reduction computed
    #: with them): the compiled kernel then takes every number of its flow as data
    #: (`kernels.model._lift_numbers`), so parameter sets of one structure share a compilation.
    #: Lifting reorders sympy's sums (their terms are sorted by the new symbols), so the
    #: results can change in the last bit; the systems with parameter symbols do not use it.
    kernel_numbers_as_data: ClassVar[bool] = False

    def kernel_symbolic(self) -> SymbolicModel:
        """The model the compiled kernel integrates, built while `param_symbol` hands out
        symbols (`kernels.model.kernel_model`): `_build_symbolic` itself here."""
        return self._build_symbolic()

    def kernel_structure(self) -> tuple[Any, ...]:
        """What, besides parameter values, changes this system's kernel (e.g. the drive, the
        number of trailers): two systems with equal structure share one compiled kernel."""
        return (type(self).__module__, type(self).__qualname__, self.n, self.m)

    def flow_expr(self, q: Sequence[sp.Symbol], u: Sequence[sp.Symbol], dt: sp.Symbol) -> list[sp.Expr] | None:
        """The exact zero-order-hold flow over dt as expressions (unwrapped), or None: the
        kernel then integrates f(q) + G(q) u with RK4 in `substeps` substeps, like `flow`."""
        return None

    def steering_stop(self) -> tuple[int, int, str] | None:
        """(coordinate, input, parameter) of a coordinate driven by one input alone up to a stop
        |q_k| <= parameter (the steering angle of the car-like robots), or None."""
        return None

    def relative_expr(self, q: Sequence[sp.Symbol], goal: Sequence[sp.Symbol]) -> list[sp.Expr]:
        """`relative` as expressions (default q - goal with wrapped angles)."""
        return [Wrap(a - b) if is_angle else a - b for a, b, is_angle in zip(q, goal, self.angle_mask)]

    def singular_expr(self, q: Sequence[sp.Symbol]) -> sp.Basic | None:
        """`singular` as a sympy condition, or None (no singular set)."""
        return None

    @cached_property
    def _ref_G(self) -> Callable[[np.ndarray], np.ndarray]:
        sym = self.symbolic()
        return batched_lambdify(sym.G, sym.q)

    @cached_property
    def _ref_A(self) -> Callable[[np.ndarray], np.ndarray] | None:
        sym = self.symbolic()
        return None if sym.A is None else batched_lambdify(sym.A, sym.q)

    @cached_property
    def _ref_f(self) -> Callable[[np.ndarray], np.ndarray] | None:
        sym = self.symbolic()
        return None if sym.f is None else batched_lambdify(sym.f, sym.q)

    def G_reference(self, q: np.ndarray) -> np.ndarray:
        """G(q) evaluated from the symbolic model: (..., n) -> (..., n, m)."""
        return self._ref_G(q)

    def A_reference(self, q: np.ndarray) -> np.ndarray:
        """A(q) evaluated from the symbolic model: (..., n) -> (..., n, k)."""
        if self._ref_A is None:
            return np.zeros(np.shape(q)[:-1] + (self.n, 0))
        return self._ref_A(q)

    def f_reference(self, q: np.ndarray) -> np.ndarray:
        """Drift f(q) from the symbolic model: (..., n) -> (..., n)."""
        if self._ref_f is None:
            return np.zeros(np.shape(q))
        return self._ref_f(q)[..., 0]

    # ----- fast kernels (override in subclasses; tested against the reference) -------
    def G(self, q: np.ndarray) -> np.ndarray:
        """Input matrix G(q), shape (..., n, m)."""
        return self.G_reference(q)

    def A(self, q: np.ndarray) -> np.ndarray:
        """Pfaffian constraint matrix A(q), shape (..., n, k), with A^T G = 0 (7.2)."""
        return self.A_reference(q)

    def f(self, q: np.ndarray) -> np.ndarray:
        """Drift vector field f(q), shape (..., n); zero for driftless systems."""
        return self.f_reference(q)

    def qdot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Right-hand side f(q) + G(q) u of the kinematic model, shape (..., n)."""
        qd = np.einsum("...ij,...j->...i", self.G(q), u)
        if self.has_drift:
            qd = qd + self.f(q)
        return qd

    def constraint_residual(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """|A(q)^T qdot|_inf, shape (...,): how far a velocity is from admissible."""
        A = self.A(q)
        if A.shape[-1] == 0:
            return np.zeros(np.shape(q)[:-1])
        return np.max(np.abs(np.einsum("...ik,...i->...k", A, qdot)), axis=-1)

    # ----- integration ---------------------------------------------------------------
    def step(self, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Advance q over dt under the zero-order-hold input u; angles are wrapped.

        Default: classical RK4 with `self.substeps` substeps. Systems with an exact flow
        (unicycle, chained form) override `flow`.
        """
        return self.wrap(self.flow(q, u, dt))

    def flow(self, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Unwrapped solution at t = dt of qdot = f(q) + G(q) u with u constant."""
        return rk4_step(lambda x: self.qdot(x, u), np.asarray(q, dtype=float), dt, self.substeps)

    def wrap(self, q: np.ndarray) -> np.ndarray:
        """Wrap the angle coordinates of q to [-pi, pi)."""
        q = np.array(q, dtype=float, copy=True)
        mask = np.asarray(self.angle_mask, dtype=bool)
        if mask.any():
            q[..., mask] = wrap_angle(q[..., mask])
        return q

    # ----- goal-frame error ------------------------------------------------------------
    def relative(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Configuration error of q with respect to `goal`, shape (..., n).

        Default: q - goal with wrapped angles. Systems with a symmetry group (SE(2) for the
        wheeled robots) override it so that the error is expressed in the goal frame, i.e.
        the error is itself a configuration that is driven to the origin.
        """
        e = np.asarray(q, dtype=float) - np.asarray(goal, dtype=float)
        mask = np.asarray(self.angle_mask, dtype=bool)
        if mask.any():
            e[..., mask] = wrap_angle(e[..., mask])
        return e

    def compose(self, goal: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Inverse of `relative`: the configuration q with relative(q, goal) = e."""
        return self.wrap(np.asarray(goal, dtype=float) + np.asarray(e, dtype=float))

    # ----- chart validity ----------------------------------------------------------------
    def singular(self, q: np.ndarray) -> np.ndarray:
        """Boolean (...,): True where q is at or beyond a model singularity.

        The default model has none. Subclasses flag, e.g., the rear-wheel car at
        |phi| >= phi_max, or an N-trailer jackknife.
        """
        return np.zeros(np.shape(q)[:-1], dtype=bool)

    def singular_reason(self) -> str:
        """The `info` key set when `singular` fires (e.g. "jackknife")."""
        return "singular"

    def singular_condition(self) -> str:
        """The singular set in words, for error messages (e.g. "|phi| >= pi/2"); "" if none."""
        return ""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"
