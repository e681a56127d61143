"""Shortest forward-only paths of bounded curvature (Dubins, Amer. J. Math. 79, 1957).

The six words LSL, RSR, LSR, RSL, RLR, LRL in the closed form of Shkel & Lumelsky (2001);
every candidate is integrated in closed form (`parking.integrate_segments`) and kept only if it
ends at the goal, so a wrong branch of a formula can never be returned (the shortest valid one
is). `tests/classical/test_classical_trailer_parking.py` compares the length with a brute-force search.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["dubins_segments"]

TWO_PI = 2.0 * math.pi


def _mod(a: float) -> float:
    return a % TWO_PI


def _candidates(alpha: float, beta: float, d: float) -> list[tuple[str, tuple[float, float, float]]]:
    sa, sb, ca, cb = math.sin(alpha), math.sin(beta), math.cos(alpha), math.cos(beta)
    cab = math.cos(alpha - beta)
    out = []
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)  # LSL
    if p2 >= 0:
        tmp = math.atan2(cb - ca, d + sa - sb)
        out.append(("LSL", (_mod(-alpha + tmp), math.sqrt(p2), _mod(beta - tmp))))
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)  # RSR
    if p2 >= 0:
        tmp = math.atan2(ca - cb, d - sa + sb)
        out.append(("RSR", (_mod(alpha - tmp), math.sqrt(p2), _mod(-beta + tmp))))
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)  # LSR
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out.append(("LSR", (_mod(-alpha + tmp), p, _mod(-_mod(beta) + tmp))))
    p2 = -2 + d * d + 2 * cab - 2 * d * (sa + sb)  # RSL
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out.append(("RSL", (_mod(alpha - tmp), p, _mod(beta - tmp))))
    tmp = (6.0 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8.0  # RLR
    if abs(tmp) <= 1:
        p = _mod(TWO_PI - math.acos(tmp))
        t = _mod(alpha - math.atan2(ca - cb, d - sa + sb) + p / 2.0)
        out.append(("RLR", (t, p, _mod(alpha - beta - t + p))))
    tmp = (6.0 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8.0  # LRL
    if abs(tmp) <= 1:
        p = _mod(TWO_PI - math.acos(tmp))
        t = _mod(-alpha - math.atan2(ca - cb, d + sa - sb) + p / 2.0)
        out.append(("LRL", (t, p, _mod(_mod(beta) - alpha - t + p))))
    return out


def dubins_segments(start, goal, R: float, tol: float = 1e-7) -> list[tuple[int, float]]:
    """The shortest forward path [(turn, s)] (turn +1 left, -1 right, 0 straight; s >= 0 m)
    from pose `start` to pose `goal` (x, y, theta) with turning radius R.

    Raises RuntimeError if no candidate reaches the goal (not expected: some word always does).
    """
    from baselines.classical.parking import end_pose

    x0, y0, t0 = (float(v) for v in start)
    x1, y1, t1 = (float(v) for v in goal)
    dx, dy = x1 - x0, y1 - y0
    d = math.hypot(dx, dy) / R
    th = math.atan2(dy, dx) if d > 0 else 0.0
    alpha, beta = _mod(t0 - th), _mod(t1 - th)
    cands = []
    for word, lens in _candidates(alpha, beta, d):
        segs = [(_TURN[c], R * v) for c, v in zip(word, lens)]
        total = sum(s for _, s in segs)
        if total < math.inf:  # (a NaN or infinite length is never the shortest)
            cands.append((total, segs))
    # the shortest candidate that ends at the goal; checking in order of length and stopping
    # at the first that does integrates ~1 word instead of all six (the stable sort keeps the
    # earliest word among equal lengths, as a scan with a strict < does)
    for _, segs in sorted(cands, key=lambda c: c[0]):
        ex, ey, eth = end_pose(x0, y0, t0, segs, R)
        err = max(abs(ex - x1), abs(ey - y1), abs(math.remainder(eth - t1, TWO_PI)))
        if err < tol * max(1.0, R):
            return [(t, s) for t, s in segs if s > 1e-12]
    raise RuntimeError("no Dubins word reaches the goal")


_TURN = {"L": 1, "R": -1, "S": 0}


def steady_state_radius(lengths, l_max_angle: float) -> float:
    """The smallest car turning radius R whose steady circular motion keeps every trailer's
    joint angle <= l_max_angle: with r_0 = R, r_i = sqrt(r_{i-1}^2 - l_i^2) (axle i's circle),
    the steady joint angle is beta_i = asin(l_i / r_{i-1}); found by bisection."""
    lengths = np.asarray(lengths, dtype=float)

    def ok(R: float) -> bool:
        r = R
        for li in lengths:
            if li >= r or math.asin(li / r) > l_max_angle:
                return False
            r = math.sqrt(r * r - li * li)
        return True

    lo, hi = 0.0, 1.0 + float(np.sum(lengths)) * 10
    if lengths.size == 0:
        return 0.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi
