"""Leaderboard metrics, as pure functions of recorded batched trajectories.

A rollout of B episodes over a fixed horizon of T control steps (period dt) records
    t (T+1,)            the sample times k dt,
    q (B, T+1, n)       the true configuration (state) at each sample,
    e (B, T+1, n)       the goal-frame error system.relative(q, goal),
    u (B, T, m)         the agent's input on [t_k, t_k+1) after clipping to the bounds,
    alive (B, T+1)      False from the step at which an episode ended (out of bounds,
                        singular configuration, numerical fault, non-finite action): the state
                        is then frozen and the episode counts as a failure at every tolerance.
Inputs are held constant over each period (zero-order hold), so the integrals below are exact
sums. Nothing here knows about agents or envs beyond a `System` for the constraint residual.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from nonholonomic_envs.systems.base import wrap_angle

__all__ = [
    "within_tolerance",
    "time_to_tolerance",
    "control_effort",
    "path_length",
    "motion_reversals",
    "peak_input",
    "constraint_residual",
    "quantile",
]


def within_tolerance(e: np.ndarray, angle_mask: Sequence[bool], pos_tol: float, ang_tol: float) -> np.ndarray:
    """(...,) bool: |linear part of e|_2 < pos_tol and max |angle part of e| < ang_tol.

    The same test as the tasks' `is_success` (envs/tasks.py), at any tolerance.
    """
    e = np.asarray(e, dtype=float)
    mask = np.asarray(angle_mask, dtype=bool)
    ok = np.sqrt(np.sum(np.square(e[..., ~mask]), axis=-1)) < pos_tol
    if mask.any():
        ok = ok & (np.max(np.abs(e[..., mask]), axis=-1) < ang_tol)
    return ok


def time_to_tolerance(ok: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(B,) first time from which `ok` (B, T+1) holds at every later sample; inf if never.

    "Enter and stay": an episode that enters the tolerance and leaves it again counts from its
    last entry; one that is outside at the horizon gets inf.
    """
    ok = np.asarray(ok, dtype=bool)
    # stay[b, k] = ok[b, k:] all True
    stay = np.flip(np.logical_and.accumulate(np.flip(ok, axis=-1), axis=-1), axis=-1)
    first = np.argmax(stay, axis=-1)
    return np.where(stay[..., -1], np.asarray(t, dtype=float)[first], np.inf)


def control_effort(u: np.ndarray, dt: float) -> np.ndarray:
    """(B,) integral of |u|_2^2 dt over the episode (exact for zero-order-hold inputs)."""
    return np.sum(np.square(np.asarray(u, dtype=float)), axis=(-2, -1)) * dt


def path_length(points: np.ndarray) -> np.ndarray:
    """(B,) length of the polyline through `points` (B, T+1, d) (e.g. the wheel contact point).

    For the unicycle's exact zero-order-hold flow the samples lie on circular arcs; the chord
    sum underestimates an arc by a relative (w dt)^2 / 24, below 1e-3 for |w| dt < 0.15.
    """
    p = np.asarray(points, dtype=float)
    return np.sum(np.linalg.norm(np.diff(p, axis=-2), axis=-1), axis=-1)


def motion_reversals(v: np.ndarray, deadband: float) -> np.ndarray:
    """(B,) number of sign changes of the driving velocity v (B, T) (cusps of the path).

    Samples with |v| <= deadband carry no sign (a stop is not a reversal); a reversal is
    counted each time the sign of the next sample outside the deadband differs from the last.
    """
    v = np.asarray(v, dtype=float)
    s = np.where(v > deadband, 1, np.where(v < -deadband, -1, 0))
    # carry the last nonzero sign forward, then count changes between consecutive nonzeros
    k = np.arange(v.shape[-1])
    idx = np.maximum.accumulate(np.where(s != 0, k, -1), axis=-1)
    filled = np.where(idx >= 0, np.take_along_axis(s, np.maximum(idx, 0), axis=-1), 0)
    prev = np.concatenate([np.zeros(v.shape[:-1] + (1,), dtype=int), filled[..., :-1]], axis=-1)
    return np.sum((s != 0) & (prev != 0) & (s != prev), axis=-1)


def peak_input(u: np.ndarray) -> np.ndarray:
    """(B,) max over the episode of |u_k|_2."""
    u = np.asarray(u, dtype=float)
    if u.shape[-2] == 0:
        return np.zeros(u.shape[:-2])
    return np.max(np.linalg.norm(u, axis=-1), axis=-1)


def constraint_residual(system, q: np.ndarray, dt: float, alive: np.ndarray | None = None) -> np.ndarray:
    """(B,) max over steps of |A(q_mid)^T (q_{k+1} - q_k) / dt|_inf on the realised motion.

    The configuration is finite-differenced (angle increments wrapped) and the Pfaffian
    constraints (7.2) are evaluated at the midpoint q_mid = q_k + (q_{k+1} - q_k) / 2 with
    `system.constraint_residual`. For a motion that satisfies the constraints this is zero up
    to the O(dt^2) error of the midpoint rule (exactly zero for the unicycle's circular arcs,
    whose chord points along the mean heading); a slipping motion gives O(|qdot|). Steps after
    an episode ended (alive False at k + 1) are ignored.
    """
    q = np.asarray(q, dtype=float)
    n = system.n
    qc = q[..., :n]  # configuration part (dynamic envs append velocities)
    dq = np.diff(qc, axis=-2)
    mask = np.asarray(system.angle_mask, dtype=bool)[:n]
    if mask.any():
        dq[..., mask] = wrap_angle(dq[..., mask])
    q_mid = qc[..., :-1, :] + 0.5 * dq
    r = np.asarray(system.constraint_residual(q_mid, dq / dt), dtype=float)
    if alive is not None:
        r = np.where(np.asarray(alive, dtype=bool)[..., 1:], r, 0.0)
    if r.shape[-1] == 0:
        return np.zeros(r.shape[:-1])
    return np.max(r, axis=-1)


def quantile(x: np.ndarray, p: float) -> float:
    """The p-quantile of x (linear interpolation); inf entries are allowed (failures)."""
    x = np.sort(np.asarray(x, dtype=float).ravel())
    if x.size == 0:
        return float("nan")
    pos = p * (x.size - 1)
    lo, hi = int(np.floor(pos)), int(np.ceil(pos))
    if lo == hi or x[lo] == x[hi]:
        return float(x[lo])
    if not np.isfinite(x[hi]):
        # interpolating towards inf: the quantile is inf unless it falls exactly on x[lo]
        return float("inf")
    return float(x[lo] + (pos - lo) * (x[hi] - x[lo]))
