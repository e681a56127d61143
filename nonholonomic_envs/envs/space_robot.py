"""SpaceRobot-v0: reconfiguration of the free-floating planar n-body space robot
(section 7.5.2, kinematic model (7.33); case study of section 7.8.4)."""

from __future__ import annotations

from typing import Any

import numpy as np

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.observation import encode_angles
from nonholonomic_envs.envs.rendering import space_robot as space_robot_drawer
from nonholonomic_envs.envs.tasks import PointStabilization
from nonholonomic_envs.systems.base import System
from nonholonomic_envs.systems.space_robot import SpaceRobot

__all__ = ["SpaceRobotEnv", "SpaceRobotReconfiguration"]


class SpaceRobotReconfiguration(PointStabilization):
    """Drive (theta_1, phi) to a goal configuration (default: the straight chain, theta_1 = 0).

    Start: theta_1 uniform in [-pi, pi], each joint angle phi_i uniform in [-pi/2, pi/2].
    Everything else is `PointStabilization` (all coordinates are angles: the error is
    wrapped, the observation is (cos, sin) of each error coordinate).
    """

    #: Largest |angle| accepted in reset options (angles are wrapped to [-pi, pi); beyond this
    #: the wrap loses precision and the value is almost surely a units mistake).
    angle_limit: float = 1e4

    def __init__(self, system: System, config=None, **kwargs: Any) -> None:
        super().__init__(system, config, **kwargs)
        # the fixed goal obeys the same limits as a goal given in reset options
        self.goal = self.validate_state(self.goal, "goal")

    def validate_state(self, q: Any, name: str) -> np.ndarray:
        try:
            raw = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            raw = None  # the base class reports it, naming `name`
        if raw is not None and raw.shape == (self.system.n,) and np.all(np.isfinite(raw)):
            mask = self.angle_mask
            if np.any(np.abs(raw[mask]) > self.angle_limit):
                raise ValueError(f"{name} angles must satisfy |angle| <= {self.angle_limit:g} rad (they are wrapped to [-pi, pi)), got {raw.tolist()}")
        return super().validate_state(q, name)

    def observe_error(self, e: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        # The kinematics (7.33) depend on the absolute shape phi (not only on q - q_f), so the
        # absolute joint angles are appended to make the observation Markov.
        if q is None:
            raise ValueError("SpaceRobotReconfiguration.observe_error needs the configuration q (the shape angles are observed)")
        obs = super().observe_error(e, q)
        phi = np.asarray(q, dtype=float)[..., 1 : self.system.n]
        return np.concatenate([obs, encode_angles(phi, (True,) * phi.shape[-1])], axis=-1)

    def kernel_shape_expr(self, q):
        return list(q[1 : self.system.n])

    @property
    def obs_dim(self) -> int:
        return super().obs_dim + 2 * (self.system.n - 1)

    def obs_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = super().obs_bounds()
        k = 2 * (self.system.n - 1)
        return np.concatenate([lo, -np.ones(k)]), np.concatenate([hi, np.ones(k)])

    @classmethod
    def defaults_for(cls, system: System) -> dict[str, Any]:
        # Only the configuration part (theta_1, phi); dynamic states append velocities and
        # are handled by their own task.
        nb = getattr(system, "n_bodies", system.n)
        low = [-np.pi] + [-np.pi / 2] * (nb - 1)
        return {"start_low": low, "start_high": [-v for v in low], **cls.defaults}


class FitExtentEnv(NonholonomicEnv):
    """A space-robot env whose default window (render_extent=None) is fitted to the chain."""

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        fit = kwargs.get("render_extent") is None
        if fit:
            kwargs.pop("render_extent", None)
        super().__init__(render_mode=render_mode, **kwargs)
        if fit:
            self.render_extent = fit_extent(self.system)


class SpaceRobotEnv(FitExtentEnv):
    r"""
    ## Description

    The free-floating planar n-body space robot of De Luca & Oriolo, section 7.5.2
    (Fig. 7.6): an open chain of `n_bodies` rigid bodies (body 1 the satellite, bodies
    2..n the manipulator links) in zero gravity with no external forces, driven only by its
    joints. Linear momentum is zero, so the system centre of mass stays fixed (the origin);
    the zero angular momentum 1^T B(theta) thetadot = 0 (7.30) is a nonholonomic constraint
    for n >= 3 (holonomic for n = 2). With q = (theta_1, phi_1, ..., phi_{n-1}) (theta_1 the
    satellite's absolute orientation, phi_i = theta_{i+1} - theta_i the joint angles) and
    the joint velocities u = phidot as inputs, the kinematic model is (7.33):

        theta_1dot = s(phi)^T u,   phidot = u,   s_i(phi) = -(1^T B S)_i / (1^T B 1),

    derived from first principles in `nonholonomic_envs.systems.space_robot` (the chapter's
    printed general k_ij and s'_i contain typos; see docs/errata.md). The task is the
    reconfiguration of section 7.8.4: bring both the shape phi and the satellite attitude
    theta_1 to a goal configuration q_f (default: the straight chain with theta_1 = 0).
    Since theta_1 can only be changed through the holonomy of closed shape cycles, this needs
    cyclic joint motions (Lie brackets); no smooth static feedback stabilizes q_f (Brockett).

    Inputs are held constant over each control period dt; the state is advanced by RK4 with
    4 substeps (tested against solve_ivp).

    ## Action Space

    `Box(-u_max, u_max, (n_bodies - 1,), float32)`, default u_max = 1 rad/s for every joint
    (k_phi = k_theta = 1 in section 7.8.4). Out-of-bound actions are clipped; NaN/inf or
    wrongly shaped actions raise `ValueError`.

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | i-1 | joint velocity phi_i dot, i = 1..n-1 | -1.0 | 1.0 | rad/s |

    ## Observation Space

    The configuration error e = wrap(q - q_f), each coordinate encoded as (cos, sin), then
    the absolute joint angles phi as (cos, sin): `Box(-1, 1, (4 n_bodies - 2,), float32)`, or
    (4 n_bodies - 2 + 2k,) with `clock=True`.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | cos(theta_1 - theta_1f) | -1 | 1 | |
    | 1 | sin(theta_1 - theta_1f) | -1 | 1 | |
    | 2i | cos(phi_i - phi_if), i = 1..n-1 | -1 | 1 | |
    | 2i+1 | sin(phi_i - phi_if) | -1 | 1 | |
    | 2n + 2i - 2, 2n + 2i - 1 | cos(phi_i), sin(phi_i) of the absolute joint angles, i = 1..n-1 (the kinematics (7.33) depend on phi) | -1 | 1 | |
    | 4n - 2.. | with `clock=True`: sin(w_j t), then cos(w_j t), for w_j in clock_frequencies | -1 | 1 | |

    ## Rewards

    r = -dt (0.5 |e|^2 + 0.01 |u / u_max|^2), e in rad (wrapped); weights set by
    `error_weights` and `input_weight`. There is no out-of-bounds region (all coordinates
    are angles).

    ## Starting State

    theta_1 uniform in [-pi, pi], each phi_i uniform in [-pi/2, pi/2], drawn with
    `self.np_random`; the goal is q_f = 0 unless `goal` or `goal_low`/`goal_high` are given.
    `reset(options={"state": q0, "goal": qf})` sets either, e.g. the chapter's case study
    q0 = (30, -30, 30) deg, qf = (90, 30, -30) deg for `n_bodies=3`.

    ## Episode End

    * Termination: success (every |e_i| < ang_tol = 0.1 rad) when `terminate_on_success`
      (default True).
    * Truncation: 600 steps (30 s at dt = 0.05 s), set at registration.

    `info` has `error` (= |e|_2 in rad), `is_success`, `t`, and after a step `out_of_bounds`
    (always False here).

    ## Arguments

    `gym.make("SpaceRobot-v0", n_bodies=3, m=10.0, l=1.0, d=0.5, J=None, dt=0.05, u_max=1.0,
    clock=False, clock_frequencies=(1.0, 2.0), terminate_on_success=True, goal=None,
    goal_low=None, goal_high=None, start_low=None, start_high=None, ang_tol=0.1,
    error_weights=None, input_weight=0.01, render_extent=None, render_size=(512, 512),
    render_mode=None)`

    * `n_bodies` (int >= 2): number of bodies; n = 2 is the holonomic two-body robot.
    * `m`, `l`, `d`, `J`: per-body masses [kg], hinge-to-hinge lengths [m], distances of the
      centre of mass from the previous joint (from the free end for body 1) [m] and central
      inertias [kg m^2], each a number (every body) or a sequence of n_bodies numbers; J
      defaults to m l^2 / 12 (uniform thin rods). Defaults: section 7.8.4 (10 kg, 1 m, 0.5 m).
    * `render_extent` defaults to a square that fits the fully stretched chain.

    With `order=2`: the second-order kinematic model (7.43), state (q, v) with v = phidot the
    joint velocities, action the joint accelerations a = vdot bounded by `a_max` (default
    2 u_max), observation followed by v, success also at rest; see `envs.core`. The
    torque-level model is `SpaceRobotDynamic-v0`.

    Invalid values (n_bodies < 2, non-positive m, l, J, d outside [0, l]) raise `ValueError`
    naming the argument.
    """

    system_cls = SpaceRobot
    task_cls = SpaceRobotReconfiguration
    env_defaults = {"dt": 0.05, "u_max": 1.0}
    drawer = space_robot_drawer



def fit_extent(system) -> tuple[float, float, float, float]:
    """A square window about the fixed centre of mass that contains every configuration."""
    chain = getattr(system, "chain", system)
    r = 1.1 * chain.reach()
    return (-r, r, -r, r)
