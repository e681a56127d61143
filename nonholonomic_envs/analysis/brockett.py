"""Stabilizability: Brockett's necessary condition and the Kalman rank of the linearization.

Section 7.3.3.

* Brockett (Theorem 4): if xdot = phi(x, u) admits a C^1 static feedback making x_e
  asymptotically stable, the image of (x, u) -> phi(x, u) contains a neighbourhood of 0
  (every x near x_e being an equilibrium candidate: the map near (x_e, u_e)).
  For driftless systems with g_j(x_e) linearly independent, this is satisfied iff m = n
  (first remark after the theorem); if rank G(x_e) < m the theorem does not decide it this
  way. The obstruction is preserved under dynamic extension (second remark), which decides
  the second-order models (7.43) / the dynamic unicycle of section 7.7. Otherwise, with
  drift, a full-rank Jacobian of (x, u) -> f(x) + G(x) u at (x_e, u_e) shows the condition
  holds (open mapping); a rank-deficient one leaves it undecided here.
* Kalman rank (7.18) of the approximate linearization (7.19) at (x_e, u_e):
  A = d(f + G u_e)/dx (x_e), B = G(x_e); rank [B, AB, ..., A^{n-1} B].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from nonholonomic_envs.analysis.filtration import generators
from nonholonomic_envs.analysis.lie import FieldJets

__all__ = ["BrockettResult", "brockett", "linearization", "kalman_rank", "KalmanResult"]


@dataclass
class BrockettResult:
    """satisfied: True (necessary condition holds), False (violated: no C^1 static
    stabilizer of x_e exists), None (not decided by these arguments)."""

    satisfied: bool | None
    reason: str
    point: list[float]
    rank_G: int
    n: int
    m: int

    @property
    def verdict(self) -> str:
        if self.satisfied is None:
            return "undecided"
        return "satisfied" if self.satisfied else "violated: no C^1 static feedback can asymptotically stabilize this point"

    def to_dict(self) -> dict:
        return {"satisfied": self.satisfied, "verdict": self.verdict, "reason": self.reason, "point": self.point, "rank_G": self.rank_G}


def _values(target, x_e: np.ndarray):
    gens = generators(target)
    fj = FieldJets(gens.fields, gens.q, x_e, max_length=2)
    vals = [fj.value(j) for j in range(len(gens.fields))]
    jacs = [fj.derivative(j) for j in range(len(gens.fields))]
    if gens.has_drift:
        return gens, vals[0], jacs[0], np.array(vals[1:]).T, jacs[1:]
    return gens, np.zeros(gens.n), np.zeros((gens.n, gens.n)), np.array(vals).T, jacs


def _point(gens, x_e) -> np.ndarray:
    x = np.zeros(gens.n) if x_e is None else np.asarray(x_e, dtype=float).reshape(-1)
    if x.shape != (gens.n,) or not np.all(np.isfinite(x)):
        raise ValueError(f"x_e must be {gens.n} finite numbers, got {x_e!r}")
    return x


def brockett(target, x_e: Sequence[float] | None = None, u_e: Sequence[float] | None = None) -> BrockettResult:
    """Brockett's necessary condition for C^1 static stabilizability of x_e (default: 0)."""
    gens = generators(target)
    x = _point(gens, x_e)
    u = np.zeros(gens.m) if u_e is None else np.asarray(u_e, dtype=float).reshape(-1)
    gens, f0, Jf, B, Jg = _values(gens, x)
    n, m = gens.n, gens.m
    rank_G = int(np.linalg.matrix_rank(B, tol=1e-9 * max(1.0, np.abs(B).max(initial=0.0))))
    residual = f0 + B @ u
    if np.linalg.norm(residual) > 1e-9 * max(1.0, np.linalg.norm(f0)):
        return BrockettResult(
            None,
            f"x_e is not an equilibrium for u_e (|f + G u_e| = {np.linalg.norm(residual):.3g}); stabilization of a point needs one",
            x.tolist(),
            rank_G,
            n,
            m,
        )
    if not gens.has_drift:
        if rank_G == m:
            if m == n:
                return BrockettResult(True, "driftless with m = n independent fields at x_e: G(x_e) u covers a neighbourhood of 0", x.tolist(), rank_G, n, m)
            return BrockettResult(
                False,
                f"driftless with g_1..g_m independent at x_e and m = {m} < n = {n}: a covector a with a^T G(x_e) = 0 stays "
                "nearly annihilating for x near x_e, so eps*d with a^T d != 0 is never G(x) u and the image of (x, u) -> G(x) u "
                "contains no neighbourhood of 0 (Theorem 4 and the first remark after it, section 7.3.3; Proposition 3)",
                x.tolist(),
                rank_G,
                n,
                m,
            )
        return BrockettResult(
            None,
            f"the fields are dependent at x_e (rank G = {rank_G} < m = {m}): Theorem 4 is not decided by the independence argument here",
            x.tolist(),
            rank_G,
            n,
            m,
        )
    kin = _kinematic_model(gens.system)
    if kin is not None:
        k = brockett(kin, x[: kin.n])
        if k.satisfied is False:
            return BrockettResult(
                False,
                f"dynamic extension of {type(kin).__name__}, whose kinematic model violates the condition; the obstruction is "
                "preserved under dynamic extension (section 7.3.3) and under the computed-torque feedback (7.42), which "
                "leaves the image of (x, u) -> f + G u unchanged",
                x.tolist(),
                rank_G,
                n,
                m,
            )
    # Jacobian of (x, u) -> f(x) + G(x) u at (x_e, u_e)
    Jx = Jf + sum(u[j] * Jg[j] for j in range(m))
    J = np.hstack([Jx, B])
    if np.linalg.matrix_rank(J) == n:
        return BrockettResult(
            True, "the map (x, u) -> f(x) + G(x) u is a submersion at (x_e, u_e): its image contains a neighbourhood of 0", x.tolist(), rank_G, n, m
        )
    return BrockettResult(None, "with drift and a rank-deficient Jacobian of (x, u) -> f + G u, this test does not decide Theorem 4", x.tolist(), rank_G, n, m)


