"""Global parking of the car with N trailers (NTrailer-v0): forward Dubins paths and a straight approach.

Backing a trailer is open-loop unstable (a reversed train jackknifes unless its joint angles
are stabilized), while a train driven *forward* is stable: on a straight line every joint
angle decays (beta_1 like exp(-s / l_1) in the distance s driven, the later ones in cascade),
and on a circle of the car's radius R the trailers settle at the steady joint angles
beta_i = asin(l_i / r_{i-1}) (r_0 = R, r_i = sqrt(r_{i-1}^2 - l_i^2)). The agent therefore
parks moving forward only:

1. the car (rear axle, the goal frame of the observation) follows the shortest forward path
   (Dubins; `dubins.dubins_segments`) to an entry pose (-a, 0, 0) of the approach line behind
   the goal, a >= max(`approach`, the distance the trailers need to align) chosen for the
   shortest total path; the arc radius R is the smallest for which every steady joint angle is at most
   `max_joint` (`dubins.steady_state_radius`: 0.89 m for one trailer of 0.5 m, 1.02 m for two,
   with max_joint = 0.6 rad), never below the steering stop's l / tan(phi_max): on arcs the
   wheels are turned to phi = atan(l / R), inside the stop;
2. joins are driven as in `parking.PathParkingAgent`: stop, steer at the bounded rate, drive the
   segment (an arc until its measured heading change is done: a wheelbase error changes the
   radius, not the heading to reach), re-plan from the measurement;
3. on the approach line a line-following feedback (curvature -(y/L^2 + 2 theta/L), critically
   damped in the distance driven) steers the car along y = 0 while the trailers align behind
   it; at x_e >= 0 the car stops and straightens its wheels.

What it reads: the goal-frame car pose (x_e, y_e, theta_0e) and phi from the NTrailer-v0
observation (`trailer.trailer_decode`); constants l, phi_max, the trailer lengths, dt, u_max.
The goal must be the env's default (car at the origin, train straight behind it, phi = 0).
Fallback: a planner failure starts the line-following approach from where the car is (finite
actions; it parks only if the car is near the line).

Measured success (configs/leaderboard.yaml suites of NTrailer-v0: 64 seeded default starts,
40 s, dt = 0.05, u_max = (1, 2), tolerance 0.05 m and 0.1 rad on every angle including phi):

    suite               N = 1      N = 2
    nominal             100 %      100 %
    start_perturbed      90.6 %    100 %
    param_mismatch       95.3 %    100 %     (car wheelbase +10 % in the agent's model)
    obs_noise           100 %      100 %
    input_disturbance    98.4 %     98.4 %

(measured with the leaderboard's rollout and suites; N = 1 through env_kwargs n_trailers = 1).
No episode jackknifed or left the arena. Without the input-bias compensation of
`parking.PathParkingAgent` the input-disturbance suite scored 1.6 % (N = 1) and 0 % (N = 2:
19 of 64 jackknifed, 13 left the arena).
"""

from __future__ import annotations

import math

import numpy as np

from baselines.agents import EnvConstants
from baselines.classical.base import wrap
from baselines.classical.dubins import dubins_segments, steady_state_radius
from baselines.classical.parking import DRIVE, PLAN, PathParkingAgent
from baselines.classical.trailer import trailer_decode

__all__ = ["TrailerParkingAgent"]


class TrailerParkingAgent(PathParkingAgent):
    """Forward-only Dubins parking of the N-trailer with a line-following approach (module docstring).

    approach: the shortest final straight (m); max_joint: the steady joint angle allowed on
    arcs (rad); corridor: (|y_e|, |theta_e|) of a car on the approach line behind the goal;
    align_tol: the trailer heading error (rad) that the approach must leave room to decay to,
    at the rate exp(-s / sum l_i); line_length: distance constant (m) of the line-following
    law on the approach; speed, min_segment, phi_gain: see `PathParkingAgent`.
    """

    name = "parking"
    arcs_at_stop = False

    def __init__(self, constants: EnvConstants, speed: float = 1.0, approach: float = 2.0, max_joint: float = 0.6,
                 corridor: tuple[float, float] = (0.15, 0.3), align_tol: float = 0.1, line_length: float = 0.5,
                 min_segment: float = 0.02, phi_gain: float = 0.2) -> None:
        super().__init__(constants, speed, min_segment, phi_gain)
        if not approach > 0:
            raise ValueError(f"approach must be > 0, got {approach}")
        if not 0 < max_joint < math.pi / 2:
            raise ValueError(f"max_joint must be in (0, pi/2), got {max_joint}")
        if not line_length > 0:
            raise ValueError(f"line_length must be > 0, got {line_length}")
        lengths = np.asarray(constants.extra["trailer_lengths"], dtype=float)
        self.R = max(steady_state_radius(lengths, max_joint), self.l / math.tan(self.phi_max))
        self.arc_phi = math.atan(self.l / self.R)
        self.approach = float(approach)
        self.corridor = (float(corridor[0]), float(corridor[1]))
        self.total_length = float(np.sum(lengths))
        self.align_tol = float(align_tol)
        self.line_length = float(line_length)
        self.on_approach = np.zeros(0, dtype=bool)
        self.done = np.zeros(0, dtype=bool)

    def allocate(self, n_envs):
        super().allocate(n_envs)
        self.on_approach = np.zeros(n_envs, dtype=bool)
        self.done = np.zeros(n_envs, dtype=bool)
        self.angle_left = np.zeros(n_envs)
        self.theta_prev = np.zeros(n_envs)

    def reset_envs(self, mask):
        super().reset_envs(mask)
        self.on_approach[mask] = False
        self.done[mask] = False

    def decode_pose(self, obs):
        q = trailer_decode(obs, self.constants.angle_mask)  # (x, y, phi, theta_0..theta_N)
        pose = np.stack([q[:, 0], q[:, 1], wrap(q[:, 3])], axis=-1)
        return q, pose, q[:, 2]

    def approach_needed(self, e: np.ndarray) -> float:
        """The straight distance the trailers need to align to align_tol (>= `approach`)."""
        a = float(np.max(np.abs(wrap(e[3:])))) if e.shape[0] > 3 else 0.0
        return max(self.approach, self.total_length * math.log(max(1.0, a / self.align_tol)))

    def plan_path(self, e, pose):
        """Dubins to the entry (-a, 0, 0) of the approach line, a >= `approach_needed`, the a
        (on a 0.25 m grid, or the car's own -x) that gives the shortest path; [] (= start the
        approach) when the car already is on the line with enough room."""
        x, y, th = pose
        need = self.approach_needed(e)
        if -x >= need and abs(y) < self.corridor[0] and abs(th) < self.corridor[1]:
            return []
        best, best_len = None, math.inf
        for a in [need + 0.25 * k for k in range(25)] + ([-x] if -x > need else []):
            # a path to (-a, 0) is at least as long as the straight line there: an entry
            # whose bound already exceeds the best total (by more than rounding) cannot win
            if math.hypot(x + a, y) + a > best_len * (1.0 + 1e-9) + 1e-9:
                continue
            segs = dubins_segments(pose, (-a, 0.0, 0.0), self.R)
            total = sum(s for _, s in segs) + a
            if total < best_len:
                best, best_len = segs, total
        return best

    def _plan_row(self, i, e, pose):
        segs = super()._plan_row(i, e, pose)
        if not segs:  # on the line (or a planner failure): the line-following approach
            self.on_approach[i] = True
        else:  # an arc ends on its heading change (measured), not on its planned length
            self.angle_left[i] = abs(segs[0][1]) / self.R
            self.theta_prev[i] = pose[2]
        return segs

    def near(self, e, pose):
        return self.on_approach | self.done

    def _act(self, obs):
        e, pose, _ = self._decode_once(obs)
        # arcs: the distance left is the heading change left (a model error in l changes the
        # arc's radius, not the heading it must reach); passed: re-plan now
        arc = (self.stage == DRIVE) & (self.turn != 0)
        if arc.any():
            self.angle_left[arc] -= self.turn[arc] * wrap(pose[arc, 2] - self.theta_prev[arc])
            left = self.angle_left[arc]
            self.remaining[arc] = np.where(left > 0, left * self.R, 0.0)
            ended = np.flatnonzero(arc)[left <= 0]
            self.stage[ended] = PLAN
        self.theta_prev[:] = pose[:, 2]
        u = super()._act(obs)  # rows on the approach or done are in the local stage: u = 0
        self.done |= self.on_approach & (pose[:, 0] >= 0.0)
        self.on_approach &= ~self.done
        rows = self.on_approach
        if rows.any():
            # line following, forward: y' = v theta, theta' = v kappa in the distance s; the
            # curvature kappa = -(y / L^2 + 2 theta / L) gives y'' + (2/L) y' + y / L^2 = 0
            # (critically damped, distance constant L), realized by phi = atan(l kappa)
            # within the stop, at the bounded steering rate
            L = self.line_length
            kappa = -(pose[rows, 1] / L**2 + 2.0 * pose[rows, 2] / L)
            phi_d = np.clip(np.arctan(self.l * kappa), -self.phi_max, self.phi_max)
            um = self.constants.u_max
            u2 = np.clip((phi_d - self.phi_hat[rows]) / self.dt, -um[1], um[1])
            v = np.minimum(self.speed, np.maximum(-pose[rows, 0], 0.0) / self.dt)
            u[rows, 0] = v
            u[rows, 1] = u2
            self.phi_hat[rows] = np.clip(self.phi_hat[rows] + u2 * self.dt, -self.phi_max, self.phi_max)
        done = self.done
        if done.any():  # parked: the wheels straight, at rest
            u2 = np.clip(-self.phi_hat[done] / self.dt, -self.constants.u_max[1], self.constants.u_max[1])
            u[done, 0] = 0.0
            u[done, 1] = u2
            self.phi_hat[done] = np.clip(self.phi_hat[done] + u2 * self.dt, -self.phi_max, self.phi_max)
        return u
