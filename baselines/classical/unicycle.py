"""Feedback stabilizers of the kinematic unicycle (7.26), chapter section 7.8.3 / 7.8.4.

Every law acts on the goal-frame error e = (x, y, theta) read from the Unicycle-v0
observation: the unicycle is invariant under planar rigid motions, so the error pose obeys
(7.26) with the same inputs and the goal is the origin for every goal pose q_f.

Chained coordinates (section 7.8.2, globally defined for the unicycle):

    z1 = theta,  z2 = x cos(theta) + y sin(theta),  z3 = x sin(theta) - y cos(theta),
    u1 = v2 + z3 v1,  u2 = v1   giving   z1dot = v1,  z2dot = v2,  z3dot = z2 v1.

Brockett's obstruction (Proposition 3 of section 7.8) rules out a smooth static law; each
law below is time-varying (`samson`, the near-goal phase of `hybrid`), discontinuous
(`polar`, `canudas`) or switching (`rtr`). The law functions (`*_law`) are pure and
batched; the agents add per-env state (clock, mode, stage) and input scaling.

Saturation: every agent returns u / max(1, max_i |u_i| / u_max_i) (see
`base.scale_to_bounds`): a time reparametrization for this driftless system, so the static
laws keep their closed-loop path and only slow down when a bound is hit.
"""

from __future__ import annotations

import numpy as np

from baselines.agents import EnvConstants
from baselines.classical.base import ClassicalAgent, wrap

__all__ = [
    "to_chained", "from_chained_inputs",
    "samson_law", "homogeneous_law", "polar_law", "canudas_law",
    "SamsonAgent", "HybridAgent", "RTRAgent", "PolarAgent", "CanudasAgent",
]


def to_chained(e: np.ndarray) -> np.ndarray:
    """Chained coordinates z (B, 3) of unicycle poses e (B, 3) (section 7.8.2)."""
    x, y, th = e[..., 0], e[..., 1], e[..., 2]
    c, s = np.cos(th), np.sin(th)
    return np.stack([th, x * c + y * s, x * s - y * c], axis=-1)


