r"""Dynamics of nonholonomic systems: the Lagrangian reduction of section 7.6, (7.39)-(7.42).

The constrained Euler-Lagrange equations (7.39) of a mechanical system with kinetic energy
T = 1/2 qdot^T B(q) qdot, potential U(q), k Pfaffian constraints A(q)^T qdot = 0 and
generalized forces S(q) tau read (7.40)-(7.41)

    B(q) qddot + n(q, qdot) = A(q) lambda + S(q) tau,      A(q)^T qdot = 0,
    n(q, qdot) = Bdot(q) qdot - 1/2 (d/dq (qdot^T B(q) qdot))^T + (dU/dq)^T.

With G(q) a basis of ker A^T(q) (A^T G = 0, as in (7.10)) every admissible velocity is
qdot = G(q) v; left-multiplying by G^T eliminates lambda and gives the reduced
state-space model of dimension n + m

    qdot = G(q) v
    vdot = M(q)^{-1} (G^T(q) S(q) tau - m(q, v))
    M(q)    = G^T B G  (> 0)
    m(q, v) = G^T B Gdot v + G^T n(q, G v),   Gdot v = sum_i v_i (dg_i/dq) G v,

and, when G^T S is square and invertible, the computed-torque feedback (7.42)

    tau = (G^T S)^{-1} (M(q) a + m(q, v))

turns it into the second-order kinematic model (7.43): qdot = G v, vdot = a.
(The chapter prints the reduced model as vdot = M^{-1} m + M^{-1} G^T S tau; the sign of
the m term is a typo, see docs/errata.md - (7.42) and the n-body model of 7.7 use -m.)

API
---
Build a `LagrangianModel` (sympy) and reduce it with a kinematic basis G(q)::

    import sympy as sp
    from nonholonomic_envs.systems.dynamics import LagrangianModel, reduce

    x, y, th = q = sp.symbols("x y theta", real=True)
    mass, J = 2.0, 0.5
    model = LagrangianModel(
        q=q,
        B=sp.diag(mass, mass, J),                       # inertia matrix B(q), n x n
        S=sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]]),   # S(q), n x p
        A=sp.Matrix([sp.sin(th), -sp.cos(th), 0]),      # A(q), n x k (None if k = 0)
        U=0,                                            # potential U(q)
    )
    G = sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]])   # basis of ker A^T
    red = reduce(model, G)          # ReducedModel: red.M, red.m, red.GtS, red.Gdot_v, red.n_qdot
    red.vdot                        # sympy (m x 1): M^{-1} (G^T S tau - m), in red.q, red.v, red.tau
    red.computed_torque             # sympy (p x 1): (G^T S)^{-1} (M a + m), in red.q, red.v, red.a
    k = red.kernels()               # ReducedKernels: batched numpy, leading axes (...)
    k.M(q) (..., m, m); k.m(q, v) (..., m); k.GtS(q) (..., m, p); k.G(q) (..., n, m)
    k.vdot(q, v, tau) (..., m); k.computed_torque(q, v, a) (..., p); k.xdot(x, tau) (..., n+m)
    k.kinetic_energy(q, v), k.potential(q), k.power(q, v, tau)   # T, U, qdot^T S tau  (...,)

For the n-body space robot of section 7.7: write the model in theta, B = B(theta) of
(7.31), A = B(theta) 1 (zero angular momentum (7.30)), S = P^T (joint torques, (7.32)),
then move it to q = (theta_1, phi) with `model.in_coordinates(q, T q)`, theta = T q = [1 S] q
(this gives B_q = T^T B T, A_q = T^T B 1, S_q = T^T P^T = [0; I_{n-1}]), and reduce it with
G the columns of (7.33). `reduce(..., simplify=False)` skips sympy simplification for large
models. Note the chapter's M(phi) = P B P^T is a misprint: M = G^T B G = (P B^{-1} P^T)^{-1}
(docs/errata.md).

`DynamicSystem` wraps a reduced model into a plant (a `SecondOrder` `System` whose input
is tau) that the env core integrates; see `systems/unicycle_dynamic.py` for an example.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Callable, ClassVar, Sequence

import numpy as np
import sympy as sp

from nonholonomic_envs.pickling import Rebuildable
from nonholonomic_envs.systems.base import Params, SymbolicModel, System
from nonholonomic_envs.systems.second_order import SecondOrder

__all__ = [
    "LagrangianModel",
    "ReducedModel",
    "ReducedKernels",
    "DynamicSystem",
    "reduce",
    "fused_lambdify",
    "solve_small",
]


# ---------------------------------------------------------------------------------------
# batched numeric kernels from sympy
# ---------------------------------------------------------------------------------------
def fused_lambdify(
    exprs: Sequence[sp.Matrix], args: Sequence[Sequence[sp.Symbol]]
) -> Callable[..., list[np.ndarray]]:
    """Compile several sympy matrices into ONE batched numpy function.

    `args` are groups of symbols (e.g. q, v, tau); the returned function takes one array
    (..., len(group)) per group and returns the matrices evaluated over the broadcast
    leading shape, each (..., rows, cols). Constant entries are filled without calling
    numpy, the others are evaluated in a single lambdified call with common
    subexpressions eliminated, so the cost per evaluation is one Python call.
    """
    exprs = [sp.Matrix(e) for e in exprs]
    flat: list[sp.Expr] = []
    slots: list[list[tuple[int, int, int | float]]] = []  # (i, j, index into flat | constant)
    consts: list[np.ndarray] = []
    for e in exprs:
        const = np.zeros(e.shape)
        entries = []
        for i in range(e.shape[0]):
            for j in range(e.shape[1]):
                ex = sp.sympify(e[i, j])
                if ex.free_symbols:
                    entries.append((i, j, len(flat)))
                    flat.append(ex)
                else:
                    const[i, j] = float(ex)
        slots.append(entries)
        consts.append(const)
    symbols = [s for group in args for s in group]
    fn = sp.lambdify(symbols, flat, modules="numpy", cse=True) if flat else None
    dense = [len(entries) == e.shape[0] * e.shape[1] for e, entries in zip(exprs, slots)]
    sizes = [len(g) for g in args]

    def evaluate(*arrays: np.ndarray) -> list[np.ndarray]:
        if len(arrays) != len(sizes):
            raise ValueError(f"expected {len(sizes)} argument arrays, got {len(arrays)}")
        arrays = [np.asarray(a, dtype=float) for a in arrays]
        for a, k in zip(arrays, sizes):
            if a.shape[-1:] != (k,):
                raise ValueError(f"argument with last axis {k} expected, got shape {a.shape}")
        leading = [a.shape[:-1] for a in arrays]
        # the common case (one batch shape) without np.broadcast_shapes' cost
        batch = leading[0] if all(sh == leading[0] for sh in leading) else np.broadcast_shapes(*leading)
        comps = [a[..., i] for a in arrays for i in range(a.shape[-1])]
        vals = fn(*comps) if fn is not None else []
        out = []
        for e, entries, const, full in zip(exprs, slots, consts, dense):
            res = np.empty(batch + e.shape)
            if not full:  # some entries are constants (when every one is an expression: no fill)
                res[...] = const
            for i, j, k in entries:
                res[..., i, j] = vals[k]
            out.append(res)
        return out

    return evaluate


def solve_small(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched solve of M x = b, M (..., k, k), b (..., k) or (..., k, p).

    Closed form (Cramer's rule) for k <= 3, where numpy's batched LAPACK call is dominated
    by its per-matrix overhead; `np.linalg.solve` otherwise. A singular M gives inf/NaN
    entries (which the env treats as a numerical fault) instead of raising.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return _solve_small(np.asarray(M, dtype=float), np.asarray(b, dtype=float))


def _solve_small(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    k = M.shape[-1]
    vec = b.ndim == M.ndim - 1
    B = b[..., None] if vec else b
    if k == 1:
        x = B / M[..., :1, :1]
    elif k == 2:
        a, c_, d_, e = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
        inv_det = 1.0 / (a * e - c_ * d_)
        x0 = (e[..., None] * B[..., 0, :] - c_[..., None] * B[..., 1, :]) * inv_det[..., None]
        x1 = (a[..., None] * B[..., 1, :] - d_[..., None] * B[..., 0, :]) * inv_det[..., None]
        x = np.stack([x0, x1], axis=-2)
    elif k == 3:
        r0, r1, r2 = M[..., 0, :], M[..., 1, :], M[..., 2, :]
        c0, c1, c2 = np.cross(r1, r2), np.cross(r2, r0), np.cross(r0, r1)  # adjugate columns
        inv_det = 1.0 / np.sum(r0 * c0, axis=-1)
        adj = np.stack([c0, c1, c2], axis=-1)  # inverse = adj * inv_det
        x = np.einsum("...ij,...jp->...ip", adj, B) * inv_det[..., None, None]
    else:
        batch = np.broadcast_shapes(M.shape[:-2], B.shape[:-2])
        M = np.broadcast_to(M, batch + M.shape[-2:])
        bad = ~np.isfinite(np.linalg.cond(M)) if M.size else np.zeros(batch, dtype=bool)
        Msafe = np.where(bad[..., None, None], np.eye(k), M)
        x = np.linalg.solve(Msafe, np.broadcast_to(B, batch + B.shape[-2:]))
        x = np.where(bad[..., None, None], np.nan, x)
    return x[..., 0] if vec else x


# ---------------------------------------------------------------------------------------
# the Lagrangian model (7.39)-(7.41)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LagrangianModel:
    """B(q) qddot + n(q, qdot) = A(q) lambda + S(q) tau,  A(q)^T qdot = 0  (7.40)-(7.41).

    q: generalized coordinates (n sympy symbols); B: n x n symmetric positive-definite
    inertia matrix; S: n x p input matrix (generalized forces S tau); A: n x k constraint
    matrix or None; U: potential energy (scalar expression). parameters: symbols other
    than q the expressions may contain (masses, lengths, ...) for symbolic work; numeric
    kernels need them substituted (`subs`).
    """

    q: tuple[sp.Symbol, ...]
    B: sp.Matrix
    S: sp.Matrix
    A: sp.Matrix | None = None
    U: Any = 0
    parameters: tuple[sp.Symbol, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.q)
        object.__setattr__(self, "q", tuple(self.q))
        object.__setattr__(self, "B", sp.Matrix(self.B))
        object.__setattr__(self, "S", sp.Matrix(self.S))
        object.__setattr__(self, "U", sp.sympify(self.U))
        object.__setattr__(self, "parameters", tuple(self.parameters))
        if self.A is not None:
            object.__setattr__(self, "A", sp.Matrix(self.A))
        if self.B.shape != (n, n):
            raise ValueError(f"B must be {n} x {n} (n = len(q)), got {self.B.shape}")
        if sp.simplify(self.B - self.B.T) != sp.zeros(n, n):
            raise ValueError("B must be symmetric")
        if self.S.shape[0] != n:
            raise ValueError(f"S must have {n} rows, got {self.S.shape}")
        if self.A is not None and self.A.shape[0] != n:
            raise ValueError(f"A must have {n} rows, got {self.A.shape}")
        extra = self.free_symbols() - set(self.q) - set(self.parameters)
        if extra:
            raise ValueError(f"B, S, A, U may depend on q and the declared parameters only; undeclared {sorted(map(str, extra))}")

    @property
    def n(self) -> int:
        return len(self.q)

    def free_symbols(self) -> set[sp.Symbol]:
        parts = [self.B, self.S, self.U] + ([self.A] if self.A is not None else [])
        return set().union(*(sp.sympify(p).free_symbols for p in parts))

    def subs(self, values: dict[sp.Symbol, Any]) -> "LagrangianModel":
        """The model with (some) parameters replaced by values."""
        A = None if self.A is None else self.A.subs(values)
        rest = tuple(p for p in self.parameters if p not in values)
        return LagrangianModel(q=self.q, B=self.B.subs(values), S=self.S.subs(values), A=A, U=self.U.subs(values), parameters=rest)

    def in_coordinates(self, new_q: Sequence[sp.Symbol], old_of_new: Sequence[sp.Expr]) -> "LagrangianModel":
        """The same mechanical system in coordinates new_q, with q_old = old_of_new(new_q).

        With J = d q_old / d new_q: B' = J^T B J, S' = J^T S, A' = J^T A (the constraint
        A^T qdot_old = 0 becomes A'^T qdot_new = 0), U' = U(q_old(new_q)). E.g. the n-body
        space robot: from theta to q = (theta_1, phi) with theta = [1 S] q (section 7.5.2).
        """
        new_q = tuple(new_q)
        old = sp.Matrix(list(old_of_new))
        if old.shape[0] != self.n:
            raise ValueError(f"old_of_new must give the {self.n} old coordinates, got {old.shape[0]}")
        J = old.jacobian(sp.Matrix(new_q))
        sub = dict(zip(self.q, list(old)))
        B = J.T * self.B.subs(sub, simultaneous=True) * J
        S = J.T * self.S.subs(sub, simultaneous=True)
        A = None if self.A is None else J.T * self.A.subs(sub, simultaneous=True)
        U = sp.sympify(self.U).subs(sub, simultaneous=True)
        return LagrangianModel(q=new_q, B=B, S=S, A=A, U=U, parameters=self.parameters)

    def qdot_symbols(self) -> tuple[sp.Symbol, ...]:
        return tuple(sp.Symbol(f"{s.name}_dot", real=True) for s in self.q)

    def n_vector(self, qdot: Sequence[sp.Expr] | None = None) -> sp.Matrix:
        """n(q, qdot) = Bdot qdot - 1/2 (d/dq (qdot^T B qdot))^T + (dU/dq)^T (7.40).

        The partial derivative d/dq is taken at fixed qdot (independent symbols), then
        `qdot` (e.g. G(q) v) is substituted.
        """
        qd = sp.Matrix(self.qdot_symbols())
        q = sp.Matrix(self.q)
        Bdot = sum((self.B.diff(qi) * qdi for qi, qdi in zip(self.q, qd)), sp.zeros(self.n, self.n))
        quad = (qd.T * self.B * qd)[0, 0]
        nvec = Bdot * qd - sp.Rational(1, 2) * sp.Matrix([quad]).jacobian(q).T + sp.Matrix([self.U]).jacobian(q).T
        if qdot is None:
            return nvec
        return nvec.subs(dict(zip(self.qdot_symbols(), list(qdot))), simultaneous=True)


def _simp(M: sp.Matrix, on: bool) -> sp.Matrix:
    return M.applyfunc(lambda e: sp.trigsimp(sp.simplify(e))) if on else M


def _numeric_rank(M: sp.Matrix, q: Sequence[sp.Symbol], trials: int = 3) -> int:
    """Rank of M(q) at random points (generic rank)."""
    rng = np.random.default_rng(12345)
    f = sp.lambdify([tuple(q)], M, modules="numpy")
    ranks = []
    for _ in range(trials):
        val = np.asarray(f(tuple(rng.uniform(-1.0, 1.0, len(q)))), dtype=float)
        ranks.append(np.linalg.matrix_rank(val))
    return max(ranks)


def _numeric_max(M: sp.Matrix, q: Sequence[sp.Symbol], trials: int = 4) -> float:
    """max |M(q)| over random points (a cheap test for an identically zero matrix)."""
    rng = np.random.default_rng(54321)
    f = sp.lambdify([tuple(q)], M, modules="numpy")
    return max(float(np.max(np.abs(np.asarray(f(tuple(rng.uniform(-1.0, 1.0, len(q)))), dtype=float)), initial=0.0)) for _ in range(trials))


# ---------------------------------------------------------------------------------------
# the reduction
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReducedModel:
    """The reduced state-space model of section 7.6 (all sympy, in q, v, tau, a symbols).

    q (n), v (m), tau (p), a (m): symbols. G: n x m basis of ker A^T. M: m x m, m: m x 1,
    GtS = G^T S: m x p, Gdot_v = Gdot(q) v: n x 1, n_qdot = n(q, G v): n x 1.
    `vdot` and `computed_torque` are built on first access.
    """

    lagrangian: LagrangianModel
    q: tuple[sp.Symbol, ...]
    v: tuple[sp.Symbol, ...]
    tau: tuple[sp.Symbol, ...]
    a: tuple[sp.Symbol, ...]
    G: sp.Matrix
    M: sp.Matrix
    m: sp.Matrix
    GtS: sp.Matrix
    Gdot_v: sp.Matrix
    n_qdot: sp.Matrix
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n(self) -> int:
        return len(self.q)

    @property
    def dof(self) -> int:
        """m: the number of reduced velocities (degrees of freedom of the velocity)."""
        return len(self.v)

    @property
    def fully_actuated(self) -> bool:
        """G^T S square and generically invertible: the assumption behind (7.42)."""
        if "fa" not in self._cache:
            sq = self.GtS.shape[0] == self.GtS.shape[1]
            self._cache["fa"] = bool(sq and _numeric_rank(self.GtS, self.q + self.lagrangian.parameters) == self.GtS.shape[0])
        return self._cache["fa"]

    @property
    def vdot(self) -> sp.Matrix:
        """M^{-1} (G^T S tau - m(q, v)) (m x 1)."""
        if "vdot" not in self._cache:
            rhs = self.GtS * sp.Matrix(self.tau) - self.m
            self._cache["vdot"] = self.M.LUsolve(rhs)
        return self._cache["vdot"]

    @property
    def computed_torque(self) -> sp.Matrix:
        """tau = (G^T S)^{-1} (M a + m) of (7.42) (p x 1); requires `fully_actuated`."""
        if not self.fully_actuated:
            rank = _numeric_rank(self.GtS, self.q + self.lagrangian.parameters)
            raise ValueError(f"the computed-torque map (7.42) needs G^T S square and invertible; G^T S is {self.GtS.shape} of generic rank {rank}")
        if "ct" not in self._cache:
            self._cache["ct"] = self.GtS.LUsolve(self.M * sp.Matrix(self.a) + self.m)
        return self._cache["ct"]

    def state_space(self) -> tuple[sp.Matrix, sp.Matrix]:
        """(f(x), g(x)) with xdot = f + g tau, x = (q, v): f = [G v; -M^{-1} m], g = [0; M^{-1} G^T S]."""
        Minv = self.M.inv(method="LU")
        f = sp.Matrix.vstack(self.G * sp.Matrix(self.v), -Minv * self.m)
        g = sp.Matrix.vstack(sp.zeros(self.n, self.GtS.shape[1]), Minv * self.GtS)
        return f, g

    def kernels(self) -> "ReducedKernels":
        """Batched numpy kernels of this model (compiled once, cached)."""
        if self.lagrangian.parameters:
            raise ValueError(f"substitute the parameters {list(self.lagrangian.parameters)} (LagrangianModel.subs) before compiling kernels")
        if "kernels" not in self._cache:
            self._cache["kernels"] = ReducedKernels(self)
        return self._cache["kernels"]


def reduce(
    model: LagrangianModel,
    G: sp.Matrix,
    *,
    v: Sequence[sp.Symbol] | None = None,
    simplify: bool = True,
) -> ReducedModel:
    """Reduce the constrained dynamics (7.40)-(7.41) with the basis G(q) of ker A^T(q).

    Returns M = G^T B G, m(q, v) = G^T B Gdot v + G^T n(q, G v) and G^T S (section 7.6).
    Raises ValueError if G has the wrong shape, does not annihilate A (A^T G != 0), is not of
    full column rank, or if n - rank A != m (G does not span ker A^T).
    `v`: symbols for the reduced velocities (default v1..vm). `simplify`: run sympy
    simplification on the results (skip it for large models).
    """
    G = sp.Matrix(G)
    n = model.n
    if G.shape[0] != n:
        raise ValueError(f"G must have n = {n} rows, got shape {G.shape}")
    m = G.shape[1]
    extra = G.free_symbols - set(model.q) - set(model.parameters)
    if extra:
        raise ValueError(f"G may depend on q and the model's parameters only; found {sorted(map(str, extra))}")
    if _numeric_rank(G, model.q + model.parameters) != m:
        raise ValueError("G must have full column rank")
    if model.A is not None:
        # numeric check first (cheap for large models), symbolic only when simplifying
        if _numeric_max(model.A.T * G, model.q + model.parameters) > 1e-9 or (simplify and sp.simplify(model.A.T * G) != sp.zeros(model.A.shape[1], m)):
            raise ValueError("G must span ker A^T: A^T G != 0")
        k = _numeric_rank(model.A, model.q + model.parameters)
        if n - k != m:
            raise ValueError(f"G has m = {m} columns but ker A^T has dimension n - k = {n - k}")
    elif m != n:
        raise ValueError(f"without constraints (A = None) G must be {n} x {n}, got {G.shape}")
    q = sp.Matrix(model.q)
    if v is None:
        v = tuple(sp.Symbol(f"v{i + 1}", real=True) for i in range(m))
    v = tuple(v)
    if len(v) != m:
        raise ValueError(f"v must have {m} symbols, got {len(v)}")
    p = model.S.shape[1]
    tau = tuple(sp.Symbol(f"tau{i + 1}", real=True) for i in range(p))
    a = tuple(sp.Symbol(f"a{i + 1}", real=True) for i in range(m))
    vv = sp.Matrix(v)
    qdot = G * vv
    # Gdot v = sum_i v_i (dg_i/dq) G v  (section 7.6)
    Gdot_v = sum((v[i] * G[:, i].jacobian(q) * qdot for i in range(m)), sp.zeros(n, 1))
    n_qdot = model.n_vector(list(qdot))
    M = G.T * model.B * G
    mvec = G.T * model.B * Gdot_v + G.T * n_qdot
    GtS = G.T * model.S
    return ReducedModel(
        lagrangian=model,
        q=tuple(model.q),
        v=v,
        tau=tau,
        a=a,
        G=G,
        M=_simp(M, simplify),
        m=_simp(mvec, simplify),
        GtS=_simp(GtS, simplify),
        Gdot_v=_simp(Gdot_v, simplify),
        n_qdot=_simp(n_qdot, simplify),
    )


class ReducedKernels(Rebuildable):
    """Batched numpy kernels of a `ReducedModel` (leading axes (...), one code path).

    q (..., n), v (..., m), tau (..., p), a (..., m), x = (q, v) (..., n + m).
    """

    def __init__(self, red: ReducedModel) -> None:
        self.model = red
        self.n, self.dof, self.p = red.n, red.dof, red.GtS.shape[1]

    # lambdified lazily (and again after unpickling, `pickling.Rebuildable`)
    @cached_property
    def _terms(self) -> Callable[..., list[np.ndarray]]:
        red = self.model
        return fused_lambdify([red.G, red.M, red.GtS, red.m], [red.q, red.v])

    @cached_property
    def _B(self) -> Callable[..., list[np.ndarray]]:
        return fused_lambdify([self.model.lagrangian.B], [self.model.q])

    @cached_property
    def _U(self) -> Callable[..., list[np.ndarray]]:
        return fused_lambdify([sp.Matrix([self.model.lagrangian.U])], [self.model.q])

    def terms(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(G (..., n, m), M (..., m, m), G^T S (..., m, p), m (..., m)) in one call."""
        G, M, GtS, mvec = self._terms(q, v)
        return G, M, GtS, mvec[..., 0]

    def G(self, q: np.ndarray) -> np.ndarray:
        return self.terms(q, np.zeros(self.dof))[0]

    def M(self, q: np.ndarray) -> np.ndarray:
        return self.terms(q, np.zeros(self.dof))[1]

    def GtS(self, q: np.ndarray) -> np.ndarray:
        return self.terms(q, np.zeros(self.dof))[2]

    def m(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.terms(q, v)[3]

    def B(self, q: np.ndarray) -> np.ndarray:
        return self._B(q)[0]

    def vdot(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Forward dynamics M^{-1} (G^T S tau - m(q, v)), (..., m)."""
        _, M, GtS, mvec = self.terms(q, v)
        rhs = np.einsum("...ij,...j->...i", GtS, np.asarray(tau, dtype=float)) - mvec
        return solve_small(M, rhs)

    def computed_torque(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The computed torque (7.42): tau = (G^T S)^{-1} (M a + m(q, v)), (..., p)."""
        if not self.model.fully_actuated:
            self.model.computed_torque  # raises the explanatory ValueError
        _, M, GtS, mvec = self.terms(q, v)
        rhs = np.einsum("...ij,...j->...i", M, np.asarray(a, dtype=float)) + mvec
        return solve_small(GtS, rhs)

    #: Up to this many reduced velocities, `xdot` evaluates the symbolic right-hand side
    #: [G v; M^{-1} (G^T S tau - m)] (M inverted by sympy once) as one lambdified expression,
    #: instead of the terms, a batched solve and two einsums per call.
    FUSED_XDOT_MAX_DOF: ClassVar[int] = 3

    @cached_property
    def _xdot_fused(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray] | None:
        """xdot(x, tau) as one lambdified expression of the components (None: too large)."""
        return self._build_xdot() if self.model.dof <= self.FUSED_XDOT_MAX_DOF else None

    def _build_xdot(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        red = self.model
        rhs = list(sp.Matrix.vstack(red.G * sp.Matrix(red.v), red.vdot))
        k = len(rhs)
        xs, taus = list(red.q) + list(red.v), list(red.tau)
        live = [i for i, e in enumerate(rhs) if e.free_symbols]
        consts = {i: float(rhs[i]) for i in range(k) if i not in live}
        fn = sp.lambdify(xs + taus, [rhs[i] for i in live], modules="numpy", cse=True)
        # a denominator that depends on the state can vanish (a singular M): only then is the
        # evaluation wrapped in errstate (the env turns the inf/NaN into a numerical fault)
        guard = any(sp.fraction(sp.together(rhs[i]))[1].free_symbols for i in live)
        nx, nt = len(xs), len(taus)

        def xdot(x: np.ndarray, tau: np.ndarray) -> np.ndarray:
            tau = np.asarray(tau, dtype=float)
            if x.shape[-1] != nx or tau.shape[-1:] != (nt,):
                raise ValueError(f"x (..., {nx}) and tau (..., {nt}) expected, got shapes {x.shape}, {tau.shape}")
            batch = x.shape[:-1] if tau.shape[:-1] == x.shape[:-1] else np.broadcast_shapes(x.shape[:-1], tau.shape[:-1])
            args = [x[..., i] for i in range(nx)] + [tau[..., i] for i in range(nt)]
            if guard:
                with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                    vals = fn(*args)
            else:
                vals = fn(*args)
            out = np.empty(batch + (k,))
            for i, val in zip(live, vals):
                out[..., i] = val
            for i, c in consts.items():
                out[..., i] = c
            return out

        return xdot

    def xdot(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Right-hand side (G v, vdot) of the reduced state-space model, (..., n + m)."""
        x = np.asarray(x, dtype=float)
        fused = self._xdot_fused
        if fused is not None:
            return fused(x, tau)
        q, v = x[..., : self.n], x[..., self.n :]
        G, M, GtS, mvec = self.terms(q, v)
        rhs = np.einsum("...ij,...j->...i", GtS, np.asarray(tau, dtype=float)) - mvec
        vdot = solve_small(M, rhs)
        qdot = np.einsum("...ij,...j->...i", G, v)
        return np.concatenate([qdot, np.broadcast_to(vdot, qdot.shape[:-1] + vdot.shape[-1:])], axis=-1)

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """T = 1/2 v^T M(q) v (= 1/2 qdot^T B qdot on qdot = G v), (...,)."""
        M = self.M(q)
        v = np.asarray(v, dtype=float)
        return 0.5 * np.einsum("...i,...ij,...j->...", v, M, v)

    def potential(self, q: np.ndarray) -> np.ndarray:
        return self._U(q)[0][..., 0, 0]

    def power(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Power of the generalized forces: qdot^T S tau = v^T (G^T S) tau, (...,)."""
        GtS = self.GtS(q)
        return np.einsum("...i,...ij,...j->...", np.asarray(v, dtype=float), GtS, np.asarray(tau, dtype=float))


# ---------------------------------------------------------------------------------------
# the dynamic plant
# ---------------------------------------------------------------------------------------
_REDUCTIONS: dict[tuple, tuple["ReducedModel", "ReducedKernels"]] = {}


class DynamicSystem(SecondOrder):
    """A reduced dynamic model as a plant: x = (q, v), input tau (generalized forces).

    Subclasses set `Params` (the dynamic parameters: masses, inertias, ...), `kinematic_cls`
    (the kinematic `System` whose symbolic G(q), A(q) are used, single source of truth) and
    implement `_build_lagrangian(q)` returning the `LagrangianModel` in the kinematic
    system's symbols q with the parameter values substituted. The reduction (7.39)-(7.42)
    is then computed once per instance.
    """

    action_bound_name: ClassVar[str] = "tau_max"
    kinematic_cls: ClassVar[type[System]]
    #: the reduction is computed with the parameter values: the kernel lifts them into data
    kernel_numbers_as_data: ClassVar[bool] = True
    #: sympy simplification in `reduce` (turn off for large models).
    simplify: ClassVar[bool] = True

    def __init__(self, params: Params | None = None, *, system: System | None = None, **kwargs: Any) -> None:
        System.__init__(self, params, **kwargs)
        dyn_params = self.params
        system = self.kinematic_cls() if system is None else system
        super().__init__(system)
        self.params = dyn_params
        self.name = f"{system.name}_dynamic"
        ks = system.symbolic()
        if ks.f is not None:
            raise ValueError(f"{type(self).__name__}: the reduction of section 7.6 needs a driftless kinematic model")
        # the reduction is pure sympy work that depends only on these: compute it once per
        # (plant class, parameters, kinematic system) and share it between env instances
        key = (type(self), dyn_params, type(system), system.params)
        try:
            cached = _REDUCTIONS.get(key)
        except TypeError:  # unhashable parameter values: no sharing
            key, cached = None, None
        if cached is None:
            model = self._build_lagrangian(tuple(ks.q))
            if model.A is None and ks.A is not None:
                model = LagrangianModel(q=model.q, B=model.B, S=model.S, A=ks.A, U=model.U)
            red = reduce(model, ks.G, v=self._velocity_symbols(), simplify=self.simplify)
            cached = (red, red.kernels())
            if key is not None:
                if len(_REDUCTIONS) >= 64:
                    _REDUCTIONS.pop(next(iter(_REDUCTIONS)))
                _REDUCTIONS[key] = cached
        self.reduced, self.kernels = cached

    @abstractmethod
    def _build_lagrangian(self, q: tuple[sp.Symbol, ...]) -> LagrangianModel:
        """B(q), S(q), U(q) (and A(q), default: the kinematic system's) with parameter values."""

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(str(t) for t in self.reduced.tau)

    def _build_symbolic(self) -> SymbolicModel:
        f, g = self.reduced.state_space()
        ks = self.system.symbolic()
        A = None if ks.A is None else sp.Matrix.vstack(ks.A, sp.zeros(self.system.m, ks.A.shape[1]))
        return SymbolicModel(q=tuple(self.reduced.q) + tuple(self.reduced.v), G=g, A=A, f=f)

    def kernel_symbolic(self) -> SymbolicModel:
        """The reduced model [G v; M^{-1} (G^T S tau - m)] as the compiled kernel integrates it:
        the reduction is made with the parameter values substituted (`symbolic()`)."""
        return self.symbolic()

    def G(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        _, M, GtS, _ = self.kernels.terms(self.configuration(x), self.velocity(x))
        out = np.zeros(x.shape[:-1] + (self.n, GtS.shape[-1]))
        out[..., self.system.n :, :] = solve_small(M, GtS)
        return out

    def f(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        q, v = self.configuration(x), self.velocity(x)
        _, M, _, mvec = self.kernels.terms(q, v)
        return np.concatenate([self.system.qdot(q, v), -solve_small(M, mvec)], axis=-1)

    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Forward dynamics vdot = M^{-1} (G^T S tau - m(q, v))."""
        return self.kernels.vdot(q, v, u)

    def qdot(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """xdot = (G(q) v, M^{-1} (G^T S tau - m(q, v))) in one kernel call (`ReducedKernels.xdot`)."""
        return self.kernels.xdot(x, u)

    def computed_torque(self, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The tau of (7.42) that produces vdot = a at state x, (..., p)."""
        x = np.asarray(x, dtype=float)
        return self.kernels.computed_torque(self.configuration(x), self.velocity(x), a)

    def energy(self, x: np.ndarray) -> np.ndarray:
        """Total mechanical energy T + U at x, (...,)."""
        x = np.asarray(x, dtype=float)
        q = self.configuration(x)
        return self.kernels.kinetic_energy(q, self.velocity(x)) + self.kernels.potential(q)
