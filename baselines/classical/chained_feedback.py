"""Feedback stabilizers of the n-dimensional chained form (7.45), section 7.8.3.

    z1dot = v1,  z2dot = v2,  z_i dot = z_{i-1} v1  (i = 3..n).                  (7.45)

Both laws act on chained coordinates z = phi(e) given by a `ChainedChart` and return the
physical inputs u = chart.inputs(z, v), so one implementation serves the chained-form env
itself and every system with a chained chart (the unicycle, the rear-wheel car, ...).

* `samson_chained_law`: smooth time-varying, Samson type (refs. [65, 71]):
      v1 = -k1 z1 + c |(z2, ..., zn)| sin(w t),
      v2 = -sum_{i=2..n} k_i s_i z_i,   s_i = |v1| (i even), v1 (i odd).
  In the time tau' = int |v1| dt the chain (z2, sigma z3, z4, sigma z5, ...) (sigma = sign v1)
  is linear with characteristic polynomial s^{n-1} + k2 s^{n-2} + ... + kn, chosen Hurwitz:
  (s + p)^{n-1}. Convergence is slow (algebraic), as for every smooth time-varying law.
* `sigma_exponential_law`: nonsmooth exponential law, Astolfi's sigma-process (1996), a
  stand-in for the exponential controller of ref. [74]: v1 = -k z1 and, in
  xi_2 = z2, xi_i = z_i / z1^(i-2) (i >= 3), the chain is *linear time-invariant*,
      xi_i dot = -k xi_{i-1} + k (i - 2) xi_i,
  so v2 = -K xi with K placed by Ackermann's formula gives exponential convergence of z.
  Needs z1 != 0: an episode starting with |z1| < z1_min first drives z1 to z1_min
  (v1 = 2 k z1_min sign(z1), v2 = 0), then switches for good.
"""

from __future__ import annotations

import math

import numpy as np

from baselines.agents import EnvConstants
from baselines.classical.base import ClassicalAgent
from baselines.classical.chained import ChainedChart

__all__ = ["samson_chained_law", "sigma_gains", "sigma_exponential_law", "ChainedSamsonAgent", "SigmaExponentialAgent", "hurwitz_gains"]


def hurwitz_gains(n: int, p: float) -> np.ndarray:
    """Coefficients (k2, ..., kn) of (s + p)^{n-1} = s^{n-1} + k2 s^{n-2} + ... + kn."""
    return np.array([math.comb(n - 1, j) * p ** j for j in range(1, n)], dtype=float)


def samson_chained_law(z: np.ndarray, t: np.ndarray, k1: float, gains: np.ndarray, c: float, w: float) -> np.ndarray:
    """Samson-type time-varying law for (7.45), batched: z (B, n), t (B,) -> v (B, 2)."""
    n = z.shape[-1]
    rho = np.linalg.norm(z[..., 1:], axis=-1)
    v1 = -k1 * z[..., 0] + c * rho * np.sin(w * t)
    v2 = np.zeros_like(v1)
    for i in range(2, n + 1):  # chapter indices z_2..z_n
        s = np.abs(v1) if i % 2 == 0 else v1
        v2 = v2 - gains[i - 2] * s * z[..., i - 1]
    return np.stack([v1, v2], axis=-1)


def sigma_gains(n: int, k: float, poles: np.ndarray) -> np.ndarray:
    """Ackermann gains K (n-1,) for the xi-chain A = k (bidiagonal), B = e1, closed loop A - B K."""
    m = n - 1
    A = np.zeros((m, m))
    for r in range(1, m):  # xi_{r+2} dot = -k xi_{r+1} + k r xi_{r+2}
        A[r, r - 1] = -k
        A[r, r] = k * r
    B = np.zeros((m, 1))
    B[0, 0] = 1.0
    C = np.hstack([np.linalg.matrix_power(A, j) @ B for j in range(m)])
    coeffs = np.poly(poles)  # s^m + a1 s^{m-1} + ... + am
    pA = sum(c * np.linalg.matrix_power(A, m - j) for j, c in enumerate(coeffs))
    last = np.zeros((1, m))
    last[0, -1] = 1.0
    return (last @ np.linalg.solve(C, pA))[0]


def sigma_exponential_law(z: np.ndarray, k: float, K: np.ndarray) -> np.ndarray:
    """v1 = -k z1, v2 = -K xi with xi = (z2, z3/z1, ..., zn/z1^(n-2)); z1 must be nonzero."""
    n = z.shape[-1]
    z1 = z[..., 0]
    safe = np.where(np.abs(z1) > 1e-300, z1, 1e-300)
    xi = [z[..., 1]] + [z[..., i] / safe ** (i - 1) for i in range(2, n)]
    v2 = -sum(K[j] * xi[j] for j in range(n - 1))
    return np.stack([-k * z1, v2], axis=-1)


