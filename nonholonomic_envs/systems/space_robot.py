"""Free-floating planar n-body space robot, chapter 7 section 7.5.2, kinematic model (7.33).

An open chain of n rigid bodies floats in the plane with no external force or torque
(no gravity, no gas jets). Body i has mass m_i, hinge-to-hinge length l_i, centre of mass at
distance d_i from joint i-1 along the body (for body 1, from its free end) and central
inertia J_i. theta_i is the absolute orientation of body i, phi_i = theta_{i+1} - theta_i
the i-th joint (shape) angle, phi = P theta with P of (7.32).

Derivation (first principles; the chapter's printed general formulas contain typos, see
docs/errata.md, section "7.5.2"):

* Linear momentum is conserved and zero, so the system centre of mass is fixed; put the
  origin there. With e_j = (cos theta_j, sin theta_j) and p_0 the free end of body 1,
      r_i = p_0 + sum_{j<i} l_j e_j + d_i e_i,       sum_i m_i r_i = 0,
  which gives r_i = sum_j k_ij e_j with (M_<j = sum_{h<j} m_h, M_>j = sum_{h>j} m_h,
  m_t = sum m_h)
      k_ij = [l_j M_<j + (l_j - d_j) m_j] / m_t      j < i,
      k_ii = [d_i M_<i - (l_i - d_i) M_>i] / m_t,
      k_ij = -[l_j M_>j + d_j m_j] / m_t             j > i
  (the chapter prints 1/m_i in place of 1/m_t).
* Kinetic energy T = 1/2 thetadot^T B(theta) thetadot with (7.31)
      b_jh = H_jh cos(theta_j - theta_h) + J_j delta_jh,   H = K^T diag(m) K.
* The angular momentum about the system centre of mass is
      L = sum_i [J_i thetadot_i + m_i r_i x rdot_i] = 1^T B(theta) thetadot       (7.30)
  (r_i x rdot_i = sum_{j,h} k_ij k_ih cos(theta_h - theta_j) thetadot_h).
* In the coordinates q = (theta_1, phi_1, ..., phi_{n-1}), theta = [1 S] q with S the
  lower-triangular ones matrix (S_ji = 1 for j > i), so the Pfaffian constraint L = 0 reads
      a^T(q) qdot = 0,    a^T(q) = 1^T B [1 S] = (1^T B 1, 1^T B S),
  and with u = phidot (joint velocities) the kinematic model is (7.33)
      theta_1dot = s(phi)^T u,   phidot = u,   s_i = -(1^T B S)_i / (1^T B 1)
                                                  = -sum_{j>i} (1^T B)_j / (1^T B 1).

For n = 2 the constraint is holonomic (one input vector field, section 7.4); for n >= 3 the
system is completely nonholonomic. All coordinates are angles (wrapped to [-pi, pi)); the
model is 2 pi-periodic in each and independent of theta_1 (theta_1 is cyclic).

The sympy model (`_build_symbolic`) computes the centre-of-mass-relative positions from the
chain geometry (the coefficients k_ij are read off the positions, never typed in) and the
angular momentum from them; the numeric kernels below use the closed-form k_ij and (7.31)
and are tested against it, against a brute-force geometric angular momentum, against the
chapter's explicit 3-body expressions and against a pymunk simulation
(tests/systems/test_space_robot.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import sympy as sp

from nonholonomic_envs.systems.base import Params, SymbolicModel, System, param, real_array

__all__ = [
    "SpaceRobot",
    "SpaceRobotParams",
    "com_coefficients",
    "symbolic_chain",
    "DEFAULT_MASS",
    "DEFAULT_LENGTH",
    "DEFAULT_COM",
]

#: Defaults of the three-body case study of section 7.8.4 (each body a uniform thin rod).
DEFAULT_MASS = 10.0
DEFAULT_LENGTH = 1.0
DEFAULT_COM = 0.5


#: The allowed values of the per-body fields, for error messages (the ranges are declared
#: with param() below and checked element by element by Params.validate).
_ALLOWED = {"m": "> 0", "l": "> 0", "d": ">= 0 (and <= l_i)", "J": "> 0"}


def _per_body(name: str, value: Any, n: int) -> tuple[float, ...]:
    """A scalar (same for every body) or a length-n sequence, as a tuple of floats."""
    what = f"{name} must be a number {_ALLOWED.get(name, '')} or a sequence of n_bodies={n} such numbers (one per body)"
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{what}, got {value!r}")
    try:
        arr = real_array(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what}, got {value!r}") from exc
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{what}, got shape {arr.shape}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class SpaceRobotParams(Params):
    """Physical parameters of the n-body chain (section 7.5.2, Fig. 7.6).

    n_bodies: number of bodies n >= 2 (body 1 is the satellite, bodies 2..n the links).
    m: masses m_i > 0 [kg]; l: hinge-to-hinge lengths l_i > 0 [m]; d: distance d_i of the
    centre of mass from joint i-1 (for body 1 from its free end), 0 <= d_i <= l_i [m];
    J: central moments of inertia J_i > 0 [kg m^2], default m_i l_i^2 / 12 (uniform thin
    rods, as in section 7.8.4). Each of m, l, d, J is a number (same for every body) or a
    sequence of n_bodies numbers; the stored value is always a tuple of n_bodies floats.
    Defaults: section 7.8.4, m_i = 10 kg, l_i = 1 m, d_i = 0.5 m.
    """

    n_bodies: int = param(3, 2, None, doc="number of bodies (integer)")
    m: Sequence[float] | float | None = param(None, 0.0, None, closed=(False, True), doc="masses m_i [kg]")
    l: Sequence[float] | float | None = param(None, 0.0, None, closed=(False, True), doc="hinge-to-hinge lengths l_i [m]")
    d: Sequence[float] | float | None = param(None, 0.0, None, doc="CoM distance d_i from joint i-1, <= l_i [m]")
    J: Sequence[float] | float | None = param(None, 0.0, None, closed=(False, True), doc="central inertias J_i [kg m^2]")

    def __post_init__(self) -> None:
        n = self.n_bodies
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ValueError(f"n_bodies must be an integer >= 2, got {n!r}")
        object.__setattr__(self, "n_bodies", int(n))
        m = _per_body("m", DEFAULT_MASS if self.m is None else self.m, n)
        l = _per_body("l", DEFAULT_LENGTH if self.l is None else self.l, n)
        d = _per_body("d", tuple(DEFAULT_COM * li for li in l) if self.d is None else self.d, n)
        for name, vals in (("m", m), ("l", l)):
            for i, v in enumerate(vals):
                if not (math.isfinite(v) and v > 0):
                    raise ValueError(f"{name}[{i}] (body {i + 1}) must be a finite number > 0, got {v!r}")
        J = _per_body("J", tuple(mi * li**2 / 12.0 for mi, li in zip(m, l)) if self.J is None else self.J, n)
        object.__setattr__(self, "m", m)
        object.__setattr__(self, "l", l)
        object.__setattr__(self, "d", d)
        object.__setattr__(self, "J", J)
        super().__post_init__()

    def validate(self) -> None:
        super().validate()  # the declared ranges, element by element
        for i, v in enumerate(self.J):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"J[{i}] (body {i + 1}) must be a finite number > 0, got {v!r}")
        for i, (di, li) in enumerate(zip(self.d, self.l)):
            if not (math.isfinite(di) and 0.0 <= di <= li):
                raise ValueError(f"d[{i}] (body {i + 1}) must be in [0, l[{i}]] = [0, {li:g}], got {di!r}")

    def replace(self, **changes: Any) -> "SpaceRobotParams":
        """Like dataclasses.replace; changing n_bodies alone resets the per-body fields
        that were not given to their defaults (they would have the wrong length)."""
        fields = {"n_bodies": self.n_bodies, "m": self.m, "l": self.l, "d": self.d, "J": self.J}
        if "n_bodies" in changes and changes["n_bodies"] != self.n_bodies:
            fields = {"n_bodies": changes["n_bodies"], "m": None, "l": None, "d": None, "J": None}
        elif ("m" in changes or "l" in changes) and "J" not in changes and self.J == tuple(
            mi * li**2 / 12.0 for mi, li in zip(self.m, self.l)
        ):
            # J followed the thin-rod default; keep it following m and l.
            fields["J"] = None
        fields.update(changes)
        return SpaceRobotParams(**fields)


def com_coefficients(m: Sequence, l: Sequence, d: Sequence) -> np.ndarray:
    """The matrix K = (k_ij) with r_i = sum_j k_ij e_j (positions about the system CoM).

    Closed form derived in the module docstring (corrected k_ij of section 7.5.2). Works with
    floats (returns a float array) or sympy numbers/symbols (returns an object array).
    """
    n = len(m)
    mt = sum(m)
    K = np.empty((n, n), dtype=object)
    for i in range(n):
        for j in range(n):
            below = sum(m[:j])
            above = sum(m[j + 1 :])
            if j < i:
                K[i, j] = (l[j] * below + (l[j] - d[j]) * m[j]) / mt
            elif j == i:
                K[i, j] = (d[i] * below - (l[i] - d[i]) * above) / mt
            else:
                K[i, j] = -(l[j] * above + d[j] * m[j]) / mt
    if all(isinstance(v, (int, float, np.floating, np.integer)) for v in (*m, *l, *d)):
        return K.astype(float)
    return K


@dataclass(frozen=True)
class SymbolicChain:
    """Sympy objects of the chain: coordinates, velocities and the derived quantities."""

    q: tuple[sp.Symbol, ...]  # (theta_1, phi_1, ..., phi_{n-1})
    qdot: tuple[sp.Symbol, ...]
    theta: tuple[sp.Expr, ...]  # absolute orientations theta_i(q)
    K: sp.Matrix  # k_ij read off the CoM-relative positions
    positions: tuple[sp.Matrix, ...]  # r_i(q) about the system centre of mass
    angular_momentum: sp.Expr  # L(q, qdot), linear in qdot
    a: sp.Matrix  # n x 1, L = a(q)^T qdot


def _exact(v: Any) -> sp.Expr:
    """Floats become exact rationals (so A^T G simplifies to exactly 0); sympy passes through."""
    if isinstance(v, sp.Basic):
        return v
    v = float(v)
    # Prefer the short fraction a float is the rounding of (10/12 -> 5/6, not 0.8333...34).
    r = sp.Rational(v).limit_denominator(10**9)
    if abs(float(r) - v) <= 4.0 * np.finfo(float).eps * abs(v):
        return r
    return sp.Rational(repr(v))


def symbolic_chain(m: Sequence, l: Sequence, d: Sequence, J: Sequence) -> SymbolicChain:
    """Derive positions, angular momentum and a(q) of the chain from its geometry (sympy).

    Parameters may be numbers (converted to exact rationals) or sympy symbols. The CoM
    relative positions come from r_i = p_0 + sum_{j<i} l_j e_j + d_i e_i with p_0 fixed by
    sum m_i r_i = 0; k_ij are the coefficients of cos(theta_j) in the x component, and the
    angular momentum L = sum J_i thetadot_i + m_i r_i x rdot_i uses
    e_j x d/dt(e_h) = cos(theta_h - theta_j) thetadot_h.
    """
    n = len(m)
    m = [_exact(v) for v in m]
    l = [_exact(v) for v in l]
    d = [_exact(v) for v in d]
    J = [_exact(v) for v in J]
    th1 = sp.Symbol("theta1", real=True)
    phis = sp.symbols(f"phi1:{n}", real=True)
    phis = (phis,) if isinstance(phis, sp.Symbol) else tuple(phis)
    q = (th1, *phis)
    qdot = tuple(sp.Symbol(f"{s.name}_dot", real=True) for s in q)
    theta = [th1 + sum(phis[:i], sp.Integer(0)) for i in range(n)]
    thetadot = [qdot[0] + sum(qdot[1 : i + 1], sp.Integer(0)) for i in range(n)]
    # Positions with symbolic unit vectors c_j = cos(theta_j), s_j = sin(theta_j).
    c = sp.symbols(f"c1:{n + 1}")
    s = sp.symbols(f"s1:{n + 1}")
    p0x, p0y = sp.symbols("p0x p0y")
    rx, ry = [], []
    px, py = p0x, p0y
    for i in range(n):
        rx.append(px + d[i] * c[i])
        ry.append(py + d[i] * s[i])
        px, py = px + l[i] * c[i], py + l[i] * s[i]
    mt = sum(m)
    sol = sp.solve([sum(mi * x for mi, x in zip(m, rx)) / mt, sum(mi * y for mi, y in zip(m, ry)) / mt], [p0x, p0y], dict=True)[0]
    rx = [sp.expand(x.subs(sol)) for x in rx]
    ry = [sp.expand(y.subs(sol)) for y in ry]
    K = sp.Matrix(n, n, lambda i, j: sp.cancel(rx[i].coeff(c[j])))
    for i in range(n):  # the y components must carry the same coefficients on sin(theta_j)
        assert all(sp.cancel(ry[i].coeff(s[j]) - K[i, j]) == 0 for j in range(n))
    trig = {**{c[j]: sp.cos(theta[j]) for j in range(n)}, **{s[j]: sp.sin(theta[j]) for j in range(n)}}
    positions = tuple(sp.Matrix([rx[i].subs(trig), ry[i].subs(trig)]) for i in range(n))
    L = sp.Integer(0)
    for i in range(n):
        L += J[i] * thetadot[i]
        for j in range(n):
            for h in range(n):
                if K[i, j] == 0 or K[i, h] == 0:
                    continue
                L += m[i] * K[i, j] * K[i, h] * sp.cos(theta[h] - theta[j]) * thetadot[h]
    L = sp.expand(L)
    a = sp.Matrix([L.coeff(v) for v in qdot])
    return SymbolicChain(q=q, qdot=qdot, theta=tuple(theta), K=K, positions=positions, angular_momentum=L, a=a)


class SpaceRobot(System):
    """Planar free-floating n-body space robot, kinematic model (7.33).

    q = (theta_1, phi_1, ..., phi_{n-1}) [rad]; u = phidot [rad/s] (the n-1 joint
    velocities). G(q) = [s(phi)^T; I_{n-1}], A(q) = a(q) = (1^T B 1, 1^T B S)^T.
    """

    name = "space_robot"
    Params = SpaceRobotParams
    substeps = 4

    def __init__(self, params: SpaceRobotParams | None = None, **kwargs: Any) -> None:
        super().__init__(params, **kwargs)
        p = self.params
        self.n_bodies = p.n_bodies
        self.masses = np.asarray(p.m, dtype=float)
        self.lengths = np.asarray(p.l, dtype=float)
        self.com_offsets = np.asarray(p.d, dtype=float)
        self.inertias = np.asarray(p.J, dtype=float)
        self.K = com_coefficients(p.m, p.l, p.d)
        #: H = K^T diag(m) K: b_jh = H_jh cos(theta_j - theta_h) + J_j delta_jh (7.31).
        self.H = self.K.T @ np.diag(self.masses) @ self.K
        n = self.n_bodies
        #: theta = T q with T = [1 S]; P of (7.32) maps theta to phi.
        self.T = np.tril(np.ones((n, n)))
        self.P = np.zeros((n - 1, n))
        for i in range(n - 1):
            self.P[i, i], self.P[i, i + 1] = -1.0, 1.0

    # ----- description -----------------------------------------------------------------
    @property
    def state_names(self) -> tuple[str, ...]:
        return ("theta1",) + tuple(f"phi{i}" for i in range(1, self.n_bodies))

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(f"phi{i}_dot" for i in range(1, self.n_bodies))

    @property
    def angle_mask(self) -> tuple[bool, ...]:
        return (True,) * self.n_bodies

    @property
    def has_drift(self) -> bool:
        return False

    # ----- symbolic model ----------------------------------------------------------------
    def _build_symbolic(self) -> SymbolicModel:
        p = self.params
        chain = symbolic_chain(p.m, p.l, p.d, p.J)
        self.__dict__["_chain"] = chain
        a = chain.a
        n = self.n_bodies
        G = sp.zeros(n, n - 1)
        for j in range(n - 1):
            G[0, j] = -a[j + 1] / a[0]
            G[j + 1, j] = 1
        return SymbolicModel(q=chain.q, G=G, A=a)

    def symbolic_chain(self) -> SymbolicChain:
        """The sympy chain (positions, angular momentum) behind `symbolic()`."""
        self.symbolic()
        return self.__dict__["_chain"]

    # ----- numeric kernels ----------------------------------------------------------------
    def theta(self, q: np.ndarray) -> np.ndarray:
        """Absolute orientations theta = [1 S] q, shape (..., n)."""
        return np.cumsum(np.asarray(q, dtype=float), axis=-1)

    def q_from_theta(self, theta: np.ndarray) -> np.ndarray:
        """Inverse of `theta`: (theta_1, P theta) (angles not wrapped)."""
        theta = np.asarray(theta, dtype=float)
        return np.concatenate([theta[..., :1], np.diff(theta, axis=-1)], axis=-1)

    def inertia_matrix(self, theta: np.ndarray) -> np.ndarray:
        """B(theta) of (7.31), shape (..., n, n). Depends on relative angles only."""
        theta = np.asarray(theta, dtype=float)
        diff = theta[..., :, None] - theta[..., None, :]
        return self.H * np.cos(diff) + np.diag(self.inertias)

    def _momentum_row(self, q: np.ndarray) -> np.ndarray:
        """w = 1^T B(theta(q)), shape (..., n): the angular momentum is w . thetadot.

        B depends on the relative angles theta_i - theta_j only (theta_1 is cyclic), so it is
        evaluated at theta(0, phi): the same matrix, without theta_1's rounding in every
        difference, and exactly independent of theta_1."""
        rel = np.array(q, dtype=float, copy=True)
        rel[..., 0] = 0.0
        return np.sum(self.inertia_matrix(self.theta(rel)), axis=-2)

    def s(self, q: np.ndarray) -> np.ndarray:
        """s(phi) of (7.33), shape (..., n-1): theta_1dot = s . u."""
        w = self._momentum_row(q)
        tail = np.cumsum(w[..., ::-1], axis=-1)[..., ::-1]  # tail_i = sum_{j>=i} w_j
        return -tail[..., 1:] / tail[..., :1]

    def G(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        n = self.n_bodies
        out = np.zeros(q.shape[:-1] + (n, n - 1))
        out[..., 0, :] = self.s(q)
        out[..., 1:, :] = np.eye(n - 1)
        return out

    def A(self, q: np.ndarray) -> np.ndarray:
        """a(q) = [1 S]^T B 1 = (1^T B 1, 1^T B S)^T as an (..., n, 1) matrix (7.30)."""
        w = self._momentum_row(q)
        tail = np.cumsum(w[..., ::-1], axis=-1)[..., ::-1]
        return tail[..., :, None]

    def qdot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(7.33): theta_1dot = s(phi) . u, phidot = u, for a batch (..., n).

        Column by column: the n(n-1)/2 cosines cos(theta_i - theta_j) at theta(0, phi), w_j
        = sum_i B_ij (i ascending; B_jj = H_jj + J_j), the tail sums and s . u as whole-batch
        operations
        instead of (..., n, n) matrices; the same s as `s(q)` to rounding (tested)."""
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        n, H = self.n_bodies, self.H
        diag = self.H.diagonal() * 1.0 + self.inertias
        t = [None] * n  # theta_i - theta_1 at theta(0, phi)
        for i in range(1, n):
            t[i] = q[..., 1] if i == 1 else t[i - 1] + q[..., i]
        c = {}
        for i in range(n):
            for j in range(i):
                c[i, j] = np.cos(t[i] if j == 0 else t[i] - t[j])
        w = []
        for j in range(n):
            acc = None
            for i in range(n):
                term = float(diag[j]) if i == j else float(H[i, j]) * c[max(i, j), min(i, j)]
                acc = term if acc is None else acc + term
            w.append(acc)
        T = [None] * n
        T[n - 1] = w[n - 1]
        for i in range(n - 2, -1, -1):
            T[i] = T[i + 1] + w[i]
        prods = [((-T[i + 1]) / T[0]) * u[..., i] for i in range(n - 1)]
        if n - 1 < 8:
            th1 = prods[0]
            for p in prods[1:]:
                th1 = th1 + p
        else:
            th1 = np.sum(np.stack(np.broadcast_arrays(*prods), axis=-1), axis=-1)
        th1 = np.asarray(th1, dtype=float)
        shape = np.broadcast_shapes(q.shape[:-1], u.shape[:-1], th1.shape)
        out = np.empty(shape + (n,))
        out[..., 0] = th1
        out[..., 1:] = u
        return out

    def angular_momentum(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """L = 1^T B(theta) thetadot = a(q)^T qdot [kg m^2/s], shape (...,)."""
        return np.sum(self.A(q)[..., 0] * np.asarray(qdot, dtype=float), axis=-1)

    def locked_inertia(self, q: np.ndarray) -> np.ndarray:
        """1^T B 1 > 0: the inertia of the chain rotating rigidly about its CoM, (...,)."""
        return np.sum(self._momentum_row(q), axis=-1)

    # ----- geometry (rendering, physics twin) -------------------------------------------------
    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """World positions of the free end, joints 1..n-1 and the far end: (..., n+1, 2).

        The origin is the system centre of mass (fixed under zero linear momentum).
        """
        th = self.theta(q)
        e = np.stack([np.cos(th), np.sin(th)], axis=-1)  # (..., n, 2)
        # CoM positions r_i = sum_j k_ij e_j; free end p_0 = r_1 - d_1 e_1.
        r = np.einsum("ij,...jk->...ik", self.K, e)
        p0 = r[..., 0, :] - self.com_offsets[0] * e[..., 0, :]
        steps = self.lengths[:, None] * e
        pts = np.concatenate([p0[..., None, :], p0[..., None, :] + np.cumsum(steps, axis=-2)], axis=-2)
        return pts

    def com_positions(self, q: np.ndarray) -> np.ndarray:
        """Centres of mass r_i about the system CoM, (..., n, 2)."""
        th = self.theta(q)
        e = np.stack([np.cos(th), np.sin(th)], axis=-1)
        return np.einsum("ij,...jk->...ik", self.K, e)

    def reach(self) -> float:
        """An upper bound on the distance of any point of the chain from the system CoM."""
        return float(np.max(np.sum(np.abs(self.K), axis=1) + np.maximum(self.com_offsets, self.lengths - self.com_offsets)))
