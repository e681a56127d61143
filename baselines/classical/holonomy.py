"""The holonomy-angle method (chapter sections 7.8.2 and 7.8.4): reconfigure by a cyclic motion.

PPR robot under the weighted pseudoinverse (7.37). In task coordinates (p_x, p_y, q3):

    p_x dot = u1,  p_y dot = u2,  q3 dot = alpha (-s3 u1 + c3 u2),  alpha = l / (w^2 + l^2).

Along a side of a square in the end-effector plane only one of u1, u2 acts, so each side is
integrable in closed form (section 7.8.2): moving p_x by d multiplies tan(q3/2) by
exp(-alpha d); moving p_y by d multiplies tan(q3/2 + pi/4) by exp(alpha d). Composing the four
sides gives the holonomy angle (7.49) of the square of side Delta; for l = w = 1 this is
eq. (7.50) with the coefficient (1 + 2 e^{-Delta/2} - e^{-Delta}) (the chapter prints e^{Delta};
see docs/errata.md). `ppr_side` solves the holonomy equation gamma(Delta) = q3f - q30 by
bracketing and Brent's method on this exact map and returns the root of smallest |Delta|
over counter-clockwise and clockwise squares (the chapter uses the counter-clockwise one).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from baselines.agents import EnvConstants
from baselines.classical.base import ClassicalAgent, wrap
from baselines.classical.chained import gauss_legendre_unit
from nonholonomic_envs.envs.observation import encoded_dim

__all__ = ["ppr_alpha", "ppr_square_q3", "ppr_holonomy", "ppr_side", "HolonomyPPRAgent"]


def ppr_alpha(l: float, w: float) -> float:
    return l / (w * w + l * l)


def _scale_tan(q: float, factor: float, shift: float) -> float:
    """q -> the angle q' with tan((q' + shift)/2) = factor * tan((q + shift)/2), on q's branch.

    Along a side (q + shift)/2 never crosses an odd multiple of pi/2 (the side's ODE has its
    equilibria there), so the branch of the half angle is kept.
    """
    a = 0.5 * (q + shift)
    k = round(a / math.pi)
    a0 = a - k * math.pi
    return 2.0 * (math.atan(factor * math.tan(a0)) + k * math.pi) - shift


def ppr_square_q3(q3: float, delta: float, alpha: float, heading: float = 0.0, ccw: bool = True) -> float:
    """q3 after one square cycle of side delta of the end effector (section 7.8.2).

    The square starts at the current end-effector position; its first side points along
    `heading` (ccw: first along heading, then heading + 90 deg, back, down; cw: the other
    way round). delta > 0: the square lies on the left of the first side, right-above the
    start for heading = 0 (the chapter's convention); delta < 0: mirrored.
    """
    q = q3 - heading  # in the square's frame the model is the same (rotation invariance)
    ex, ey = math.exp(-alpha * delta), math.exp(alpha * delta)
    x_side = lambda q, f: _scale_tan(q, f, 0.0)  # noqa: E731
    y_side = lambda q, f: _scale_tan(q, f, math.pi / 2)  # noqa: E731
    if ccw:
        q = y_side(x_side(q, ex), ey)
        q = y_side(x_side(q, 1.0 / ex), 1.0 / ey)
    else:
        q = x_side(y_side(q, ey), ex)
        q = x_side(y_side(q, 1.0 / ey), 1.0 / ex)
    return q + heading


def ppr_holonomy(q3: float, delta: float, alpha: float, heading: float = 0.0, ccw: bool = True) -> float:
    """The holonomy angle (7.49) of the square: q3 after the cycle minus q3 before."""
    return ppr_square_q3(q3, delta, alpha, heading, ccw) - q3


def _scale_tan_array(q: np.ndarray, factor: np.ndarray, shift: float) -> np.ndarray:
    """`_scale_tan` elementwise on arrays (numpy's tan/atan: equal to math's to rounding)."""
    a = 0.5 * (q + shift)
    k = np.round(a / math.pi)  # half to even, as round()
    a0 = a - k * math.pi
    return 2.0 * (np.arctan(factor * np.tan(a0)) + k * math.pi) - shift


def _ppr_holonomy_grid(q3: float, deltas: np.ndarray, alpha: float, heading: float, ccw: bool) -> np.ndarray:
    """`ppr_holonomy` on an array of sides, batched; values within rounding of the scalar map."""
    q = np.full(deltas.shape, q3 - heading)
    ex, ey = np.exp(-alpha * deltas), np.exp(alpha * deltas)
    if ccw:
        q = _scale_tan_array(_scale_tan_array(q, ex, 0.0), ey, math.pi / 2)
        q = _scale_tan_array(_scale_tan_array(q, 1.0 / ex, 0.0), 1.0 / ey, math.pi / 2)
    else:
        q = _scale_tan_array(_scale_tan_array(q, ey, math.pi / 2), ex, 0.0)
        q = _scale_tan_array(_scale_tan_array(q, 1.0 / ey, math.pi / 2), 1.0 / ex, 0.0)
    return q + heading - q3


def ppr_side(q3: float, gamma: float, alpha: float, heading: float = 0.0, delta_max: float = 4.0, ccw: bool | None = None) -> tuple[float, bool]:
    """Side delta (and orientation) of the square with holonomy gamma from q3; smallest |delta|.

    ccw=None tries both orientations. Raises ValueError if no |delta| <= delta_max works.
    The bracketing grid is evaluated batched; where the batched value is within 1e-9 of 0 the
    exact scalar map is used instead, so the signs, hence the brackets and the roots (Brent's
    method on the scalar map), are those of a point-by-point evaluation.
    """
    best: tuple[float, bool] | None = None
    grid = np.linspace(-delta_max, delta_max, 801)
    for orient in ((True, False) if ccw is None else (ccw,)):
        f = _ppr_holonomy_grid(q3, grid, alpha, heading, orient) - gamma
        for i in np.flatnonzero(~(np.abs(f) >= 1e-9)):  # near 0 (or not finite): exact
            f[i] = ppr_holonomy(q3, float(grid[i]), alpha, heading, orient) - gamma
        for i in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) <= 0):
            if f[i] == 0.0 and f[i + 1] == 0.0:
                continue
            d = brentq(lambda x: ppr_holonomy(q3, x, alpha, heading, orient) - gamma, grid[i], grid[i + 1], xtol=1e-14)
            if best is None or abs(d) < abs(best[0]):
                best = (float(d), orient)
    if best is None:
        raise ValueError(f"no square of side |delta| <= {delta_max} gives the holonomy {gamma:.4g} rad from q3 = {q3:.4g}")
    return best


class HolonomyPPRAgent(ClassicalAgent):
    """Holonomy-angle reconfiguration of the PPR robot (section 7.8.2), for PPR-v0 (7.37).

    Works in the goal frame of the observation (e = the configuration relative to q_f, itself
    a PPR configuration; goal e = 0, end effector at (l, 0)). The action, however, is the
    end-effector velocity in the world frame, and the observation does not carry the goal's
    orientation q_f3; so the agent first identifies it: the goal-frame end-effector position
    p_e = (e1 + l cos e3, e2 + l sin e3) moves by exactly R(q_f3)^T u dt under any input u, so
    one probe step u = (probe_speed, 0) gives q_f3 = -atan2(dp_e). Stages per env:
      0. the probe step;
      1. if the end effector is not at the goal's position, move it there in a straight line
         (speed `approach_speed`, exact arrival; q3 drifts meanwhile);
      2. from the q3 measured then, solve the holonomy equation for the square side Delta
         (`ppr_side`, exact closed form) and replay the chapter's piecewise-constant cycle
         u = +-4 Delta / T along one axis at a time, T = `period` (4 s as in the chapter),
         stretched if 4 |Delta| / T would exceed u_max (each side's duration is rounded up
         to whole control periods, so the corners are exact);
      3. u = 0.
    Open loop within the cycle (like the chapter): the final error is the integration error
    of the env (RK4) plus nothing else; measured < 1e-5 rad on the chapter's example.
    `heading`: direction of the square's first side in the world frame (0, the default: the
    chapter's square along +x then +y).
    Saturation: the approach speed and the cycle are chosen within u_max, no clipping occurs.
    """

    name = "holonomy"

    def __init__(
        self, constants: EnvConstants, period: float = 4.0, approach_speed: float = 0.5, heading: float = 0.0, delta_max: float = 4.0, probe_speed: float = 0.5
    ) -> None:
        super().__init__(constants)
        p = constants.params
        self.l, self.alpha = float(p.l), ppr_alpha(float(p.l), float(p.w))
        self.period, self.speed, self.heading, self.delta_max = float(period), float(approach_speed), float(heading), float(delta_max)
        self.probe = float(probe_speed)
        self.stage = np.zeros(0, dtype=np.int64)
        self.plans: list[np.ndarray | None] = []
        self.plan_start = np.zeros(0, dtype=np.int64)
        self.sides: list[tuple[float, bool] | None] = []
        self.goal_heading = np.zeros(0)
        self.p_probe = np.zeros((0, 2))

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.stage = np.zeros(n_envs, dtype=np.int64)
        self.goal_heading = np.zeros(n_envs)
        self.p_probe = np.zeros((n_envs, 2))
        self.plans = [None] * n_envs
        self.plan_start = np.zeros(n_envs, dtype=np.int64)
        self.sides = [None] * n_envs

    def reset_envs(self, mask):
        super().reset_envs(mask)
        self.stage[mask] = 0
        for i in np.flatnonzero(mask):
            self.plans[i] = None
            self.sides[i] = None

    def end_effector(self, e: np.ndarray) -> np.ndarray:
        return np.stack([e[:, 0] + self.l * np.cos(e[:, 2]), e[:, 1] + self.l * np.sin(e[:, 2])], axis=-1)

    def square_plan(self, q3: float, goal_heading: float) -> tuple[np.ndarray, float, bool]:
        """Per-step world-frame inputs of the square cycle from goal-frame joint angle q3."""
        gamma = float(wrap(-q3))
        # the holonomy depends on q3 relative to the square's sides: use world angles
        delta, ccw = ppr_side(q3 + goal_heading, gamma, self.alpha, self.heading, self.delta_max)
        vmax = 0.95 * float(np.min(self.constants.u_max))
        side_t = max(self.period / 4.0, abs(delta) / vmax)
        k_side = int(math.ceil(side_t / self.dt - 1e-9))
        speed = delta / (k_side * self.dt)
        c, s = math.cos(self.heading), math.sin(self.heading)
        ex, ey = np.array([c, s]), np.array([-s, c])
        dirs = [ex, ey, -ex, -ey] if ccw else [ey, ex, -ey, -ex]
        plan = np.concatenate([np.tile(speed * d, (k_side, 1)) for d in dirs])
        return plan, delta, ccw

    def update(self, e, t):
        p = self.end_effector(e)
        probed = self.stage == -1
        if probed.any():
            dp = p[probed] - self.p_probe[probed]
            self.goal_heading[probed] = -np.arctan2(dp[:, 1], dp[:, 0])
            self.stage[probed] = 1
        new = self.stage == 0
        self.p_probe[new] = p[new]
        self.stage[new] = -1  # the probe input is applied in this step
        d = np.array([self.l, 0.0]) - p
        dist = np.linalg.norm(d, axis=-1)
        arrive = (self.stage == 1) & (dist < 1e-5)  # float32 observations
        for i in np.flatnonzero(arrive):
            self.plans[i], delta, ccw = self.square_plan(float(e[i, 2]), float(self.goal_heading[i]))
            self.sides[i] = (delta, ccw)
            self.plan_start[i] = self.steps[i]
            self.stage[i] = 2

    def control(self, e, t):
        u = np.zeros((e.shape[0], 2))
        p = self.end_effector(e)
        d = np.array([self.l, 0.0]) - p
        dist = np.linalg.norm(d, axis=-1)
        u[self.stage == -1] = [self.probe, 0.0]
        s1 = self.stage == 1
        if s1.any():
            v = np.minimum(self.speed, dist[s1] / self.dt)
            ug = d[s1] / np.maximum(dist[s1], 1e-300)[:, None] * v[:, None]  # goal frame
            c, s = np.cos(self.goal_heading[s1]), np.sin(self.goal_heading[s1])
            u[s1] = np.stack([c * ug[:, 0] - s * ug[:, 1], s * ug[:, 0] + c * ug[:, 1]], axis=-1)
        k = np.rint(np.asarray(t) / self.dt).astype(np.int64) - self.plan_start
        for i in np.flatnonzero(self.stage == 2):
            if 0 <= k[i] < self.plans[i].shape[0]:
                u[i] = self.plans[i][k[i]]
        return u


# ----- three-body (n-body) space robot, section 7.8.4 --------------------------------------------
def space_square_holonomy(system, phi: np.ndarray, delta, nodes: int = 24):
    """Change of theta_1 over the square cycle of side delta on (phi_1, phi_2) from phi.

    theta_1dot = s(phi) . phidot (7.52) with s independent of theta_1, so the change is the
    line integral of s along the closed path, whatever the speed: integrated per side by
    Gauss-Legendre quadrature of the model's s (the `forward integration of (7.52)` of
    section 7.8.4). Sides: phi_1 += delta, phi_2 += delta, phi_1 -= delta, phi_2 -= delta.
    `delta` may be an array of sides (one batched call of s for the four sides of every
    square): the result then has its shape, else it is a float.
    """
    x, wq = gauss_legendre_unit(nodes)
    d = np.asarray(delta, dtype=float)
    D = d.reshape(-1)
    sides = ((0, 1.0), (1, 1.0), (0, -1.0), (1, -1.0))
    p = np.repeat(np.asarray(phi, dtype=float)[None], D.size, axis=0)  # (K, 2) current corner
    pts = np.empty((4, D.size, nodes, 2))
    steps = []
    for k, (j, sign) in enumerate(sides):
        step = sign * D
        pts[k] = p[:, None, :]
        pts[k, :, :, j] += x[None, :] * step[:, None]
        steps.append(step)
        p[:, j] += step
    q = np.concatenate([np.zeros(pts.shape[:-1] + (1,)), pts], axis=-1)
    s = system.s(q)  # (4, K, nodes, 2)
    total = np.zeros(D.size)
    for k, (j, _) in enumerate(sides):
        total += np.sum(wq * s[k, ..., j], axis=-1) * steps[k]
    return float(total[0]) if d.ndim == 0 else total.reshape(d.shape)


#: (system class, body parameters, phi, delta_max) -> (grid of sides, holonomy per side) of `space_side`
_SIDE_GRID_CACHE: dict = {}
_SIDE_GRID_CACHE_SIZE = 64


def _side_grid(system, phi: np.ndarray, delta_max: float) -> tuple[np.ndarray, np.ndarray]:
    """The bracketing grid of `space_side` and the holonomy h(delta) on it.

    h depends on the shape phi (and the body parameters), not on gamma: an agent plans every
    episode towards the same goal shape, so the 721-side batched quadrature is done once per
    (parameters, phi, delta_max) and reused (the same values, so the same brackets and roots).
    """
    phi = np.asarray(phi, dtype=float)
    try:
        key = (type(system), system.params, phi.tobytes(), phi.shape, float(delta_max))
        hash(key)
    except (AttributeError, TypeError):  # a system without hashable parameters: no reuse
        key = None
    if key is not None and key in _SIDE_GRID_CACHE:
        return _SIDE_GRID_CACHE[key]
    grid = np.linspace(-delta_max, delta_max, 721)
    h = space_square_holonomy(system, phi, grid)
    grid.flags.writeable = False
    h.flags.writeable = False
    if key is not None:
        if len(_SIDE_GRID_CACHE) >= _SIDE_GRID_CACHE_SIZE:
            _SIDE_GRID_CACHE.clear()
        _SIDE_GRID_CACHE[key] = (grid, h)
    return grid, h


def space_side(system, phi: np.ndarray, gamma: float, delta_max: float = math.pi, max_cycles: int = 8) -> tuple[float, int]:
    """Smallest number of cycles N and side delta (smallest |delta|) with N h(delta) = gamma."""
    grid, h = _side_grid(system, phi, delta_max)
    for N in range(1, max_cycles + 1):
        f = N * h - gamma
        best = None
        for i in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) <= 0):
            if f[i] == 0.0 and f[i + 1] == 0.0:
                continue
            d = brentq(lambda x: N * space_square_holonomy(system, phi, x) - gamma, grid[i], grid[i + 1], xtol=1e-13)
            if best is None or abs(d) < abs(best):
                best = float(d)
        if best is not None:
            return best, N
    raise ValueError(f"no square cycle (|delta| <= {delta_max}, <= {max_cycles} cycles) gives the holonomy {gamma:.4g} rad")


class HolonomySpaceRobotAgent(ClassicalAgent):
    """Two-phase nonsmooth feedback of section 7.8.4 (holonomy-angle method), SpaceRobot-v0 (n = 3).

    1. Shape first: u_i = k_phi sign(phi_fi - phi_i), in discrete time with a dead-beat last
       step (u_i = clip((phi_fi - phi_i)/dt, -k_phi, k_phi)), so the shape is reached exactly
       at t1 and theta_1(t1) is measured from the observation;
    2. the square side Delta for the holonomy gamma = theta_1f - theta_1(t1) is computed by
       forward integration of (7.52) along the square (`space_side`, the agent's own model
       built from the env's documented parameters), and the corners
       (phi_f1 + Delta, phi_f2), (phi_f1 + Delta, phi_f2 + Delta), (phi_f1, phi_f2 + Delta),
       phi_f are reached in turn with u = k_theta sign(corner - phi), one joint at a time. If
       one square with |Delta| <= delta_max (default pi) cannot give gamma, the same square
       is cycled N times (the holonomy of a cycle does not depend on theta_1).
    The observation holds only q - q_f, while s(phi) depends on the absolute shape, so the
    agent must be told the goal (`goal`, default the env's default goal q_f = 0). Gains
    k_phi = k_theta = 1 = u_max (the chapter's); inputs never exceed u_max.
    """

    name = "holonomy"

    def __init__(self, constants: EnvConstants, goal=None, k_phi: float | None = None, k_theta: float | None = None, delta_max: float = math.pi) -> None:
        super().__init__(constants)
        from nonholonomic_envs.systems.space_robot import SpaceRobot

        if constants.n != 3:
            raise ValueError(f"the square cycle of section 7.8.4 is for the three-body robot (n = 3), got n = {constants.n}")
        self.model = SpaceRobot(constants.params)
        self.goal = np.zeros(3) if goal is None else np.asarray(goal, dtype=float)
        um = float(np.min(constants.u_max))
        self.k_phi = um if k_phi is None else float(k_phi)
        self.k_theta = um if k_theta is None else float(k_theta)
        self.delta_max = float(delta_max)
        self.stage = np.zeros(0, dtype=np.int64)
        self.corner = np.zeros(0, dtype=np.int64)
        self.delta = np.zeros(0)
        self.cycles = np.zeros(0, dtype=np.int64)
        self.t1 = np.zeros(0)
        self.theta1_t1 = np.zeros(0)

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.stage = np.ones(n_envs, dtype=np.int64)
        self.corner = np.zeros(n_envs, dtype=np.int64)
        self.delta = np.zeros(n_envs)
        self.cycles = np.zeros(n_envs, dtype=np.int64)
        self.t1 = np.full(n_envs, np.nan)
        self.theta1_t1 = np.full(n_envs, np.nan)

    def reset_envs(self, mask):
        super().reset_envs(mask)
        self.stage[mask] = 1
        self.corner[mask] = 0
        self.t1[mask] = np.nan

    #: corner c of the square is phi_f + _CORNER_OFFSETS[c % 4] * Delta (4 corners per cycle)
    _CORNER_OFFSETS = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]])

    def _targets(self) -> np.ndarray:
        """The current corner of every env's square, (B, 2) (meaningful in stage 2)."""
        return self.goal[1:] + self._CORNER_OFFSETS[self.corner % 4] * self.delta[:, None]

    def update(self, e, t):
        tol = 1e-6
        shaped = (self.stage == 1) & np.all(np.abs(e[:, 1:]) < tol, axis=-1)
        for i in np.flatnonzero(shaped):
            self.t1[i] = t[i]
            theta1 = float(e[i, 0] + self.goal[0])
            self.theta1_t1[i] = theta1
            gamma = float(wrap(-e[i, 0]))
            if abs(gamma) < tol:
                self.stage[i] = 3
                continue
            self.delta[i], self.cycles[i] = space_side(self.model, self.goal[1:], gamma, self.delta_max)
            self.stage[i], self.corner[i] = 2, 0
        # pass every corner already reached (one joint at a time, so a corner can coincide
        # with the position only at the end of its side)
        phi = e[:, 1:] + self.goal[1:]
        while True:
            left = (self.stage == 2) & (self.corner < 4 * self.cycles)
            hit = left & np.all(np.abs(self._targets() - phi) < tol, axis=-1)
            if not hit.any():
                break
            self.corner[hit] += 1
        self.stage[(self.stage == 2) & (self.corner >= 4 * self.cycles)] = 3

    def control(self, e, t):
        u = np.zeros((e.shape[0], 2))
        s1 = self.stage == 1
        u[s1] = np.clip(-e[s1, 1:] / self.dt, -self.k_phi, self.k_phi)
        s2 = np.flatnonzero(self.stage == 2)
        if s2.size:
            err = self._targets()[s2] - (e[s2, 1:] + self.goal[1:])
            j = np.argmax(np.abs(err), axis=-1)  # one joint at a time (a side of the square)
            u[s2, j] = np.clip(err[np.arange(s2.size), j] / self.dt, -self.k_theta, self.k_theta)
        return u


# ----- the same method at the torque level (section 7.6 / 7.7) ----------------------------------
def is_three_body_space_robot_order2(c: EnvConstants) -> bool:
    """SpaceRobotDynamic-v0 / SpaceRobotPhysics-v0 (torques) and SpaceRobot-v0 order=2 (accelerations), n_bodies = 3."""
    return c.system == "space_robot" and c.order == 2 and c.n == 3 and c.m == 2


def _quintic(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest profile p(s) = 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] and its first two derivatives.

    In Horner form with products only (no `**`): numpy's array power and the scalar pow may
    differ in the last bit, and a batch of envs must get the references of single envs."""
    s = np.clip(s, 0.0, 1.0)
    s2 = s * s
    return s2 * s * (10.0 + s * (-15.0 + 6.0 * s)), s2 * (30.0 + s * (-60.0 + 30.0 * s)), s * (60.0 + s * (-180.0 + 120.0 * s))


class HolonomyLiftAgent(ClassicalAgent):
    """`holonomy+lift`: the two-phase holonomy method of section 7.8.4 at the dynamic level.

    theta_1 changes along a joint path by the line integral of s(phi) (7.52), whatever the
    speed, so the kinematic method only needs the joint *path*: it is lifted by making the
    joints track rest-to-rest motions along the same path with computed torque (7.42):

        a = phi_r'' + K_d (phi_r' - v) + K_p (phi_r - phi),   tau = M(phi) a + m(phi, v),

    (SpaceRobotDynamic-v0 / SpaceRobotPhysics-v0; SpaceRobot-v0 with order=2 takes a itself),
    with M, m from the agent's own model built from the documented body parameters.
    1. shape first: a straight joint-space move phi0 -> phi_f (quintic time law), then
       theta_1(t1) is read from the observation at rest;
    2. the square of side Delta for gamma = theta_1f - theta_1(t1) (`space_side`, as the
       kinematic agent), traced one side at a time (phi_1 += Delta, phi_2 += Delta, back);
    3. tracking errors bend the path a little, so after each cycle the residual theta_1 error
       is measured at rest and, if above `theta_tol`, corrected by another cycle (at most
       `max_corrections`); finally phi_f is held (PD + computed torque).
    Each move lasts T = max(t_min, sqrt(5.78 |dphi| / a_lim)) (the quintic's peak
    acceleration is 5.77 |dphi| / T^2), a_lim = `accel_fraction` of what tau_max gives through
    the largest M(phi) row on the move. A move ends when its time is over and the joints are
    settled (|phi_r - phi| and |v| < `settle`) or `settle_timeout` s later. Saturation: the
    torque is clipped to tau_max (rarely active with these move times).
    """

    name = "holonomy+lift"

    def __init__(
        self,
        constants: EnvConstants,
        goal=None,
        k_p: float = 25.0,
        k_d: float = 10.0,
        t_min: float = 1.0,
        accel_fraction: float = 0.5,
        theta_tol: float = 1e-3,
        max_corrections: int = 3,
        settle: float = 1e-3,
        settle_timeout: float = 2.0,
        delta_max: float = math.pi,
    ) -> None:
        super().__init__(constants)
        from nonholonomic_envs.systems.space_robot import SpaceRobot
        from nonholonomic_envs.systems.space_robot_dynamics import SpaceRobotDynamic

        if constants.n != 3:
            raise ValueError(f"the square cycle of section 7.8.4 is for the three-body robot (n = 3), got n = {constants.n}")
        self.model = SpaceRobot(constants.params)
        self.plant = SpaceRobotDynamic(system=self.model)
        self.torque = constants.env_id in ("SpaceRobotDynamic-v0", "SpaceRobotPhysics-v0")
        self.goal = np.zeros(3) if goal is None else np.asarray(goal, dtype=float)
        self.k_p, self.k_d, self.t_min, self.accel_fraction = float(k_p), float(k_d), float(t_min), float(accel_fraction)
        self.theta_tol, self.max_corrections, self.settle, self.settle_timeout = float(theta_tol), int(max_corrections), float(settle), float(settle_timeout)
        self.delta_max = float(delta_max)
        # moves[i]: the remaining moves (a, b, T) of env i; the current one, moves[i][0], is
        # mirrored in the arrays move_a, move_b, move_T so that the references of all envs are
        # evaluated together (only envs whose move ends touch the lists)
        self.moves: list[list[tuple[np.ndarray, np.ndarray, float]]] = []
        self.move_start = np.zeros(0)
        self.move_a = np.zeros((0, 2))
        self.move_b = np.zeros((0, 2))
        self.move_T = np.ones(0)
        self.has_move = np.zeros(0, dtype=bool)  # moves[i] is not empty
        self.stage = np.zeros(0, dtype=np.int64)
        self.cycles_done = np.zeros(0, dtype=np.int64)
        self.t1 = np.zeros(0)
        self.theta1_t1 = np.zeros(0)
        self.deltas: list[list[float]] = []

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.moves = [[] for _ in range(n_envs)]
        self.move_start = np.zeros(n_envs)
        self.move_a = np.zeros((n_envs, 2))
        self.move_b = np.zeros((n_envs, 2))
        self.move_T = np.ones(n_envs)
        self.has_move = np.zeros(n_envs, dtype=bool)
        self.stage = np.zeros(n_envs, dtype=np.int64)
        self.cycles_done = np.zeros(n_envs, dtype=np.int64)
        self.t1 = np.full(n_envs, np.nan)
        self.theta1_t1 = np.full(n_envs, np.nan)
        self.deltas = [[] for _ in range(n_envs)]

    def reset_envs(self, mask):
        super().reset_envs(mask)
        for i in np.flatnonzero(mask):
            self.moves[i] = []
            self.has_move[i] = False
            self.stage[i] = 0
            self.cycles_done[i] = 0
            self.t1[i] = np.nan
            self.deltas[i] = []

    def decode(self, obs):
        """(e, v) (B, 5): the goal-frame error, then v read after the absolute joint angles."""
        obs = np.asarray(obs, dtype=float)
        e = super().decode(obs)
        k = encoded_dim(self.constants.angle_mask) + 4  # e, then (cos, sin) of phi_1, phi_2
        return np.concatenate([e, obs[:, k : k + 2]], axis=-1)

    def _duration(self, a: np.ndarray, b: np.ndarray) -> float:
        d = float(np.max(np.abs(b - a)))
        if d == 0.0:
            return self.t_min
        pts = np.stack([a, b, 0.5 * (a + b)])
        Ms = self.plant.dynamics.M(np.concatenate([np.zeros((3, 1)), pts], axis=-1))  # (3, 2, 2), one call
        a_lim = self.accel_fraction * float(np.min(self.constants.u_max)) / max(float(np.max(np.sum(np.abs(M), axis=-1))) for M in Ms)
        if not self.torque:
            a_lim = self.accel_fraction * float(np.min(self.constants.u_max))
        return max(self.t_min, math.sqrt(5.78 * d / a_lim))

    def _set_moves(self, i: int, moves: list[tuple[np.ndarray, np.ndarray, float]]) -> None:
        """Replace env i's remaining moves (and the mirror of the current one)."""
        self.moves[i] = moves
        self.has_move[i] = bool(moves)
        if moves:
            a, b, T = moves[0]
            self.move_a[i], self.move_b[i], self.move_T[i] = a, b, T

    def _square(self, i: int, phi: np.ndarray, gamma: float) -> None:
        delta, cycles = space_side(self.model, self.goal[1:], gamma, self.delta_max)
        self.deltas[i].append(delta)
        f = self.goal[1:]
        corners = [f + [delta, 0.0], f + [delta, delta], f + [0.0, delta], f.copy()] * cycles
        pts = [phi, *corners]
        self._set_moves(i, [(pts[j], pts[j + 1], self._duration(pts[j], pts[j + 1])) for j in range(len(corners))])

    def _progress(self, t: np.ndarray) -> np.ndarray:
        """s = (t - start) / T of every env's current move, (B,)."""
        return (t - self.move_start) / self.move_T

    def _references(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(phi_r, phi_r', phi_r'') (B, 2) of every env's current move at times t."""
        T = self.move_T
        p, dp, ddp = _quintic(self._progress(t))
        d = self.move_b - self.move_a
        return self.move_a + d * p[:, None], d * dp[:, None] / T[:, None], d * ddp[:, None] / (T * T)[:, None]

    def _moving(self) -> np.ndarray:
        """Envs tracking a move (stage 1 or 2 with a move left), (B,) bool."""
        return ((self.stage == 1) | (self.stage == 2)) & self.has_move

    def update(self, e, t):
        t = np.asarray(t, dtype=float)
        phi_all, v_all = e[:, 1:3] + self.goal[1:], e[:, 3:5]
        # envs whose current move ends now (a move ends when its time is over and the joints
        # are settled, or settle_timeout after its time); stage-0 envs only plan this step
        over = self._progress(t) >= 1.0
        late = t - self.move_start - self.move_T
        settled = np.all(np.abs(self.move_b - phi_all) < self.settle, axis=-1) & np.all(np.abs(v_all) < self.settle, axis=-1)
        ends = self._moving() & over & (settled | (late > self.settle_timeout))
        for i in np.flatnonzero(self.stage == 0):  # plan phase 1
            phi = phi_all[i]
            self._set_moves(i, [(phi.copy(), self.goal[1:].copy(), self._duration(phi, self.goal[1:]))])
            self.move_start[i] = t[i]
            self.stage[i] = 1
        for i in np.flatnonzero(ends):
            phi = phi_all[i]
            self.moves[i].pop(0)
            self.has_move[i] = bool(self.moves[i])
            self.move_start[i] = t[i]
            if self.moves[i]:
                a0, b0, _ = self.moves[i][0]
                self.moves[i][0] = (phi.copy(), b0, self._duration(phi, b0))  # start from where we are
                self._set_moves(i, self.moves[i])
                continue
            gamma = float(wrap(-e[i, 0]))
            if self.stage[i] == 1:
                self.t1[i], self.theta1_t1[i] = t[i], float(e[i, 0] + self.goal[0])
            elif self.stage[i] == 2:
                self.cycles_done[i] += 1
            if abs(gamma) < self.theta_tol or (self.stage[i] == 2 and self.cycles_done[i] > self.max_corrections):
                self.stage[i] = 3
                continue
            self.stage[i] = 2
            self._square(i, phi, gamma)

    def control(self, e, t):
        phi, v = e[:, 1:3] + self.goal[1:], e[:, 3:5]
        r, dr, ddr = self._references(np.asarray(t, dtype=float))
        moving = self._moving()[:, None]
        # not moving (stage 3): hold phi_f with PD + computed torque
        r = np.where(moving, r, self.goal[1:])
        dr = np.where(moving, dr, 0.0)
        ddr = np.where(moving, ddr, 0.0)
        acc = ddr + self.k_d * (dr - v) + self.k_p * (r - phi)
        if not self.torque:
            return acc
        x = np.concatenate([e[:, :3] + self.goal, e[:, 3:5]], axis=-1)
        return self.plant.computed_torque(x, acc)

    def act(self, obs):
        e = self.decode(obs)
        self.update(e, self.t)
        u = self.control(e, self.t)
        self.steps += 1
        return u  # clipped to tau_max (a_max) by predict