def _kinematic_model(system):
    """The kinematic model a system with drift is the dynamic extension of, if it says so:
    `dynamic_extension_of` (a System class, the analysis examples) or a second-order /
    reduced dynamic model wrapping its kinematic `system` (systems.second_order, (7.43))."""
    if system is None:
        return None
    base = getattr(system, "dynamic_extension_of", None)
    if base is not None:
        return base()
    try:
        from nonholonomic_envs.systems.second_order import SecondOrder
    except ImportError:  # pragma: no cover - older trees
        return None
    if isinstance(system, SecondOrder):
        return system.system
    return None


def linearization(target, x_e: Sequence[float] | None = None, u_e: Sequence[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A_e, B_e) of the approximate linearization (7.19) at (x_e, u_e)."""
    gens = generators(target)
    x = _point(gens, x_e)
    u = np.zeros(gens.m) if u_e is None else np.asarray(u_e, dtype=float).reshape(-1)
    gens, f0, Jf, B, Jg = _values(gens, x)
    A = Jf + sum(u[j] * Jg[j] for j in range(gens.m))
    return A, B


@dataclass
class KalmanResult:
    rank: int
    n: int
    controllable: bool
    uncontrollable_modes: int

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def kalman_rank(target, x_e: Sequence[float] | None = None, u_e: Sequence[float] | None = None) -> KalmanResult:
    """rank [B AB ... A^{n-1}B] (7.18) of the linearization at (x_e, u_e)."""
    A, B = linearization(target, x_e, u_e)
    n = A.shape[0]
    blocks = [B]
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    C = np.hstack(blocks)
    r = int(np.linalg.matrix_rank(C, tol=1e-9 * max(1.0, np.abs(C).max(initial=0.0))))
    return KalmanResult(rank=r, n=n, controllable=r == n, uncontrollable_modes=n - r)
