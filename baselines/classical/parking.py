"""Global parking of the rear-drive car (CarLike-v0): Reeds-Shepp paths, re-planned at every join.

Outside the chained chart of section 7.8.1 (|theta_e| >= pi/2: half of the env's default
starts) no chained-form law applies. This agent parks from any start in three stages:

1. Plan. The shortest Reeds-Shepp path (Reeds & Shepp, Pacific J. Math. 145(2), 1990; the
   chapter's section 7.8 on optimal paths for a car moving both ways) from the measured rear
   axle pose (x_e, y_e, theta_e) to the goal pose, with the turning radius
   R = l / tan(phi_max) set by the steering stop. Paths come from the `rsplan` package
   (`rsplan.planner.path` with `length_tolerance=0`: strictly the shortest of its candidate
   words); `tests/classical/test_classical_parking.py` checks them independently: the end point of the
   path integrated in closed form (arcs and segments) against the goal, and the length
   against a brute-force numerical search over every Reeds-Shepp word (CSC, CCC, CCCC, CCSC,
   CSCC, CCSCC with both directions on every segment).
2. Track with the steering angle as a state of bounded rate. A Reeds-Shepp path is a
   sequence of arcs at the full steering stop and straight segments; its curvature jumps at
   the joins, which a car whose steering angle phi moves at |phidot| <= u_max[1] cannot
   follow while moving. So the agent stops at every join (u1 = 0), turns the wheels to the
   next segment's steering angle (phi* = +-phi_max or 0; u2 = (phi* - phi) / dt within
   u_max, i.e. at the full rate, and into the stop for an arc, so the arc's curvature is
   exactly the stop's), then drives the segment's length (signed: the direction switches at
   cusps) at `speed` with phi held. With phi held, the rear axle runs exactly on a circle,
   so a segment is executed open loop by distance; at the end of every segment the path is
   re-planned from the new measurement (feedback at the joins; by the principle of
   optimality the nominal re-plan is the rest of the old path).
3. Finish. Once the measured pose is within `near` of the goal (|(x_e, y_e)| < near_pos,
   |theta_e| < near_ang) the local stabilizer takes over for good: the iterative steering of
   the car's chained chart (`iterative.CarIterativeAgent`, section 7.8.1 chart, valid for
   |theta_e| < pi/2), which also returns phi to 0. Once its observations at rest have
   spread (sensor noise, or an input disturbance moving the car while it should rest) its
   sinusoidal plans are shorter (t1 = 0.09 s, T = 0.3 s per sinusoid instead of 0.3 s and
   1 s: 0.69 s per plan instead of 2.3 s; `IterativeAgent` noisy_timing). Every open-loop
   plan carries the input noise of its periods to its end: under the input-disturbance suite
   the 2.3 s plans left the car 0.01-0.1 m off the goal when the episode ended mid-plan (12
   of 65 episodes failed, all in this stage, with heading and phi within tolerance); the
   short plans let the feedback act three times as often. Without noise (the spread at rest
   is exactly 0) the plans are the long ones, which converge in fewer iterations.

Input-bias rejection (`PathParkingAgent.act`): the measured rear-axle speed along the heading
and the measured steering rate, minus the commanded ones, estimate an additive input bias
(exponential average, gain 0.02 per period); an estimate larger than 3 of its own standard
errors is subtracted from the command (with sensor noise the differences are too noisy and
nothing is compensated). Neither measurement involves the wheelbase l, so a model error in l
is not mistaken for a bias.

Drive: rear-wheel (7.27) and front-wheel (drive="front", section 7.5.1). The front-drive model
has the same paths (curvature tan(phi) / l) with the rear axle moving at u1 cos(phi): the agent
plans and tracks the rear axle and divides the driving command by cos(phi) at the output
(speed capped at u_max[0] cos(phi_max)).

What it reads: the goal-frame error (x_e, y_e, theta_e, phi_e) and the absolute phi of the
CarLike-v0 observation; constants l, phi_max (params), dt, u_max, the drive. It assumes the
goal has phi_f = 0 (the env's default).

Fallback: if the planner raises or returns no finite path, the agent hands over to the local
stabilizer (which itself outputs u = 0 outside its chart): never a NaN action.

Measured success (`nonholonomic-envs leaderboard --envs CarLike-v0 --agents
parking`, configs/leaderboard.yaml: the parallel-parking case plus 64 seeded default starts,
headings uniform on the circle, 30 s, dt = 0.05, u_max = (2, 2), nominal tolerance 0.05 m /
0.1 rad on theta and phi; defaults speed 1.5, near 0.1 m / 0.2 rad, min_segment 0.02):

    suite               rear drive   front drive (same suites, drive="front")
    nominal             100 %        100 %
    start_perturbed     100 %        100 %
    param_mismatch      100 %        100 %      (wheelbase +10 % in the agent's model)
    obs_noise            98.5 %      100 %
    input_disturbance   100 %         89.2 %

With the config's seed changed to 1 (65 other starts and draws, the same suites; rear drive)
obs_noise scores 98.5 % and input_disturbance 96.9 %. With the 2.3 s finishing plans
throughout, input_disturbance scored 81.5 % (seed 1: 73.8 %; front drive 80.0 %) and
obs_noise 95.4 %; with the short plans throughout (also without noise) 93.8 % (seed 1:
93.8 %), for 1.5 times the CPU time over the five suites (more iterations to converge).
Without the bias compensation the input-disturbance suite scored 20 %.
"""

