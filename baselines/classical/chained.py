"""Open-loop steering of the n-dimensional one-chain form (7.45), chapter section 7.8.1.

    z1dot = v1,  z2dot = v2,  z3dot = z2 v1,  ...,  zndot = z_{n-1} v1.            (7.45)

Three planners, each returning a `Plan` (a list of input segments, local time):

* `plan_sinusoidal` (after [54]): phase 1 steers the base variables (z1, z2) with constant
  inputs over t1; then, for k = 1..n-2, one period T = 2 pi / w of
  v1 = a sin(w t), v2 = b cos(k w t) changes z_{k+2} by

        a^k b T / (k! (2 w)^k)

  and returns z_1..z_{k+1} to their values. The chapter prints a^k b / (k! (2 w)^k)
  (no factor T); `tests/classical/test_classical_chained.py::test_sinusoidal_amplitude_formula`
  checks the corrected formula against `solve_ivp` (see docs/errata.md).
* `plan_piecewise` (multirate, [61]): v1 = (z1f - z10)/T constant, v2 constant on n - 1
  equal subintervals; the n - 1 values solve a linear (triangular) system.
* `plan_polynomial` ([56]): v1 = (z1f - z10)/T constant, v2 = c_0 + c_1 t + ... +
  c_{n-2} t^{n-2}; the coefficients solve M(T) c + m(z0, T) = (z2f, ..., znf). The chapter
  uses v1 = sign(z1f - z10), T = |z1f - z10|: the same path, traversed at another speed
  (the system is driftless, so a plan can be time-scaled without changing its path).

With v1 constant the chain (z2..zn) is linear time-invariant and nilpotent,
w' = v1 S w + e1 v2, so its response to each basis input is computed exactly here (matrix
exponential as a finite sum, Gauss-Legendre quadrature exact for the polynomial
integrands). When z1f = z10 the two linear planners go through an intermediate point
(section 7.8.1), chosen with z1 displaced by `z1_detour` and the other coordinates halfway.

Execution: `sampled_inputs` / `input_sampler` give the per-step *averaged* physical inputs
an open-loop agent replays under zero-order hold. The planners' inputs are analytic on each
segment, so the chained trajectory is computed spectrally rather than by a step-size
controlled integrator: on each piece of a segment, z1 = z10 + int v1, z2 = z20 + int v2 and
z_k = z_k0 + int z_{k-1} v1 (the iterated integrals of (7.45)) are integrated exactly for the
Chebyshev interpolant of each integrand at `CHAIN_NODES` Lobatto points (`spectral`); a piece
is bisected until every integrand and the physical input u = chart.inputs(z, v) are
resolved to ~1e-13 (polynomial and piecewise-constant plans: exact up to rounding, the chain
being polynomial in t). `simulate_plan` integrates a plan and U = int u with `solve_ivp`
(rtol 1e-12): the independent reference the tests compare the spectral result with.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from baselines.classical import spectral

__all__ = [
    "Segment", "Plan", "ChainedChart", "IdentityChart",
    "plan_sinusoidal", "plan_piecewise", "plan_polynomial", "plan", "simulate_plan", "sampled_inputs", "input_sampler",
    "sinusoidal_change", "gauss_legendre_unit", "InputSampler",
]

InputFn = Callable[[float], tuple[float, float]]


@dataclass(frozen=True)
class Segment:
    """Inputs (v1(s), v2(s)) for s in [0, duration) (local time).

    `v` accepts a float or an array of local times (each component then broadcasts to it)."""

    duration: float
    v: InputFn


@dataclass(frozen=True)
class Plan:
    segments: tuple[Segment, ...]
    method: str

    @property
    def duration(self) -> float:
        return float(sum(s.duration for s in self.segments))

    def scaled(self, s: float) -> "Plan":
        """The same path traversed s times slower: v_s(t) = v(t / s) / s on s x duration."""
        segs = tuple(Segment(seg.duration * s, (lambda f: (lambda t: tuple(x / s for x in f(t / s))))(seg.v)) for seg in self.segments)
        return Plan(segs, self.method)


class ChainedChart:
    """A map from a system's (goal-frame) error e to chained coordinates z, and inputs back.

    `to_z(e)` (B, n) -> (B, n); `inputs(z, v)` gives the physical inputs u (..., m) that
    realize chained inputs v at chained state z; `goal_z` the chained image of e = 0.
    """

    n: int = 3

    def to_z(self, e: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def inputs(self, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def goal_z(self) -> np.ndarray:
        return self.to_z(np.zeros((1, self.n)))[0]

    def default_timing(self, method: str) -> dict:
        """Planner keyword defaults suited to this chart (overridable by the agent's kwargs)."""
        return {}


class IdentityChart(ChainedChart):
    """The system already is the chained form (7.45): u = v.

    For n >= 4 the linear planners' excursions scale like |dz_n| / |dz1|^(n-2), so the
    intermediate point is used unless |z1f - z10| >= n - 2, with z1 displaced by n - 1.5:
    from starts in [-1, 1]^n the planned paths then stay within |z| < 10 for piecewise
    (n <= 5) and polynomial (n <= 6) inputs (larger n leave the default arena).
    """

    def __init__(self, n: int) -> None:
        self.n = int(n)

    def default_timing(self, method: str) -> dict:
        if method in ("piecewise", "polynomial") and self.n >= 4:
            return {"min_dz1": self.n - 2.0, "z1_detour": self.n - 1.5}
        return {}

    def to_z(self, e):
        return np.asarray(e, dtype=float)

    def inputs(self, z, v):
        return np.asarray(v, dtype=float)


# ----- exact response of the chain with constant v1 ----------------------------------------
@functools.lru_cache(maxsize=8)
def gauss_legendre_unit(nodes: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, 1], computed once per node count (read-only)."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    x.flags.writeable = w.flags.writeable = False
    return x, w


def _phi(a: float, t: float, dim: int) -> np.ndarray:
    """exp(a S t) for the lower shift S of size dim (nilpotent: a finite sum)."""
    out = np.eye(dim)
    term = np.eye(dim)
    S = np.eye(dim, k=-1)
    for k in range(1, dim):
        term = term @ S * (a * t / k)
        out = out + term
    return out


def _chain_response(
    a: float, T: float, w0: np.ndarray, basis: Sequence[Callable[[np.ndarray], np.ndarray]], breaks: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """w(T) = Phi(T) w0 + M c for v2 = sum_j c_j basis_j(t), w = (z2..zn), v1 = a.

    Returns (free response, M). `breaks` are the points in [0, T] where a basis function may
    jump; quadrature runs on each smooth piece (exact for polynomials up to degree 47).
    """
    dim = w0.shape[0]
    free = _phi(a, T, dim) @ w0
    xs, ws = gauss_legendre_unit()
    pts = sorted(set([0.0, T, *[b for b in breaks if 0.0 < b < T]]))
    lo, hi = np.array(pts[:-1])[:, None], np.array(pts[1:])[:, None]
    s = (lo + (hi - lo) * xs).ravel()  # the nodes of every smooth piece
    wq = ((hi - lo) * ws).ravel()
    # exp(aS(T - s)) e1 = ((a (T - s))^k / k!)_k, built as _phi's recursion builds it
    col = np.empty((dim, s.shape[0]))
    col[0] = 1.0
    for k in range(1, dim):
        col[k] = col[k - 1] * (a * (T - s) / k)
    B = np.stack([np.broadcast_to(np.asarray(f(s), dtype=float), s.shape) for f in basis], axis=-1)
    return free, col @ (wq[:, None] * B)


def _constant(v1: float, v2: float) -> InputFn:
    return lambda t: (v1, v2)


def _leg_polynomial(z0: np.ndarray, zf: np.ndarray, T: float) -> list[Segment]:
    n = z0.shape[0]
    a = (zf[0] - z0[0]) / T
    basis = [(lambda j: lambda t: np.asarray(t, dtype=float) ** j)(j) for j in range(n - 1)]
    free, M = _chain_response(a, T, z0[1:], basis, [])
    c = np.linalg.solve(M, zf[1:] - free)
    return [Segment(T, lambda t, c=c, a=a: (a, np.polyval(c[::-1], t)))]


def _leg_piecewise(z0: np.ndarray, zf: np.ndarray, T: float) -> list[Segment]:
    n = z0.shape[0]
    a = (zf[0] - z0[0]) / T
    d = T / (n - 1)
    basis = [(lambda k: lambda t: ((np.asarray(t) >= k * d) & (np.asarray(t) < (k + 1) * d)).astype(float))(k) for k in range(n - 1)]
    free, M = _chain_response(a, T, z0[1:], basis, [k * d for k in range(1, n - 1)])
    c = np.linalg.solve(M, zf[1:] - free)
    return [Segment(d, _constant(a, float(ck))) for ck in c]


def _intermediate(z0: np.ndarray, zf: np.ndarray, detour: float) -> np.ndarray:
    zi = 0.5 * (z0 + zf)
    zi[0] = 0.5 * (z0[0] + zf[0]) + detour
    return zi


def _linear_plan(leg, method: str, z0, zf, T: float, min_dz1: float, z1_detour: float) -> Plan:
    z0 = np.asarray(z0, dtype=float)
    zf = np.asarray(zf, dtype=float)
    if z0.shape[0] < 2:
        raise ValueError("the chained form needs n >= 2")
    if abs(zf[0] - z0[0]) >= min_dz1:
        return Plan(tuple(leg(z0, zf, T)), method)
    if z1_detour <= min_dz1:
        raise ValueError(f"z1_detour must exceed min_dz1 so that both legs move z1, got {z1_detour} <= {min_dz1}")
    zi = _intermediate(z0, zf, z1_detour)
    return Plan(tuple(leg(z0, zi, T / 2) + leg(zi, zf, T / 2)), method)


def plan_polynomial(z0, zf, T: float = 6.0, min_dz1: float = 0.5, z1_detour: float = 0.75) -> Plan:
    """Polynomial inputs (section 7.8.1); via an intermediate point if |z1f - z10| < min_dz1."""
    return _linear_plan(_leg_polynomial, "polynomial", z0, zf, T, min_dz1, z1_detour)


def plan_piecewise(z0, zf, T: float = 6.0, min_dz1: float = 0.5, z1_detour: float = 0.75) -> Plan:
    """Piecewise-constant inputs on n - 1 subintervals (section 7.8.1); intermediate point as above."""
    return _linear_plan(_leg_piecewise, "piecewise", z0, zf, T, min_dz1, z1_detour)


def sinusoidal_change(a: float, b: float, k: int, w: float) -> float:
    """Change of z_{k+2} over one period T = 2 pi / w of v1 = a sin(w t), v2 = b cos(k w t)."""
    T = 2.0 * math.pi / w
    return a**k * b * T / (math.factorial(k) * (2.0 * w) ** k)


def _integrate(z0: np.ndarray, seg: Segment) -> np.ndarray:
    """z at the end of one segment (the spectral chain `_chain_interval`)."""
    return _chain_interval(seg, 0.0, seg.duration, z0)[-1].Z[-1].copy()


def plan_sinusoidal(z0, zf, t1: float = 2.0, T: float = 4.0) -> Plan:
    """Sinusoidal steering (section 7.8.1): phase 1 over t1, then one period T per z_3..z_n."""
    z0 = np.asarray(z0, dtype=float)
    zf = np.asarray(zf, dtype=float)
    n = z0.shape[0]
    w = 2.0 * math.pi / T
    segs = [Segment(t1, _constant((zf[0] - z0[0]) / t1, (zf[1] - z0[1]) / t1))]
    z = _integrate(z0, segs[0]) if n > 2 else z0
    for k in range(1, n - 1):
        delta = zf[k + 1] - z[k + 1]
        # balanced amplitudes |a| = |b|: the smallest peak input for this change
        a = (abs(delta) * math.factorial(k) * (2.0 * w) ** k / T) ** (1.0 / (k + 1))
        b = math.copysign(a, delta) if a > 0 else 0.0
        seg = Segment(T, lambda t, a=a, b=b, k=k: (a * np.sin(w * t), b * np.cos(k * w * t)))
        segs.append(seg)
        if k < n - 2:  # the state after the last period is not needed (a third of the cost for n = 4)
            z = _integrate(z, seg)
    return Plan(tuple(segs), "sinusoidal")


PLANNERS = {"sinusoidal": plan_sinusoidal, "piecewise": plan_piecewise, "polynomial": plan_polynomial}


def plan(method: str, z0, zf, **timing) -> Plan:
    if method not in PLANNERS:
        raise ValueError(f"method must be one of {sorted(PLANNERS)}, got {method!r}")
    return PLANNERS[method](z0, zf, **timing)


# ----- execution ----------------------------------------------------------------------------
def simulate_plan(p: Plan, z0, chart: ChainedChart | None = None, dense: bool = False):
    """Integrate the chained form under plan p with solve_ivp (rtol 1e-12).

    Also integrates U(t) = int_0^t u ds with u = chart.inputs(z, v) the physical inputs,
    so that per-step averages are exact. Returns (times, z, U) at segment ends, or the
    list of dense solutions per segment when dense=True.
    """
    z = np.asarray(z0, dtype=float)
    n = z.shape[0]
    chart = chart if chart is not None else IdentityChart(n)
    m = np.asarray(chart.inputs(z[None], np.zeros((1, 2)))).shape[-1]
    state = np.concatenate([z, np.zeros(m)])
    sols, t0 = [], 0.0
    for seg in p.segments:

        def rhs(t, s, seg=seg):
            v1, v2 = seg.v(t)
            zz = s[:n]
            dz = np.empty(n + m)
            dz[0] = v1
            dz[1] = v2
            dz[2:n] = zz[1:-1] * v1
            dz[n:] = chart.inputs(zz[None], np.array([[v1, v2]]))[0]
            return dz

        sol = solve_ivp(rhs, (0.0, seg.duration), state, method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)
        sols.append((t0, seg.duration, sol.sol))
        state = sol.y[:, -1]
        t0 += seg.duration
    if dense:
        return sols
    return state[:n], state[n:]


# ----- the chained trajectory, spectrally -----------------------------------------------------
#: Chebyshev-Lobatto nodes per piece of a plan segment (`spectral.lobatto`).
CHAIN_NODES = 64
#: A piece whose trajectory or physical inputs are not resolved (`spectral.resolved`) is
#: bisected, down to 1 / 2^MAX_BISECTIONS of its segment, and at most MAX_PIECES pieces per
#: plan: beyond that (a plan that runs into a singularity of the chart) the last pieces are
#: used as they are; the agent rejects the plan if its inputs are not finite.
MAX_BISECTIONS = 12
MAX_PIECES = 2048
#: Grid points per vectorized evaluation of the antiderivatives in `input_sampler`.
_CHUNK = 4096


@dataclass(frozen=True)
class _Piece:
    """The chained trajectory on [a, a + h] of one segment (local time) at the Lobatto nodes."""

    segment: int
    a: float
    h: float
    depth: int
    z0: np.ndarray  # (n,) z at the start of the piece
    Z: np.ndarray  # (N, n) z at the nodes
    V: np.ndarray  # (N, 2) v at the nodes


def _chain_piece(seg: Segment, index: int, a: float, h: float, z0: np.ndarray, depth: int, L: spectral.Lobatto) -> tuple[_Piece, bool]:
    """The chained form (7.45) on one piece: z1 = z10 + int v1, z2 = z20 + int v2,
    z_k = z_k0 + int z_{k-1} v1 (k >= 3), each integral of the Chebyshev interpolant of its
    integrand (exact for polynomial integrands of degree < N); returns the piece and whether
    every integrand is resolved."""
    n = z0.shape[0]
    s = a + 0.5 * h * (L.x + 1.0)
    V = np.empty((L.N, 2))
    V[:, 0], V[:, 1] = seg.v(s)  # (broadcasts constant inputs)
    Z = np.empty((L.N, n))
    half = 0.5 * h
    Z[:, :2] = z0[:2] + half * (L.cum @ V)
    for k in range(2, n):
        Z[:, k] = z0[k] + half * (L.cum @ (Z[:, k - 1] * V[:, 0]))
    # the integrands (v1, v2, z_2 v1, ..., z_{n-1} v1); each z is the integral of one of them
    ok = spectral.resolved(L, np.concatenate([V, Z[:, 1:-1] * V[:, :1]], axis=1))
    return _Piece(index, a, h, depth, z0, Z, V), ok


def _chain_interval(seg: Segment, a: float, h: float, z0: np.ndarray, index: int = 0, depth: int = 0, budget: list[int] | None = None) -> list[_Piece]:
    """The chained trajectory on [a, a + h] of a segment from z(a) = z0, as resolved pieces in
    time order (bisecting where needed; `budget` = [pieces left] shared by one plan)."""
    L = spectral.lobatto(CHAIN_NODES)
    budget = budget if budget is not None else [MAX_PIECES]
    out: list[_Piece] = []
    todo = [(a, h, depth)]
    z = np.asarray(z0, dtype=float)
    while todo:
        lo, w, d = todo.pop()
        pc, ok = _chain_piece(seg, index, lo, w, z, d, L)
        if not ok and d < MAX_BISECTIONS and budget[0] > 0:
            budget[0] -= 1
            todo += [(lo + 0.5 * w, 0.5 * w, d + 1), (lo, 0.5 * w, d + 1)]  # first half next
            continue
        out.append(pc)
        z = pc.Z[-1]
    return out


def _chain_pieces(p: Plan, z0, budget: list[int]) -> list[_Piece]:
    z = np.asarray(z0, dtype=float)
    out: list[_Piece] = []
    for j, seg in enumerate(p.segments):
        out += _chain_interval(seg, 0.0, seg.duration, z, j, 0, budget)
        z = out[-1].Z[-1]
    return out


def sampled_inputs(p: Plan, z0, chart: ChainedChart, dt: float) -> np.ndarray:
    """The physical inputs averaged over each control period [k dt, (k+1) dt): (K, m).

    Averaging keeps every input's integral exact at the sample instants (for the unicycle
    z1 = theta is then exact at every step); the remaining zero-order-hold error is O(dt^2)
    per step in the coupled coordinates.

    The chained trajectory is computed piecewise spectrally (module docstring) and the
    physical input u = chart.inputs(z, v) evaluated at the pieces' nodes in one batched call
    of the chart (more only where a piece must be bisected); U = int u is the exact
    antiderivative of u's interpolant on each piece (continuous across pieces and across
    the segment ends, where the inputs may jump), and each average is a difference of U
    (`tests/classical/test_classical_chained.py` checks the result against solve_ivp of the integral).
    The last period is averaged over dt with u = 0 after the plan.
    """
    return input_sampler(p, z0, chart)(dt, 1.0)


def _refine_inputs(
    p: Plan, chart: ChainedChart, todo: list[_Piece], budget: list[int], tol: float, known: np.ndarray | None = None
) -> list[tuple[_Piece, np.ndarray]]:
    """Pieces of p's chained trajectory with the physical inputs u = chart.inputs(z, v) at
    their nodes ((N, m) each), bisected until u is resolved to `tol` as well (z on the halves
    of a piece is its resolved interpolant there, v is evaluated afresh); in time order.
    `known`: u at the nodes of `todo` if already computed ((len(todo), N, m))."""
    L = spectral.lobatto(CHAIN_NODES)
    done: list[tuple[_Piece, np.ndarray]] = []
    while todo:
        if known is not None:
            u, known = known, None
        else:  # one batched call of the chart for every pending piece
            u = np.asarray(chart.inputs(np.concatenate([pc.Z for pc in todo]), np.concatenate([pc.V for pc in todo])), dtype=float)
            u = u.reshape(len(todo), L.N, -1)
        ok = spectral.resolved_each(L, u, tol, max(tol, spectral.PLATEAU_TOL))
        nxt: list[_Piece] = []
        for pc, up, good in zip(todo, u, ok):
            if good or pc.depth >= MAX_BISECTIONS or budget[0] <= 0:
                done.append((pc, up))
                continue
            budget[0] -= 1
            # the trajectory is resolved on pc: its interpolant gives z on the halves
            seg = p.segments[pc.segment]
            for side, Zh in enumerate(L.halves @ pc.Z):
                a = pc.a + 0.5 * pc.h * side
                s = a + 0.25 * pc.h * (L.x + 1.0)
                V = np.empty((L.N, 2))
                V[:, 0], V[:, 1] = seg.v(s)
                nxt.append(_Piece(pc.segment, a, 0.5 * pc.h, pc.depth + 1, Zh[0].copy(), Zh, V))
        todo = nxt
    done.sort(key=lambda d: (d[0].segment, d[0].a))
    return done


def _input_pieces(p: Plan, z0, chart: ChainedChart) -> list[tuple[_Piece, np.ndarray]]:
    """`_refine_inputs` from the chained trajectory of p, to `spectral.TAIL_TOL`."""
    budget = [MAX_PIECES]
    return _refine_inputs(p, chart, _chain_pieces(p, z0, budget), budget, spectral.TAIL_TOL)


#: Tolerance of `InputSampler.estimate` (relative, as `spectral.TAIL_TOL`).
ESTIMATE_TOL = 1e-6


class InputSampler:
    """sampler(dt, s): `sampled_inputs` of p time-scaled by s (`Plan.scaled`), from one trajectory.

    The system is driftless and the chart's input map linear in v, so the scaled plan's
    physical inputs are u_s(t) = u(t / s) / s and their average over [k dt, (k+1) dt) is
    (U(t_{k+1} / s) - U(t_k / s)) / dt with U the integral of u: the chained trajectory of
    the unscaled plan serves every time scale (the open-loop agents try several).

    `estimate(dt, s)` gives the same averages with u resolved only to ESTIMATE_TOL (~1e-6
    relative): enough to reject a plan whose time scale is hopeless (a start near a chart
    singularity, |z| ~ 1e8, where u carries rounding noise no bisection removes) without
    bisecting it to the limit. Refining is resumed from the estimate's pieces, so a sampler
    used both ways computes what a sampler used only at full accuracy computes (a piece that
    fails the loose test fails the strict one).
    """

    def __init__(self, p: Plan, z0, chart: ChainedChart) -> None:
        self.plan, self.chart = p, chart
        self._budget = [MAX_PIECES]
        self._chain = _chain_pieces(p, z0, self._budget)
        self._rough: list | None = None
        self._exact: Callable[[float, float], np.ndarray] | None = None

    def _estimated(self) -> list:
        """[pieces with u resolved to ESTIMATE_TOL, their sampler (built when first used)]."""
        if self._rough is None:
            self._rough = [_refine_inputs(self.plan, self.chart, self._chain, self._budget, ESTIMATE_TOL), None]
        return self._rough

    def estimate(self, dt: float, s: float = 1.0) -> np.ndarray:
        if self._exact is not None:
            return self._exact(dt, s)
        rough = self._estimated()
        if rough[1] is None:
            rough[1] = _sampler(self.plan, rough[0])
        return rough[1](dt, s)

    def estimate_peak(self) -> np.ndarray:
        """max |u| over the nodes (m,), inputs resolved to ESTIMATE_TOL: (about) a bound on
        every per-period average at every time scale s (which is the peak / s)."""
        done = self._exact_pieces if self._exact is not None else self._estimated()[0]
        return np.max(np.abs(np.concatenate([u for _, u in done])), axis=0)

    def __call__(self, dt: float, s: float = 1.0) -> np.ndarray:
        if self._exact is None:
            if self._rough is not None:  # resume from the estimate's pieces (and their u)
                rough = self._rough[0]
                done = _refine_inputs(self.plan, self.chart, [pc for pc, _ in rough], self._budget, spectral.TAIL_TOL, np.stack([u for _, u in rough]))
            else:
                done = _refine_inputs(self.plan, self.chart, self._chain, self._budget, spectral.TAIL_TOL)
            self._exact, self._exact_pieces = _sampler(self.plan, done), done
            self._rough = None
        return self._exact(dt, s)


def input_sampler(p: Plan, z0, chart: ChainedChart) -> InputSampler:
    """The `InputSampler` of plan p from z0 through chart (one chained trajectory)."""
    return InputSampler(p, z0, chart)


def _sampler(p: Plan, done: list[tuple[_Piece, np.ndarray]]) -> Callable[[float, float], np.ndarray]:
    """The per-period averages of the inputs at the nodes of `done` (`InputSampler`)."""
    L = spectral.lobatto(CHAIN_NODES)
    seg_t0 = np.concatenate([[0.0], np.cumsum([seg.duration for seg in p.segments])])
    starts = np.array([seg_t0[pc.segment] + pc.a for pc, _ in done])
    widths = np.array([pc.h for pc, _ in done])
    # Chebyshev coefficients of U(t) - U(piece start) per piece, and U at the piece starts
    A = np.stack([0.5 * pc.h * (L.anti @ up) for pc, up in done])  # (P, N+1, m)
    U0 = np.concatenate([np.zeros((1, A.shape[-1])), np.cumsum(A.sum(axis=1), axis=0)[:-1]])  # T_k(1) = 1
    total = p.duration
    P = len(done)
    A.flags.writeable = False

    def sample(dt: float, s: float = 1.0) -> np.ndarray:
        h = dt / s  # one control period in the unscaled plan's time
        K = int(math.ceil(total / h - 1e-9))
        g = np.minimum(np.arange(K + 1) * h, total)
        piece = np.clip(np.searchsorted(starts, g, side="right") - 1, 0, P - 1)
        x = np.clip(2.0 * (g - starts[piece]) / widths[piece] - 1.0, -1.0, 1.0)
        Ul = np.empty((K + 1, A.shape[-1]))
        bounds = np.searchsorted(piece, np.arange(P + 1))  # piece is nondecreasing along g
        for c0 in range(0, K + 1, _CHUNK):  # bounded memory for long (time-scaled) plans
            c1 = min(c0 + _CHUNK, K + 1)
            T = spectral.vander_t(x[c0:c1], L.N)  # (N+1, c)
            for j in range(piece[c0], piece[c1 - 1] + 1):
                lo, hi = max(bounds[j], c0), min(bounds[j + 1], c1)
                if lo < hi:
                    Ul[lo:hi] = (A[j].T @ T[:, lo - c0 : hi - c0]).T
        # U(g_{k+1}) - U(g_k), with the piece offsets apart (0 within a piece)
        return ((U0[piece[1:]] - U0[piece[:-1]]) + (Ul[1:] - Ul[:-1])) / dt

    return sample