class ChainedSamsonAgent(ClassicalAgent):
    """Smooth time-varying feedback, Samson type, for the n-dim chained form (refs. [65, 71]).

    `samson_chained_law` with k1 = 2, c = 6, w = 2 rad/s and (k2..kn) the coefficients of
    (s + 2)^{n-1} (n = 4: (6, 12, 8)); the constants of the original papers are not
    verified. The clock t is the agent's own, reset on episode_start. Slow (algebraic)
    convergence. Saturation: the inputs are scaled down together (`base.scale_to_bounds`).
    """

    name = "samson"

    def __init__(self, constants: EnvConstants, chart: ChainedChart, k1: float = 2.0, c: float = 6.0, w: float = 2.0, pole: float = 2.0) -> None:
        super().__init__(constants)
        self.chart = chart
        self.k1, self.c, self.w = float(k1), float(c), float(w)
        self.gains = hurwitz_gains(chart.n, pole)

    def control(self, e, t):
        z = self.chart.to_z(e)
        return self.chart.inputs(z, samson_chained_law(z, t, self.k1, self.gains, self.c, self.w))


class SigmaExponentialAgent(ClassicalAgent):
    """Exponential nonsmooth feedback of the chained form by a sigma-process (Astolfi 1996).

    v1 = -k z1, v2 = -K xi (see `sigma_exponential_law`), k = 1, closed-loop poles of the
    xi-chain at -2, -2.5, -3, ... (n = 3: v2 = -(5.5 z2 - 10.5 z3/z1)); a stand-in for the
    exponential law of chapter ref. [74], not its exact form. Discontinuous at z1 = 0.
    The open-loop xi-chain has the unstable modes 0, k, ..., (n-2) k, so a large initial
    xi makes huge transients; hence each episode first (a) brings z2 to 0 with v1 = 0 (nothing
    else moves; dead-beat), then (b) moves z1 (v2 = 0, an exactly predictable free motion) to
    the nearest |z1*| >= z1_min = 0.3 from which every xi_i starts below xi_max (1 for n <= 4,
    0.25 for n >= 5) and the closed loop, predicted exactly (linear xi-chain), keeps
    max_i |z_i| below peak_max = 8 (the default arena is |z_i| <= 10), then applies the law for
    good. Without (a) the z2 the start comes with feeds the unstable chain: for n = 5 the
    transient reached |z2| ~ 26 and 4 (earlier 5) of 16 seeded starts left the arena.
    Exponential, with large inputs; saturation scales the inputs down together, i.e. slows
    the motion along the same path. Measured on ChainedForm-v0 (u_max = (2, 2), dt = 0.05,
    starts in [-1, 1]^n, seeds 100-115): n = 5: 16/16 with |e| < 1e-3 after 40 s (peak
    |z| 8.1); n = 6: 16/16 after 60 s (peak 8.0); n = 7: 14/16, two leave the arena (peak
    10.2: no target meets peak_max; other pole sets tried, incl. LQR, do not fix it). So the
    law is registered for n <= 6; n = 3, 4: |e| < 1e-3 after 20 s as before.
    """

    name = "exponential"

    def __init__(
        self,
        constants: EnvConstants,
        chart: ChainedChart,
        k: float = 1.0,
        poles: tuple[float, ...] | None = None,
        z1_min: float = 0.3,
        xi_max: float | None = None,
        peak_max: float = 8.0,
    ) -> None:
        super().__init__(constants)
        self.chart = chart
        n = chart.n
        self.k = float(k)
        self.poles = np.asarray(poles if poles is not None else [-2.0 - 0.5 * j for j in range(n - 1)], dtype=float)
        if self.poles.shape != (n - 1,) or np.any(self.poles >= 0):
            raise ValueError(f"poles must be {n - 1} negative numbers, got {self.poles.tolist()}")
        self.K = sigma_gains(n, self.k, self.poles)
        self.z1_min = float(z1_min)
        self.xi_max = float(xi_max) if xi_max is not None else (1.0 if n <= 4 else 0.25)
        self.peak_max = float(peak_max)
        # closed-loop xi-chain A - B K, for the exact peak prediction of `_pre_target`
        m = n - 1
        A = np.zeros((m, m))
        for r in range(1, m):
            A[r, r - 1], A[r, r] = -self.k, self.k * r
        from scipy.linalg import expm

        self._pred_h = 0.02 / self.k
        self._pred_steps = int(12.0 / (self.k * self._pred_h))
        self._phi_step = expm((A - np.eye(m)[:, :1] @ self.K[None]) * self._pred_h)
        self.mode = np.zeros(0, dtype=np.int64)  # 0: new episode, 3: z2 -> 0, 1: moving z1 to the target, 2: exponential
        self.target = np.zeros(0)
        self.direction = np.zeros(0)
        self.z2_tol = 1e-6

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.mode = np.zeros(n_envs, dtype=np.int64)
        self.target = np.zeros(n_envs)
        self.direction = np.zeros(n_envs)

    def reset_envs(self, mask):
        super().reset_envs(mask)
        self.mode[mask] = 0

    def update(self, e, t):
        z = self.chart.to_z(e)
        z1 = z[:, 0]
        self.mode[(self.mode == 0) & (np.abs(z[:, 1]) >= self.z2_tol)] = 3
        new = (self.mode == 0) | ((self.mode == 3) & (np.abs(z[:, 1]) < self.z2_tol))
        if new.any():
            self.target[new] = self._pre_target(z[new])
            self.direction[new] = np.sign(self.target[new] - z1[new])
            self.mode[new] = np.where(np.abs(z1[new] - self.target[new]) < 1e-12, 2, 1)
        self.mode = np.where((self.mode == 1) & (self.direction * (z1 - self.target) >= 0), 2, self.mode)

    def _pre_target(self, z: np.ndarray) -> np.ndarray:
        """Where to move z1 (with v2 = 0) before the law starts, per row of z (B, n).

        Moving z1 by d with v2 = 0 is exact: z_i -> sum_{j=2..i} z_j d^(i-j)/(i-j)! (the free
        orbit of (7.45)). From z1* on, the closed loop is predictable too: z1 = z1* e^(-k t),
        xi(t) = exp((A - B K) t) xi(0) and z_i = xi_i z1^(i-2). Among candidate targets
        |z1*| in [z1_min, 6] the first one (closest to z1) is taken with every xi_i(0) below
        xi_max and the predicted peak of max_i |z_i| over the free orbit and the closed loop
        below `peak_max`; else the candidate with the smallest predicted peak. Staying put is
        allowed if |z1| >= z1_min and both conditions hold.
        """
        n = z.shape[1]
        grid = np.concatenate([np.linspace(self.z1_min, 6.0, 120), -np.linspace(self.z1_min, 6.0, 120)])
        out = np.empty(z.shape[0])
        frac = np.linspace(0.0, 1.0, 21)
        rows = []
        for row in z:
            cands = np.concatenate([[row[0]] if abs(row[0]) >= self.z1_min else [], grid])
            d = cands - row[0]
            zs = np.empty((cands.shape[0], n))
            zs[:, 0] = cands
            peak = np.maximum(np.abs(cands), np.abs(row[0]))
            for i in range(2, n + 1):
                zs[:, i - 1] = sum(row[j - 1] * d ** (i - j) / math.factorial(i - j) for j in range(2, i + 1))
                dd = d[:, None] * frac[None, :]  # along the free orbit
                along = sum(row[j - 1] * dd ** (i - j) / math.factorial(i - j) for j in range(2, i + 1))
                peak = np.maximum(peak, np.max(np.abs(along), axis=-1))
            xi = np.stack([zs[:, 1]] + [zs[:, i] / cands ** (i - 1) for i in range(2, n)], axis=-1)
            worst = np.max(np.abs(xi[:, 1:]), axis=-1) if n > 2 else np.zeros_like(cands)
            rows.append((cands, d, xi, worst, peak))
        if not rows:
            return out
        # the closed-loop predictions of every row's candidates in one batch
        sizes = [len(r[0]) for r in rows]
        loop_peaks = np.split(self._closed_loop_peak(np.concatenate([r[0] for r in rows]), np.concatenate([r[2] for r in rows])), np.cumsum(sizes)[:-1])
        for r, ((cands, d, xi, worst, peak), loop_peak) in enumerate(zip(rows, loop_peaks)):
            peak = np.maximum(peak, loop_peak)
            ok = (worst < self.xi_max) & (peak < self.peak_max)
            if ok.any():
                idx = np.flatnonzero(ok)
                out[r] = cands[idx[np.argmin(np.abs(d[idx]))]]
            else:
                out[r] = cands[np.argmin(np.maximum(peak / self.peak_max, worst / self.xi_max))]
        return out

    def _closed_loop_peak(self, z1: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """max over t of max_i |z_i(t)| under the law from (z1, xi) (C,), (C, n-1): exact LTI prediction."""
        Phi = self._phi_step
        x = xi.T.copy()  # (n-1, C)
        n = xi.shape[1] + 1
        powers = np.arange(0, n - 1)[:, None]
        peak = np.max(np.abs(x) * np.abs(z1)[None, :] ** powers, axis=0)
        decay = np.exp(-self.k * self._pred_h)
        s = z1.copy()
        for _ in range(self._pred_steps):
            x = Phi @ x
            s = s * decay
            zi = np.abs(x) * np.abs(s)[None, :] ** powers
            peak = np.maximum(peak, np.max(zi, axis=0))
        return peak

    def control(self, e, t):
        z = self.chart.to_z(e)
        v = sigma_exponential_law(z, self.k, self.K)
        flat = self.mode == 3
        if flat.any():  # z2 -> 0 first (dead-beat, v1 = 0: nothing else moves)
            v[flat, 0] = 0.0
            v[flat, 1] = np.clip(-z[flat, 1] / self.dt, -2.0 * self.k, 2.0 * self.k)
        pre = self.mode == 1
        if pre.any():
            # move z1 to the target at the rate 2 k (|target| + 1), without overshoot
            rate = 2.0 * self.k * (np.abs(self.target[pre]) + 1.0)
            v[pre, 0] = np.clip((self.target[pre] - z[pre, 0]) / self.dt, -rate, rate)
            v[pre, 1] = 0.0
        return self.chart.inputs(z, v)