from __future__ import annotations

import math

import numpy as np

from baselines.agents import Agent, EnvConstants
from baselines.classical.base import scale_to_bounds, wrap
from baselines.classical.car import car_decode
from baselines.classical.iterative import CarIterativeAgent

__all__ = ["rs_segments", "integrate_segments", "end_pose", "CarParkingAgent", "turning_radius"]

#: stages of the per-env state machine
PLAN, STEER, DRIVE, LOCAL = 0, 1, 2, 3


def turning_radius(l: float, phi_max: float) -> float:
    """R = l / tan(phi_max): the rear axle's smallest turning radius (7.27) at the stop."""
    return float(l) / math.tan(float(phi_max))


def rs_segments(start, R: float) -> list[tuple[int, float]]:
    """The shortest Reeds-Shepp path from pose `start` (x, y, theta) to the origin.

    Returns [(turn, s)]: turn +1 left, -1 right, 0 straight; s the signed arc length (m,
    negative: backwards). Raises RuntimeError if the planner gives no finite path.
    """
    from rsplan import planner

    x, y, th = (float(v) for v in start)
    p = planner.path((x, y, th), (0.0, 0.0, 0.0), float(R), 0.0, max(R, 0.5), length_tolerance=0.0)
    out = []
    for seg in p.segments:
        turn = {"left": 1, "right": -1, "straight": 0}[seg.type]
        s = float(seg.direction) * abs(float(seg.length))
        if not math.isfinite(s):
            raise RuntimeError("Reeds-Shepp planner returned a non-finite segment")
        if abs(s) > 1e-12:
            out.append((turn, s))
    return out


def end_pose(x: float, y: float, th: float, segs, R: float) -> tuple[float, float, float]:
    """`integrate_segments` on Python floats (the planners' inner loop; no array per call):
    the same operations, so the same bits (Python's float % rounds as numpy's)."""
    for turn, s in segs:
        if turn == 0:
            x, y = x + s * math.cos(th), y + s * math.sin(th)
        else:
            k = turn / R
            th1 = th + k * s
            x, y = x + (math.sin(th1) - math.sin(th)) / k, y - (math.cos(th1) - math.cos(th)) / k
            th = th1
    return x, y, (th + math.pi) % (2.0 * math.pi) - math.pi


def integrate_segments(start, segs, R: float) -> np.ndarray:
    """The rear axle pose after driving `segs` from `start`, in closed form (arcs of radius R)."""
    x, y, th = (float(v) for v in start)
    return np.array(end_pose(x, y, th, segs, R))


