"""Global parking of the car with N trailers (NTrailer-v0): forward Dubins paths and a straight approach.

Backing a trailer is open-loop unstable (a reversed train jackknifes unless its joint angles
are stabilized), while a train driven *forward* is stable: on a straight line every joint
angle decays (beta_1 like exp(-s / l_1) in the distance s driven, the later ones in cascade),
and on a circle of the car's radius R the trailers settle at the steady joint angles
beta_i = asin(l_i / r_{i-1}) (r_0 = R, r_i = sqrt(r_{i-1}^2 - l_i^2)). The agent therefore
parks moving forward only:

1. the car (rear axle, the goal frame of the observation) follows the shortest forward path
   (Dubins; `dubins.dubins_segments`) to the pre-goal pose (-approach, 0, 0), then straight to
   the goal; the arc radius R is the smallest for which every steady joint angle is at most
   `max_joint` (`dubins.steady_state_radius`: 0.89 m for one trailer of 0.5 m, 1.02 m for two,
   with max_joint = 0.6 rad), never below the steering stop's l / tan(phi_max): on arcs the
   wheels are turned to phi = atan(l / R), inside the stop;
2. joins are driven as in `parking.PathParkingAgent`: stop, steer at the bounded rate, drive the
   segment by distance, re-plan from the measurement (once the car is in the approach corridor
   behind the goal, the re-plan goes straight to the goal);
3. on the straight approach the trailers align behind the car; the agent stops at the goal
   (u = 0 once the remaining path is shorter than `min_segment`).

What it reads: the goal-frame car pose (x_e, y_e, theta_0e) and phi from the NTrailer-v0
observation (`trailer.trailer_decode`); constants l, phi_max, the trailer lengths, dt, u_max.
The goal must be the env's default (car at the origin, train straight behind it, phi = 0).
Fallback: a planner failure gives u = 0 (the episode then ends where it is).

Measured success: see the table in `TrailerParkingAgent`.
"""

from __future__ import annotations

import math

import numpy as np

from baselines.agents import EnvConstants
from baselines.classical.base import wrap
from baselines.classical.dubins import dubins_segments, steady_state_radius
from baselines.classical.parking import PathParkingAgent
from baselines.classical.trailer import trailer_decode

__all__ = ["TrailerParkingAgent"]


class TrailerParkingAgent(PathParkingAgent):
    """Forward-only Dubins parking of the N-trailer with a straight approach (module docstring).

    approach: length of the final straight (m); max_joint: the steady joint angle allowed on
    arcs (rad); corridor: (|y_e|, |theta_e|) within which a car behind the goal plans straight
    to the goal, if the distance left lets the trailer headings decay below align_tol (rad)
    at the rate exp(-s / sum l_i) (otherwise it goes round to the pre-goal pose); speed, min_segment, phi_gain: see `PathParkingAgent`.
    """

    name = "parking"
    arcs_at_stop = False

    def __init__(self, constants: EnvConstants, speed: float = 1.0, approach: float = 3.0, max_joint: float = 0.6,
                 corridor: tuple[float, float] = (0.15, 0.3), align_tol: float = 0.1, min_segment: float = 0.02, phi_gain: float = 0.2) -> None:
        super().__init__(constants, speed, min_segment, phi_gain)
        if not approach > 0:
            raise ValueError(f"approach must be > 0, got {approach}")
        if not 0 < max_joint < math.pi / 2:
            raise ValueError(f"max_joint must be in (0, pi/2), got {max_joint}")
        lengths = np.asarray(constants.extra["trailer_lengths"], dtype=float)
        self.R = max(steady_state_radius(lengths, max_joint), self.l / math.tan(self.phi_max))
        self.arc_phi = math.atan(self.l / self.R)
        self.approach = float(approach)
        self.corridor = (float(corridor[0]), float(corridor[1]))
        self.total_length = float(np.sum(lengths))
        self.align_tol = float(align_tol)

    def decode_pose(self, obs):
        q = trailer_decode(obs, self.constants.angle_mask)  # (x, y, phi, theta_0..theta_N)
        pose = np.stack([q[:, 0], q[:, 1], wrap(q[:, 3])], axis=-1)
        return q, pose, q[:, 2]

    def _aligned_in_time(self, e: np.ndarray, x: float) -> bool:
        """Whether the trailers' heading errors can decay to `align_tol` over the distance -x
        left (the slowest decay exp(-s / sum l_i), a conservative bound for the cascade)."""
        a = float(np.max(np.abs(wrap(e[3:])))) if e.shape[0] > 3 else 0.0
        need = self.total_length * math.log(max(1.0, a / self.align_tol))
        return -x >= need

    def plan_path(self, e, pose):
        x, y, th = pose
        if (-self.approach - 0.5 <= x <= self.min_segment and abs(y) < self.corridor[0] and abs(th) < self.corridor[1]
                and (self._on_approach or self._aligned_in_time(e, x))):
            # behind the goal, nearly aligned: straight on to it; a Dubins path that would loop
            # (a tiny lateral offset close to the goal) is replaced by the straight remainder
            # (its lateral error is within the corridor, the trailers align on the way)
            segs = dubins_segments(pose, (0.0, 0.0, 0.0), self.R)
            if sum(abs(s) for _, s in segs) > -x + 2.0 * self.R:
                segs = [(0, -x)] if -x > 0 else []
            return segs
        segs = dubins_segments(pose, (-self.approach, 0.0, 0.0), self.R)
        return segs + [(0, self.approach)]

    def _plan_row(self, i, e, pose):
        # an env whose plan starts on the straight approach (the pre-goal pose reached) stays on
        # it: its re-plans go straight to the goal, whatever the trailers' headings
        self._on_approach = bool(self.on_approach[i])
        segs = super()._plan_row(i, e, pose)
        if segs and len(segs) == 1 and segs[0][0] == 0 and abs(pose[1]) < self.corridor[0]:
            self.on_approach[i] = True
        return segs

    def allocate(self, n_envs):
        super().allocate(n_envs)
        self.on_approach = np.zeros(n_envs, dtype=bool)

    def reset_envs(self, mask):
        super().reset_envs(mask)
        self.on_approach[mask] = False

    def near(self, e, pose):
        return np.zeros(e.shape[0], dtype=bool)
