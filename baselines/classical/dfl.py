"""Dynamic feedback linearization of the unicycle at the second-order / torque level (section 7.6).

The published construction (De Luca, Oriolo, Vendittelli; /work/shared/notes/controllers.md,
"Dynamic level") adds the state xi = v (forward speed) to the kinematic unicycle
xdot = v cos(theta), ydot = v sin(theta), thetadot = w, so that with
xidot = u1 cos(theta) + u2 sin(theta), w = (u2 cos(theta) - u1 sin(theta)) / xi the flat
output p = (x, y) obeys pddot = (u1, u2). Here the plant is one level higher: at `order=2`
(7.43) (and at the torque level of UnicycleDynamic-v0, after the computed torque (7.42)
tau = M a, M = diag(m, J) from `plant_params`) the state is (x, y, theta, v1, v2) with
xi = v1 and w = v2 *states*, and the inputs are the accelerations (a1, a2) = (v1dot, v2dot).
Differentiating once more,

    pdddot = R(theta) [zetadot - xi w^2,  2 zeta w + xi a2]^T,   zeta = a1 = xidot,

so one compensator integrator zeta (the agent's own state, = the commanded a1) and

    zetadot = (cos th, sin th) . j + xi w^2,   a2 = ((-sin th, cos th) . j - 2 zeta w) / xi

give pdddot = j, a chain of three integrators per axis; j = -k0 p - k1 pdot - k2 pddot with
pdot = xi (cos th, sin th), pddot = R(theta) (zeta, xi w) (all from the observation and
zeta), poles at (s + p)^3. It is a *position* stabilizer: p -> 0, the heading is not
controlled (the goal heading is not reached in general).

Singularity xi = 0 (the unicycle at rest cannot be linearized; every episode starts there):
the division uses xi_safe = sign(xi) max(|xi|, xi_min) (sign + at 0), xi_min = 0.05 m/s, so a2
stays bounded; near the goal xi -> 0 again and the law degrades to that guard. Saturation:
the accelerations are scaled down together to the bounds (a_max, or tau_max / (m, J)), and
zeta stores the acceleration actually applied. Under zero-order hold the agent advances
zeta by one Euler step per control period.
"""

from __future__ import annotations

import numpy as np

from baselines.agents import EnvConstants
from baselines.classical.base import ClassicalAgent, decode_error, scale_to_bounds

__all__ = ["DFLAgent", "is_second_order_unicycle", "dfl_law"]


def is_second_order_unicycle(c: EnvConstants) -> bool:
    """Unicycle-v0 with order=2 (plant_params None) or UnicycleDynamic-v0 (plant_params has m, J)."""
    if not (c.system == "unicycle" and c.order == 2 and c.n == 3 and c.m == 2):
        return False
    return c.plant_params is None or (hasattr(c.plant_params, "m") and hasattr(c.plant_params, "J"))


def dfl_law(e: np.ndarray, v: np.ndarray, zeta: np.ndarray, gains: tuple[float, float, float], xi_min: float) -> tuple[np.ndarray, np.ndarray]:
    """(zetadot, a2) (B,), (B,) for the goal-frame error e (B, 3), velocities v (B, 2), zeta (B,)."""
    th = e[:, 2]
    c, s = np.cos(th), np.sin(th)
    xi, w = v[:, 0], v[:, 1]
    k0, k1, k2 = gains
    p = e[:, :2]
    pd = xi[:, None] * np.stack([c, s], axis=-1)
    pdd = np.stack([c * zeta - s * xi * w, s * zeta + c * xi * w], axis=-1)
    j = -k0 * p - k1 * pd - k2 * pdd
    xi_safe = np.where(xi < 0, -1.0, 1.0) * np.maximum(np.abs(xi), xi_min)
    zetadot = c * j[:, 0] + s * j[:, 1] + xi * w ** 2
    a2 = (-s * j[:, 0] + c * j[:, 1] - 2.0 * zeta * w) / xi_safe
    return zetadot, a2


class DFLAgent(ClassicalAgent):
    """Dynamic feedback linearization of the unicycle, position stabilizer (see module doc).

    pole: the triple closed-loop pole of each axis (default 1 rad/s: k = (1, 3, 3));
    xi_min: guard of the xi = 0 singularity (m/s).
    """

    name = "dfl"

    def __init__(self, constants: EnvConstants, pole: float = 1.0, xi_min: float = 0.05) -> None:
        super().__init__(constants)
        if not pole > 0:
            raise ValueError(f"pole must be > 0, got {pole}")
        if not xi_min > 0:
            raise ValueError(f"xi_min must be > 0, got {xi_min}")
        p = float(pole)
        self.gains = (p ** 3, 3.0 * p ** 2, 3.0 * p)
        self.xi_min = float(xi_min)
        pp = constants.plant_params
        # torque level: tau = M a with M = diag(m, J) (computed torque (7.42))
        self.M = np.array([pp.m, pp.J], dtype=float) if pp is not None else np.ones(2)
        self.a_max = np.asarray(constants.u_max, dtype=float) / self.M
        self.zeta = np.zeros(0)

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.zeta = np.zeros(n_envs)

    def reset_envs(self, mask):
        super().reset_envs(mask)
        self.zeta[mask] = 0.0

    def split(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        obs = np.asarray(obs, dtype=float)
        e = decode_error(obs, self.constants.angle_mask)
        return e, obs[:, 4:6]

    def control(self, e, t):
        """Accelerations (a1, a2) (B, 2) from e (B, 5) = (goal-frame pose error, v1, v2) and zeta."""
        zetadot, a2 = dfl_law(e[:, :3], e[:, 3:5], self.zeta, self.gains, self.xi_min)
        return np.stack([self.zeta + self.dt * zetadot, a2], axis=-1)

    def act(self, obs):
        e, v = self.split(obs)
        a = scale_to_bounds(self.control(np.concatenate([e, v], axis=-1), self.t), self.a_max)
        self.zeta = a[:, 0].copy()
        self.steps += 1
        return a * self.M