def from_chained_inputs(z: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unicycle inputs u = (v2 + z3 v1, v1) from chained-form inputs v (section 7.8.2)."""
    return np.stack([v[..., 1] + z[..., 2] * v[..., 0], v[..., 0]], axis=-1)


# ----- pure laws (batched) ------------------------------------------------------------------
def samson_law(z: np.ndarray, t: np.ndarray, k1: float = 2.0, k2: float = 4.0, k3: float = 2.0, c: float = 3.0, w: float = 1.0) -> np.ndarray:
    """Samson-type smooth time-varying law in chained coordinates, returns v (B, 2).

    v1 = -k1 z1 + c |(z2, z3)| sin(w t),   v2 = -k3 z2 - k2 v1 z3.
    With V = (z2^2 + k2 z3^2) / 2, Vdot = -k3 z2^2 <= 0 for any v1; the time-varying term
    keeps v1 exciting while (z2, z3) != 0, which (by a LaSalle argument) drives z3 to 0.
    """
    rho = np.hypot(z[..., 1], z[..., 2])
    v1 = -k1 * z[..., 0] + c * rho * np.sin(w * t)
    v2 = -k3 * z[..., 1] - k2 * v1 * z[..., 2]
    return np.stack([v1, v2], axis=-1)


def homogeneous_law(z: np.ndarray, t: np.ndarray) -> np.ndarray:
    """M'Closkey-Murray homogeneous time-varying law for the 3-dim chained form, v (B, 2).

    rho = (z1^4 + z2^4 + z3^2)^(1/4),  v1 = -z1 + (z3 / rho) cos t,
    v2 = -z2 + (z3^2 / rho^3) sin t;  v = 0 at rho = 0. Continuous (not Lipschitz at the
    origin) and rho-exponentially stabilizing (M'Closkey & Murray, IEEE TAC 1997).
    """
    rho = (z[..., 0] ** 4 + z[..., 1] ** 4 + z[..., 2] ** 2) ** 0.25
    safe = np.where(rho > 1e-12, rho, 1.0)
    v1 = -z[..., 0] + (z[..., 2] / safe) * np.cos(t)
    v2 = -z[..., 1] + (z[..., 2] ** 2 / safe ** 3) * np.sin(t)
    v = np.stack([v1, v2], axis=-1)
    return np.where((rho > 1e-12)[..., None], v, 0.0)


def polar_law(e: np.ndarray, k1: float = 1.0, k2: float = 2.5, k3: float = 3.0) -> np.ndarray:
    """Aicardi et al. (1995) discontinuous polar-coordinate law, returns u = (v, w) (B, 2).

    rho = |(x, y)|, gamma = wrap(atan2(y, x) - theta + pi) (heading error towards the goal),
    delta = wrap(gamma + theta);
    v = k1 rho cos(gamma),  w = k2 gamma + k1 (sin(gamma) cos(gamma) / gamma)(gamma + k3 delta).
    V = (rho^2 + gamma^2 + k3 delta^2)/2 gives Vdot = -k1 cos^2(gamma) rho^2 - k2 gamma^2.
    """
    x, y, th = e[..., 0], e[..., 1], e[..., 2]
    rho = np.hypot(x, y)
    gamma = wrap(np.arctan2(y, x) - th + np.pi)
    delta = wrap(gamma + th)
    sinc = np.sinc(gamma / np.pi)  # sin(gamma)/gamma, = 1 at 0
    v = k1 * rho * np.cos(gamma)
    w = k2 * gamma + k1 * sinc * np.cos(gamma) * (gamma + k3 * delta)
    u = np.stack([v, w], axis=-1)
    return np.where((rho > 1e-12)[..., None], u, 0.0)


def _h(psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """h(psi) = psi / sin(psi) and h'(psi), accurate near psi = 0."""
    s = np.sin(psi)
    small = np.abs(psi) < 1e-4
    safe_s = np.where(small, 1.0, s)
    h = np.where(small, 1.0 + psi ** 2 / 6.0, psi / safe_s)
    dh = np.where(small, psi / 3.0, (s - psi * np.cos(psi)) / safe_s ** 2)
    return h, dh


def canudas_law(e: np.ndarray, k1: float = 1.0, k2: float = 2.0) -> np.ndarray:
    """Canudas de Wit-Sordalen type law along circles tangent to the goal heading, u (B, 2).

    The circle through the origin tangent to the x axis and through (x, y) has tangent
    direction theta_d = wrap(2 atan2(y, x)) = 2 atan(y / x) at (x, y) and arc length to the
    origin a = theta_d (x^2 + y^2) / (2 y) = x theta_d / sin(theta_d) (the second form is
    smooth at y = 0). With alpha = wrap(theta - theta_d), b1 = grad(a).(cos, sin),
    b2 = grad(theta_d).(cos, sin):
        v = -k1 b1 a,   w = b2 v - k2 alpha,
    so adot = -k1 b1^2 a and alphadot = -k2 alpha: exponential convergence, discontinuous on
    the y axis (theta_d = +-pi, where both half circles are equally short).
    """
    x, y, th = e[..., 0], e[..., 1], e[..., 2]
    r2 = x * x + y * y
    ok = r2 > 1e-24
    safe_r2 = np.where(ok, r2, 1.0)
    theta_d = wrap(2.0 * np.arctan2(y, x))
    h, dh = _h(theta_d)
    dtd_dx, dtd_dy = -2.0 * y / safe_r2, 2.0 * x / safe_r2
    a = x * h
    da_dx = h + x * dh * dtd_dx
    da_dy = x * dh * dtd_dy
    c, s = np.cos(th), np.sin(th)
    b1 = da_dx * c + da_dy * s
    b2 = dtd_dx * c + dtd_dy * s
    alpha = wrap(th - theta_d)
    v = -k1 * b1 * a
    w = b2 * v - k2 * alpha
    u = np.stack([v, w], axis=-1)
    # at the origin only the heading is left: rotate it home
    return np.where(ok[..., None], u, np.stack([np.zeros_like(th), -k2 * wrap(th)], axis=-1))


# ----- agents ---------------------------------------------------------------------------------
class SamsonAgent(ClassicalAgent):
    """Smooth time-varying feedback, Samson-type (chapter ref. [65], section 7.8.3).

    v1 = -k1 z1 + c |(z2, z3)| sin(w t), v2 = -k3 z2 - k2 v1 z3 in chained coordinates;
    gains k1=2, k2=4, k3=2, c=3, w=1 rad/s (the exact constants of [65] are not verified:
    the structure is Samson's). t is the agent's clock since the episode start.
    Convergence is slow and algebraic (error ~ t^-1/2, not monotone): the chapter's
    "poor convergence" of Fig. 7.13. Measured in Unicycle-v0 (dt = 0.05, u_max = (2, 4)) from
    case I: |e| = 0.090 at 20 s, 0.056 at 60 s; from random starts |e| < 0.3 after 40 s.
    Saturated, the inputs are scaled down together (a slow-down; the time-varying term then
    advances faster relative to the motion, which leaves the Lyapunov decrease intact).
    """

    name = "samson"

    def __init__(self, constants: EnvConstants, k1: float = 2.0, k2: float = 4.0, k3: float = 2.0, c: float = 3.0, w: float = 1.0) -> None:
        super().__init__(constants)
        self.gains = dict(k1=k1, k2=k2, k3=k3, c=c, w=w)

    def control(self, e, t):
        z = to_chained(e)
        return from_chained_inputs(z, samson_law(z, t, **self.gains))


class HybridAgent(ClassicalAgent):
    """Hybrid feedback in the spirit of chapter ref. [70]: static far, time-varying near.

    Far from the goal (|e| >= r_in = 0.2) the static polar law (`polar_law`, smooth away from
    the goal); near it (|e| < r_in) the homogeneous time-varying law of M'Closkey-Murray in
    chained coordinates, which converges rho-exponentially; back to the polar law only if
    |e| > r_out = 0.4 (hysteresis, so noise cannot make it chatter). The switching logic of
    [70] itself is not reproduced: this is an agent with the same idea. Measured in
    Unicycle-v0 (dt = 0.05, u_max = (2, 4)) from the chapter's cases: |e| = 8e-3 at 20 s,
    6e-5 at 60 s; from random starts |e| < 0.05 after 20 s. Per-env mode, reset on episode_start.
    Saturation: uniform scaling of the inputs (a slow-down).
    """

    name = "hybrid"

    def __init__(self, constants: EnvConstants, r_in: float = 0.2, r_out: float = 0.4, polar_gains: tuple[float, float, float] = (1.0, 2.5, 3.0)) -> None:
        super().__init__(constants)
        if not 0 < r_in < r_out:
            raise ValueError(f"need 0 < r_in < r_out, got r_in={r_in}, r_out={r_out}")
        self.r_in, self.r_out, self.polar_gains = float(r_in), float(r_out), tuple(polar_gains)
        self.near = np.zeros(0, dtype=bool)

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.near = np.zeros(n_envs, dtype=bool)

    def reset_envs(self, mask):
        super().reset_envs(mask)
        self.near[mask] = False

    def update(self, e, t):
        r = np.linalg.norm(e, axis=-1)
        self.near = np.where(self.near, r <= self.r_out, r < self.r_in)

    def control(self, e, t):
        z = to_chained(e)
        u_near = from_chained_inputs(z, homogeneous_law(z, t))
        u_far = polar_law(e, *self.polar_gains)
        return np.where(self.near[:, None], u_near, u_far)


class RTRAgent(ClassicalAgent):
    """Rotate-translate-rotate switching feedback of section 7.8.3 (after chapter ref. [63]).

    Three equilibrium manifolds stabilized in turn (goal at the origin of the goal frame):
      1. u = (0, k_theta wrap(theta* - theta)) with theta* = atan((y_f - y0)/(x_f - x0)),
         computed once from the first observation of the episode;
      2. u = (k_p e_l, 0) with the SIGNED longitudinal error
         e_l = (x_f - x) cos(theta) + (y_f - y) sin(theta);
      3. u = (0, k_theta wrap(theta_f - theta)).
    The chapter prints u1 = -k_p e_p with the unsigned distance e_p, which drives away from
    the goal whenever it lies ahead (case I); see docs/errata.md. Since theta* is the
    direction of an undirected line (atan, not atan2), stage 2 drives forwards or backwards
    as the sign of e_l says. Stages switch when |wrap(theta* - theta)| < tol_theta, resp.
    |e_l| < tol_p; gains k_theta = 2, k_p = 1, tolerances 1e-3. The final position error is
    about (distance travelled) x tol_theta, and any disturbance of a variable not
    controlled in the current stage is never corrected (the weakness the chapter notes).
    Measured: |e| = 3.2e-3 (case I), 3.1e-3 (case II) after 20 s; < 0.02 from random starts.
    Saturation: only one input is active at a time, so scaling equals clipping: the
    exponential approaches become constant-rate near the start of each stage.
    `signed=False` gives the law as printed (u1 = -k_p e_p), kept for the errata test.
    """

    name = "rtr"

    def __init__(self, constants: EnvConstants, k_theta: float = 2.0, k_p: float = 1.0, tol_theta: float = 1e-3, tol_p: float = 1e-3,
                 signed: bool = True) -> None:
        super().__init__(constants)
        self.signed = bool(signed)
        self.k_theta, self.k_p, self.tol_theta, self.tol_p = float(k_theta), float(k_p), float(tol_theta), float(tol_p)
        self.stage = np.zeros(0, dtype=np.int64)
        self.theta_star = np.zeros(0)

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.stage = np.zeros(n_envs, dtype=np.int64)
        self.theta_star = np.zeros(n_envs)

    def reset_envs(self, mask):
        super().reset_envs(mask)
        self.stage[mask] = 0

    def update(self, e, t):
        x, y, th = e[:, 0], e[:, 1], e[:, 2]
        new = self.stage == 0
        if new.any():
            # goal (x_f, y_f) = (0, 0): theta* = atan(y0 / x0), pi/2 on the vertical line
            x0, y0 = x[new], y[new]
            self.theta_star[new] = np.where(np.abs(x0) > 1e-12, np.arctan(y0 / np.where(np.abs(x0) > 1e-12, x0, 1.0)), np.pi / 2)
            at_goal = np.hypot(x0, y0) < self.tol_p
            self.stage[new] = np.where(at_goal, 3, 1)
        e_th1 = wrap(self.theta_star - th)
        e_l = -x * np.cos(th) - y * np.sin(th)
        # advance stages (a stage may be skipped within one step if already satisfied)
        self.stage = np.where((self.stage == 1) & (np.abs(e_th1) < self.tol_theta), 2, self.stage)
        dist = np.abs(e_l) if self.signed else np.hypot(x, y)
        self.stage = np.where((self.stage == 2) & (dist < self.tol_p), 3, self.stage)

    def control(self, e, t):
        x, y, th = e[:, 0], e[:, 1], e[:, 2]
        e_th1 = wrap(self.theta_star - th)
        e_l = -x * np.cos(th) - y * np.sin(th)
        u = np.zeros((e.shape[0], 2))
        s1, s2, s3 = self.stage == 1, self.stage == 2, self.stage == 3
        u[s1, 1] = self.k_theta * e_th1[s1]
        if self.signed:
            u[s2, 0] = self.k_p * e_l[s2]
        else:  # as printed in section 7.8.3: -k_p e_p with e_p the (unsigned) distance
            u[s2, 0] = -self.k_p * np.hypot(x[s2], y[s2])
        u[s3, 1] = self.k_theta * wrap(-th[s3])
        return u


class PolarAgent(ClassicalAgent):
    """Discontinuous polar-coordinate feedback of Aicardi, Casalino, Bicchi & Balestrino (1995).

    v = k1 rho cos(gamma), w = k2 gamma + k1 (sin(gamma) cos(gamma)/gamma)(gamma + k3 delta)
    (see `polar_law`); k1=1, k2=2.5, k3=3. Static and discontinuous only at the goal, where
    the polar chart is singular (so Brockett's obstruction does not apply); converges
    exponentially (|e| < 1e-6 at 20 s in Unicycle-v0 from the chapter's cases and random
    starts). The unsaturated peak |w| is 5-7 rad/s
    from the chapter's cases; with u_max = (2, 4) the inputs are scaled down together, which
    leaves the closed-loop path unchanged and stretches time.
    """

    name = "polar"

    def __init__(self, constants: EnvConstants, k1: float = 1.0, k2: float = 2.5, k3: float = 3.0) -> None:
        super().__init__(constants)
        self.gains = (k1, k2, k3)

    def control(self, e, t):
        return polar_law(e, *self.gains)


class CanudasAgent(ClassicalAgent):
    """Exponential discontinuous feedback of Canudas de Wit-Sordalen type (chapter ref. [64]).

    Drives the unicycle along the circle through the goal tangent to the goal heading:
    v = -k1 b1 a, w = b2 v - k2 alpha (see `canudas_law`), k1=1, k2=2. The arc length a and
    the heading error alpha both decay exponentially; the law is discontinuous on the
    goal-frame y axis. The construction follows Canudas de Wit & Sordalen (1992); the exact
    form of their law is not verified, hence "type". Measured in Unicycle-v0 (dt = 0.05,
    u_max = (2, 4)): |e| < 1e-6 at 20 s from the chapter's cases and random starts.
    Saturation: uniform input scaling.
    """

    name = "canudas"

    def __init__(self, constants: EnvConstants, k1: float = 1.0, k2: float = 2.0) -> None:
        super().__init__(constants)
        self.gains = (k1, k2)

    def control(self, e, t):
        return canudas_law(e, *self.gains)