class PathParkingAgent(Agent):
    """Drive a re-planned path of arcs and segments with the steering angle as a bounded-rate
    state: stop, steer, drive one segment, re-plan (module docstring, stage 2).

    Subclasses give `decode_pose(obs) -> (e, pose (B, 3), phi (B,))`, `plan_path(e_i, pose_i)
    -> [(turn, s)]` (may raise: the fallback is the local stage), `near(e, pose)` (hand over to
    the local stage), the arc steering angle `arc_phi` and whether arcs are driven into the
    stop (`arcs_at_stop`), and `local` (an agent with `act(obs, active)`, or None: u = 0).

    speed: driving speed along the segments (m/s, <= u_max[0]); min_segment: leading path
    segments shorter than this (m) are skipped; phi_gain: gain of the steering-angle
    estimate's correction towards the measured phi (per period).
    """

    kind = "classical"
    arcs_at_stop = True

    def __init__(self, constants: EnvConstants, speed: float, min_segment: float, phi_gain: float) -> None:
        super().__init__(constants)
        if not 0 < speed:
            raise ValueError(f"speed must be > 0, got {speed}")
        if not 0 < phi_gain <= 1:
            raise ValueError(f"phi_gain must be in (0, 1], got {phi_gain}")
        if not min_segment >= 0:
            raise ValueError(f"min_segment must be >= 0, got {min_segment}")
        self.dt = float(constants.dt)
        self.l = float(constants.params.l)
        self.phi_max = float(constants.params.phi_max)
        #: front-wheel drive (section 7.5.1): u1 is the front wheel's speed, u1 cos(phi) the rear
        #: axle's; the agents plan and track the rear axle and convert at the output
        self.front = constants.extra.get("drive", "rear") == "front"
        top = float(constants.u_max[0]) * (math.cos(self.phi_max) if self.front else 1.0)
        self.speed = min(float(speed), top)
        self.min_segment = float(min_segment)
        self.phi_gain = float(phi_gain)
        self.arc_phi = self.phi_max
        self.local = None
        self.stage = np.zeros(0, dtype=np.int64)
        self.turn = np.zeros(0, dtype=np.int64)
        self.remaining = np.zeros(0)
        self.replans = np.zeros(0, dtype=np.int64)
        self.phi_hat = np.zeros(0)
        self.over = np.zeros(0, dtype=np.int64)
        self._fresh = np.zeros(0, dtype=bool)
        self._bias = np.zeros((0, 2))
        self._bias_var = np.zeros((0, 2))
        self._valid = np.zeros(0, dtype=bool)
        self._prev = None

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.stage = np.full(n_envs, PLAN, dtype=np.int64)
        self.turn = np.zeros(n_envs, dtype=np.int64)
        self.remaining = np.zeros(n_envs)
        self.replans = np.zeros(n_envs, dtype=np.int64)
        self.phi_hat = np.zeros(n_envs)
        self.over = np.zeros(n_envs, dtype=np.int64)
        self._fresh = np.ones(n_envs, dtype=bool)
        self._bias = np.zeros((n_envs, 2))
        self._bias_var = np.zeros((n_envs, 2))
        self._valid = np.zeros(n_envs, dtype=bool)
        self._prev = None
        if self.local is not None:
            self.local.allocate(n_envs)
            self.local.reset_envs(np.ones(n_envs, dtype=bool))

    def reset_envs(self, mask: np.ndarray) -> None:
        self.stage[mask] = PLAN
        self.turn[mask] = 0
        self.remaining[mask] = 0.0
        self.replans[mask] = 0
        self._fresh[mask] = True
        if self._bias.shape[0] == mask.shape[0]:
            self._bias[mask] = 0.0
            self._bias_var[mask] = 0.0
            self._valid[mask] = False  # no difference across an episode start
        if self.local is not None:
            self.local.reset_envs(mask)

    # hooks ---------------------------------------------------------------------------------
    def decode_pose(self, obs: np.ndarray):
        raise NotImplementedError

    def plan_path(self, e: np.ndarray, pose: np.ndarray) -> list[tuple[int, float]]:
        raise NotImplementedError

    def near(self, e: np.ndarray, pose: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _plan_row(self, i: int, e: np.ndarray, pose: np.ndarray) -> list[tuple[int, float]] | None:
        """The path of env i from its measurement, leading leftovers dropped (None: no path)."""
        try:
            segs = self.plan_path(e, pose)
        except Exception:  # noqa: BLE001 - any planner failure: the documented fallback
            segs = None
        self.replans[i] += 1
        # the leftover of a segment just driven (measurement rounding, float32 observations)
        # is not worth a steering manoeuvre
        while segs and abs(segs[0][1]) < self.min_segment:
            segs = segs[1:]
        return segs

    #: input-bias estimate: EMA gain per period, and the significance (in standard errors) an
    #: estimate needs before it is compensated
    bias_gain: float = 0.02
    bias_z: float = 3.0

    def act(self, obs: np.ndarray) -> np.ndarray:
        """`_act` plus input-bias rejection: the measured rear-axle speed along the heading and
        the measured steering rate (7.27: xdot cos(theta) + ydot sin(theta) = u1,
        phidot = u2 off the stop; neither involves l) minus the commanded inputs estimate an
        additive input bias (exponential average); an estimate significant against its own
        spread (sensor noise makes the differences noisy) is subtracted from the command."""
        decoded = self.decode_pose(obs)
        # `_act` (and a subclass's) reads the same observation: decoded once per step
        self._decoded = (obs, decoded)
        _, pose, phi = decoded
        B = pose.shape[0]
        if self._bias.shape[0] != B:
            self._bias = np.zeros((B, 2))
            self._bias_var = np.zeros((B, 2))
            self._prev = None
        if self._prev is not None:
            p0, f0, u0, ok0 = self._prev
            th = p0[:, 2] + 0.5 * wrap(pose[:, 2] - p0[:, 2])
            v = ((pose[:, 0] - p0[:, 0]) * np.cos(th) + (pose[:, 1] - p0[:, 1]) * np.sin(th)) / self.dt
            w = wrap(phi - f0) / self.dt
            r = np.stack([v - u0[:, 0], w - u0[:, 1]], axis=-1)
            # steering rate: only where neither sample is at the stop (the stop zeroes phidot)
            free = ok0 & (np.abs(phi) < self.phi_max - 0.02)
            upd = np.stack([self._valid, free & self._valid], axis=-1)
            a = self.bias_gain
            d = r - self._bias
            self._bias = np.where(upd, self._bias + a * d, self._bias)
            self._bias_var = np.where(upd, (1 - a) * (self._bias_var + a * d * d), self._bias_var)
        try:
            u = self._act(obs)
        finally:
            self._decoded = None
        se = np.sqrt(self._bias_var * self.bias_gain / (2 - self.bias_gain))
        comp = np.where(np.abs(self._bias) > self.bias_z * se, self._bias, 0.0)
        cmd = u - comp
        if self.front:
            # front-wheel drive: the rear axle moves at u1 cos(phi), the path is the same
            # (curvature tan(phi) / l); the command is in rear-axle speed until here
            cmd[:, 0] = cmd[:, 0] / np.cos(np.clip(phi, -self.phi_max, self.phi_max))
        cmd = np.clip(cmd, -self.constants.u_max, self.constants.u_max)
        rear = cmd.copy()
        if self.front:
            rear[:, 0] = rear[:, 0] * np.cos(np.clip(phi, -self.phi_max, self.phi_max))
        self._prev = (pose.copy(), phi.copy(), rear, np.abs(phi) < self.phi_max - 0.02)
        self._valid = np.ones(B, dtype=bool)
        return cmd

    def _decode_once(self, obs: np.ndarray):
        """`decode_pose(obs)`, taken from `act`'s decoding of the same array if there is one
        (the arrays are read, never written)."""
        memo = getattr(self, "_decoded", None)
        if memo is not None and memo[0] is obs:
            return memo[1]
        return self.decode_pose(obs)

    def _act(self, obs: np.ndarray) -> np.ndarray:
        e, pose, phi_meas = self._decode_once(obs)
        B = e.shape[0]
        u = np.zeros((B, 2))
        planning = (self.stage == PLAN)
        handover = planning & self.near(e, pose)
        self.stage[handover] = LOCAL
        for i in np.flatnonzero(planning & ~handover):
            segs = self._plan_row(i, e[i], pose[i])
            if not segs:
                self.stage[i] = LOCAL
                continue
            self.turn[i], self.remaining[i] = segs[0]
            self.stage[i] = STEER
            self.over[i] = 0
        # phi estimate: the commanded steering rate integrated (clipped at the stop, as the
        # env's stop does), corrected towards the measurement by a first-order filter (the
        # measured phi may be noisy; driving into the stop removes any estimate error)
        new = self._fresh
        self.phi_hat[new] = phi_meas[new]
        self._fresh[:] = False
        self.phi_hat += self.phi_gain * (phi_meas - self.phi_hat)
        phi = self.phi_hat
        um2 = float(self.constants.u_max[1])
        target = self.turn * self.arc_phi
        stop_arc = (self.turn != 0) if self.arcs_at_stop else np.zeros(B, dtype=bool)
        # steer at rest to the segment's steering angle: into the stop (at the full rate, one
        # period beyond the estimate's reach) or to phi_hat = target
        steer = self.stage == STEER
        at_stop = steer & stop_arc & (self.turn * phi >= self.phi_max - 1e-9)
        self.over[at_stop] += 1
        # one full-rate period past the estimate's arrival covers an estimate error <= u_max2 dt
        ready = steer & stop_arc & (self.over >= 2)
        self.stage[ready] = DRIVE
        steer &= ~ready
        u[steer & stop_arc, 1] = self.turn[steer & stop_arc] * um2
        # other segments: the wheels to phi_hat = target, driving from the next period on
        aim = steer & ~stop_arc
        u[aim, 1] = np.clip((target[aim] - phi[aim]) / self.dt, -um2, um2)
        self.stage[aim & (np.abs(target - phi) <= um2 * self.dt)] = DRIVE
        # drive the segment's signed length with the wheels held (at the stop: pushed into it)
        drive = (self.stage == DRIVE) & ~aim
        if drive.any():
            step = np.sign(self.remaining[drive]) * np.minimum(self.speed * self.dt, np.abs(self.remaining[drive]))
            u[drive, 0] = step / self.dt
            u[drive, 1] = np.where(stop_arc[drive], self.turn[drive] * um2, 0.0)
            self.remaining[drive] -= step
            over = drive & (np.abs(self.remaining) < 1e-12)
            self.stage[over] = PLAN
        local = self.stage == LOCAL
        if local.any() and self.local is not None:  # it advances only the envs handed over to it
            u[local] = self.local.act(obs, active=local)[local]
        u = scale_to_bounds(u, self.constants.u_max)
        # the estimate follows the commanded rate; beyond the stop the wheels stay at the stop
        self.phi_hat = np.clip(self.phi_hat + u[:, 1] * self.dt, -self.phi_max, self.phi_max)
        return u


class CarParkingAgent(PathParkingAgent):
    """Reeds-Shepp parking with stop-and-steer joins and a local finisher (module docstring).

    speed, min_segment, phi_gain: see `PathParkingAgent`; near_pos, near_ang: the hand-over
    region to the local stabilizer; local_kwargs: keyword arguments of `CarIterativeAgent`.
    """

    name = "parking"
    #: the finisher's sinusoidal plan timing (s) once noise is seen, module docstring stage 3
    NOISY_FINISH_TIMING = {"t1": 0.09, "T": 0.3}

    def __init__(self, constants: EnvConstants, speed: float = 1.5, near_pos: float = 0.1, near_ang: float = 0.2,
                 min_segment: float = 0.02, phi_gain: float = 0.2, **local_kwargs) -> None:
        super().__init__(constants, speed, min_segment, phi_gain)
        self.R = turning_radius(self.l, self.phi_max)
        self.near_pos, self.near_ang = float(near_pos), float(near_ang)
        self.local = CarIterativeAgent(constants, **{"noisy_timing": self.NOISY_FINISH_TIMING, **local_kwargs})

    def decode_pose(self, obs):
        e = car_decode(obs, self.constants.angle_mask)  # (x_e, y_e, theta_e, phi_e, phi)
        return e, e[:, :3], e[:, 4]

    def plan_path(self, e, pose):
        return rs_segments(pose, self.R)

    def near(self, e, pose):
        return (np.hypot(pose[:, 0], pose[:, 1]) < self.near_pos) & (np.abs(wrap(pose[:, 2])) < self.near_ang)
