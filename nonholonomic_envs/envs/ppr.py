"""PPR-v0: reconfiguration of the planar PPR robot under kinematic inversion (7.5.3, 7.8.2)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.observation import encode_angles
from nonholonomic_envs.envs.rendering import ppr as ppr_drawer
from nonholonomic_envs.envs.tasks import PointStabilization
from nonholonomic_envs.systems.base import System
from nonholonomic_envs.systems.ppr import PPR

__all__ = ["PPREnv", "PPRReconfiguration"]


class PPRReconfiguration(PointStabilization):
    """The reconfiguration task of section 7.8.2: change q3 by gamma while the end effector
    returns to its start, i.e. a goal q_f with k(q_f) = k(q_0) (7.48).

    Goal and start come in pairs: the goal q_f is uniform in the box goal_low..goal_high
    (default q1, q2 in [-1, 1] m, q3 in [-pi, pi)), or the fixed `goal`; the start has
    q_03 = q_f3 - gamma, gamma = +-U[gamma_min, gamma_max] (random sign), and
    (q_01, q_02) = k(q_f) - l (cos q_03, sin q_03). Given only a start state, the goal is
    derived from it the same way; given both, they are used as they are. start_low/start_high
    are not used (the start is determined by the goal) and are rejected.
    """

    gamma_min = math.pi / 6
    gamma_max = math.pi / 2

    @classmethod
    def defaults_for(cls, system: System) -> dict[str, Any]:
        box = [1.0, 1.0, math.pi]
        return {"goal_low": [-v for v in box], "goal_high": box, "start_low": [-3.0, -3.0, -math.pi], "start_high": [3.0, 3.0, math.pi], "state_bound": 5.0}

    def __init__(self, system: System, config=None, **kwargs: Any) -> None:
        given = set(kwargs)
        if given & {"start_low", "start_high"}:
            raise ValueError(
                "start_low/start_high are not allowed (not used) by the PPR reconfiguration task: the start is determined "
                "by the goal (k(q_0) = k(q_f)); set goal, goal_low/goal_high instead"
            )
        if "goal" in given and not given & {"goal_low", "goal_high"}:
            kwargs = {**kwargs, "goal_low": None, "goal_high": None}
        super().__init__(system, config, **kwargs)
        # every start must lie in the arena: it is up to `reach` from its goal
        lin = ~self.angle_mask
        goals = [self.goal] if self.goal_low is None else [self.goal_low, self.goal_high]
        g = max(float(np.max(np.abs(v[lin]))) for v in goals)
        b = float(np.min(self.state_bound[lin]))
        if g + self.reach > b:
            l_max = (b - g) / (2.0 * math.sin(self.gamma_max / 2.0))
            raise ValueError(
                f"l={float(system.params.l):g} is too long for the arena: starts lie up to 2 l sin(gamma_max/2) = {self.reach:g} m "
                f"from goals with |q_1|, |q_2| up to {g:g} m, so l must be <= {l_max:g} with state_bound={b:g} (or enlarge state_bound)"
            )

    def _check_start_box(self) -> None:
        """The start box is not used (the start is derived from the goal, checked above)."""

    @property
    def reach(self) -> float:
        """The largest |q_0i - q_fi| (i = 1, 2) of a start from its goal: 2 l sin(gamma_max / 2)."""
        return 2.0 * float(self.system.params.l) * math.sin(self.gamma_max / 2.0)

    def _gamma(self, rng: np.random.Generator) -> float:
        g = rng.uniform(self.gamma_min, self.gamma_max)
        return float(g if rng.uniform() < 0.5 else -g)

    def reconfigured(self, q: np.ndarray, gamma: float) -> np.ndarray:
        """The configuration with the end effector of q and joint angle q3 + gamma."""
        return self.system.wrap(self.system.with_end_effector(self.system.end_effector(q), q[2] + gamma))

    def sample_start(self, rng: np.random.Generator, goal: np.ndarray) -> np.ndarray:
        goal = np.asarray(goal, dtype=float)
        gamma = self._gamma(rng)
        start = self.reconfigured(goal, -gamma)
        if np.any(self.out_of_bounds(start)):  # a goal near the arena's edge: try the other sense
            start = self.reconfigured(goal, gamma)
        if np.any(self.out_of_bounds(start)):
            raise ValueError(
                f"goal={goal.tolist()}: the start derived from it (k(q_0) = k(q_f)) lies outside state_bound={self.state_bound.tolist()}; "
                f"give a goal with |q_1|, |q_2| <= state_bound - {self.reach:g}, or give the state too"
            )
        return start

    def sample_goal_given_start(self, rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
        goal = self.reconfigured(np.asarray(start, dtype=float), self._gamma(rng))
        if np.any(self.out_of_bounds(goal)):
            raise ValueError(
                f"state={np.asarray(start).tolist()}: the goal derived from it lies outside state_bound={self.state_bound.tolist()}; "
                f"give a start with |q_1|, |q_2| <= state_bound - {self.reach:g}, or give the goal too"
            )
        return goal

    def observe(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        # Neither (7.37) nor (7.38) is invariant under rotations of q3 (the actions are
        # world-frame end-effector velocities), so the error alone is not a Markov
        # observation: the absolute joint angle q3 is appended.
        obs = super().observe(q, goal)
        q3 = np.asarray(q, dtype=float)[..., 2:3]
        return np.concatenate([obs, encode_angles(q3, (True,))], axis=-1)

    def kernel_shape_expr(self, q):
        return [q[2]]

    @property
    def obs_dim(self) -> int:
        return super().obs_dim + 2

    def obs_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = super().obs_bounds()
        return np.concatenate([lo, -np.ones(2)]), np.concatenate([hi, np.ones(2)])


class PPREnv(NonholonomicEnv):
    r"""
    ## Description

    The planar PPR robot of De Luca & Oriolo, section 7.5.3, Fig. 7.8: two prismatic joints
    q1 (along x) and q2 (along y) carry a revolute joint q3 with a link of length l; the task
    coordinates are the end-effector position p = k(q) = (q1 + l cos q3, q2 + l sin q3). The
    action u is the end-effector velocity command, realized by a generalized inverse of the
    Jacobian J = dk/dq, qdot = G(q) u (7.36), so that pdot = u exactly. Default: the weighted
    pseudoinverse G = J_W^#, W = diag(1, 1, w^2), eq. (7.37), a nonholonomic (controllable)
    system with the constraint [l s3, -l c3, w^2] qdot = 0. With `inverse="holonomic"`: the
    generalized inverse (7.38), [g1, g2] = 0, and h(q) = q1 + q2 - w q3 + l (s3 + c3) stays
    constant: the motion is confined to a leaf of h and the inversion is cyclic.

    **Task: reconfiguration (section 7.8.2).** Change the joint angle by gamma = q_f3 - q_03
    while the end effector comes back to its start: the goal q_f satisfies k(q_f) = k(q_0)
    (7.48), so the end effector traces a closed path and q3 drifts by the holonomy angle (7.49).
    Under (7.37) every such goal is reachable (e.g. the chapter's square path, with the side
    Delta from (7.50)); under (7.38), h(q_f) - h(q_0) = -w gamma != 0, so the goal is NOT
    reachable: that variant demonstrates the cyclic (holonomic) scheme, whose best achievable
    error is bounded away from zero.

    Integration: RK4 with 4 substeps per control period.

    ## Action Space

    `Box(-u_max, u_max, (2,), float32)`, default u_max = (2.0, 2.0).

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | 0 | end-effector velocity u1 = pxdot | -2.0 | 2.0 | m/s |
    | 1 | end-effector velocity u2 = pydot | -2.0 | 2.0 | m/s |

    ## Observation Space

    Pseudoinverse: the error in the goal frame, e = (R(q_f3)^T ((q1, q2) - (q_f1, q_f2)),
    wrap(q3 - q_f3)); (7.37) is invariant under planar rotations (W weights x and y alike), so e
    is itself a configuration with the same kinematics - but the actions are world-frame
    end-effector velocities, so a policy also needs the goal's orientation. Holonomic:
    e = q - q_f (q3 wrapped); (7.38) is not rotation invariant. In both cases the observation
    ends with (cos q3, sin q3) of the absolute joint angle (from which q_f3 = q3 - e3), which
    makes it Markov. Angles encoded as (cos, sin): shape (6,), plus 2k with `clock=True`.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | q1 error (goal frame for the pseudoinverse) | -2 sqrt(3) b | 2 sqrt(3) b | m |
    | 1 | q2 error (goal frame for the pseudoinverse) | -2 sqrt(3) b | 2 sqrt(3) b | m |
    | 2, 3 | cos, sin of wrap(q3 - q_f3) | -1 | 1 | |
    | 4, 5 | cos(q3), sin(q3) of the absolute joint angle | -1 | 1 | |

    (b = state_bound, default 5 m.)

    ## Rewards

    r = -dt (|(q1, q2) - (q_f1, q_f2)|^2 + 0.5 wrap(q3 - q_f3)^2 + 0.01 |u / u_max|^2); weights
    set by `error_weights` and `input_weight`. Leaving |q1|, |q2| <= state_bound adds
    -`out_of_bounds_penalty` once.

    ## Starting State

    The goal q_f: q_f1, q_f2 uniform in [-1, 1] m, q_f3 uniform in [-pi, pi) (`goal_low`,
    `goal_high`, or a fixed `goal`). The start: q_03 = q_f3 - gamma with |gamma| uniform in
    [pi/6, pi/2] and a random sign, and (q_01, q_02) = k(q_f) - l (cos q_03, sin q_03), so that
    k(q_0) = k(q_f). `reset(options={"state": q0})` derives the goal from q0 likewise;
    `options={"state": q0, "goal": qf}` uses both as given (the chapter's example is
    q0 = (1, 1, pi/3), qf = (2, 1, 2 pi/3)).

    ## Episode End

    * Termination: success (|(q1, q2) - (q_f1, q_f2)| < pos_tol = 0.05 m and
      |wrap(q3 - q_f3)| < ang_tol = 0.1 rad) when `terminate_on_success`; |q1| or |q2| >
      state_bound (`info["out_of_bounds"]`).
    * Truncation: 200 steps (10 s at dt = 0.05 s; the chapter's cycle takes T = 4 s).

    ## Arguments

    `gym.make("PPR-v0", inverse="pseudoinverse", l=1.0, w=1.0, dt=0.05, u_max=(2.0, 2.0), ...)`
    plus the task arguments of `Unicycle-v0` except start_low/start_high. inverse in
    {"pseudoinverse", "holonomic"}; l (link length, m) > 0; w (joint-3 weight, m) > 0.
    Invalid values raise `ValueError` naming the argument.

    With `order=2`: the second-order kinematic model (7.43), state (q, v1, v2) with v_i the
    order-1 input u_i, action the accelerations (a1, a2) = (v1dot, v2dot) bounded by `a_max`
    (default (4, 4)), observation followed by (v1, v2), success also at rest; see `envs.core`.
    """

    system_cls = PPR
    task_cls = PPRReconfiguration
    system_kwargs = ("inverse",)
    env_defaults = {"dt": 0.05, "u_max": (2.0, 2.0), "render_extent": (-3.5, 3.5, -3.5, 3.5)}
    drawer = ppr_drawer

    def agent_constants(self) -> dict[str, Any]:
        return {"inverse": self.system.inverse}
