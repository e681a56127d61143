"""Iterative steering of the chained form: the open-loop plans of section 7.8.1, re-planned.

The chapter concludes (section 7.8) that open-loop steering is not robust: a plan computed
from the first observation carries every disturbance, model error and measurement error to
its end. Lucibello & Oriolo (Automatica 37(1), 2001, "Robust stabilization via iterative
state steering with an application to chained-form systems") answer it by *iterating* the
open-loop steering: at t_k = k T (here: at the end of each plan) the steering from the
measured state to the goal is computed afresh and applied for one period.

Homogeneous effort. The chained form (7.45) is homogeneous under the dilation
delta_lambda(z) = (lambda z1, lambda z2, lambda^2 z3, ..., lambda^{n-1} z_n) with inputs
(lambda v1, lambda v2): if v(t) steers z0 to 0 in time T, lambda v(t) steers delta_lambda z0
to 0 in the same T. With the homogeneous norm rho(z) = max_i |z_i|^{1/r_i} (weights
r = (1, 1, 2, ..., n-1)) the agent plans from the normalized point zhat = delta_{1/rho} z0
(on the unit homogeneous sphere, where the planners' fixed timing and intermediate-point
thresholds are well conditioned) and multiplies the planned inputs by rho. Hence
|v(t)| <= K rho(z0) with K the planner's bound on the unit sphere: the steering effort scales
with the homogeneous size of the error, which is the property the iteration needs.

Convergence condition (stated after Lucibello & Oriolo 2001; the paper's exact constants are
not reproduced here): let F be the one-period map of the perturbed closed loop (plan from the
measured state, apply it). If the nominal steering is exact and homogeneously bounded as
above, and the perturbation (model error, input gain, disturbance) is itself bounded by a
homogeneous function of the state and input of degree >= 1 with a small enough gain, then
rho(e_{k+1}) <= gamma rho(e_k) with gamma < 1 near the goal, and the iterates converge
exponentially, rho(e_k) <= gamma^k rho(e_0). The perturbation must vanish at the goal (it does
for an input-gain or parameter mismatch and a perturbed start); a constant input bias or
persistent measurement noise does not, and the iteration then converges to a neighbourhood
whose size is set by the perturbation (the `input_disturbance` and `obs_noise` suites).

Measurement at rest. Each plan ends at the (nominal) goal with the system at rest; the agent
then holds u = 0 for `rest_steps - 1` control periods and plans from the average of the
`rest_steps` observations made at rest (the true state does not move, so averaging only
removes sensor noise). The first plan of an episode is made from the first observation.
The spread of the observations at rest (pooled over the episode's rest windows) estimates the
sensor noise; an averaged error within `noise_z` standard errors of zero in every coordinate
is not distinguishable from the goal and gets no plan: the agent keeps measuring, the
averaging window grows (tested again every `rest_steps` samples) until the mean error is
resolved from the noise or the episode ends. A plan
from pure noise would move the system by ~rho ~ sqrt(noise) (the z3 weight is 2) and could be
cut by the episode's end mid-way.

Saturation: a plan whose per-period inputs exceed u_max is time-scaled (as in
`openloop.OpenLoopAgent`); near the goal the effort is small and the plan runs in T.

Fallback (never a NaN action): if the state is outside the chart, the chart image is not
finite, the planner raises (singular system, bad input), or the plan's inputs are not finite,
the agent applies u = 0 for `rest_steps` periods and tries again from the new measurement.
Below `rho_min` no plan is made (u = 0; the agent keeps measuring).

What it reads: the goal-frame error e decoded from the observation (angles as cos/sin), mapped
to chained coordinates by a `ChainedChart`: the unicycle's global chart (section 7.8.2), the
identity for ChainedForm-v0, the car's local chart (section 7.8.1; valid for
|theta_e| < pi/2, |phi| < pi/2) and the N-trailer's flat-output chart (`trailer.TrailerChart`,
valid for |theta_N| < pi/2, no joint at +-pi/2). Constants: dt, u_max and the system's
parameters (the car's wheelbase, the trailer lengths) from `EnvConstants`.

Measured success (`nonholonomic-envs leaderboard --envs Unicycle-v0
ChainedForm-v0 --agents iterative`, configs/leaderboard.yaml: 64 seeded random starts plus
the chapter's cases, 20 s, dt = 0.05, nominal tolerance; defaults sinusoidal, t1 = 0.3 s,
T = 1 s, rest_steps = 5, noise_z = 4):

    suite               Unicycle-v0 (66)   ChainedForm-v0 n = 4 (64)
    nominal             100 %              100 %
    start_perturbed     100 %              100 %
    param_mismatch       97.0 %            100 %
    obs_noise            97.0 %             93.8 %
    input_disturbance    21.2 %              7.8 %   (constant bias: not vanishing at the goal)

(the one-shot open-loop plans score 0-8 % in the three robustness suites). With the
polynomial or piecewise planner (T = 3 s) the n = 4 chained form scored 67 % / 88 % nominal
(their intermediate point makes long, time-scaled plans), hence the sinusoidal default.
On CarLike-v0 and NTrailer-v0 the agent is local (the charts' domains above); it is the
finishing stage of `parking.CarParkingAgent` on the car.
"""

from __future__ import annotations

import numpy as np

from baselines.agents import EnvConstants
from baselines.classical.base import scale_to_bounds
from baselines.classical.chained import ChainedChart, Plan, Segment, plan
from baselines.classical.openloop import OpenLoopAgent

__all__ = ["homogeneous_weights", "homogeneous_norm", "dilate", "IterativeAgent", "homogeneous_plan",
           "unicycle_iterative", "chained_iterative", "CarIterativeAgent", "TrailerIterativeAgent"]


def homogeneous_weights(n: int) -> np.ndarray:
    """Dilation weights r = (1, 1, 2, ..., n-1) of the n-dimensional chained form (7.45)."""
    return np.concatenate([[1.0], np.arange(1, n, dtype=float)])


def homogeneous_norm(z: np.ndarray) -> np.ndarray:
    """rho(z) = max_i |z_i|^{1/r_i} (..., n) -> (...): rho(delta_lambda z) = lambda rho(z)."""
    z = np.asarray(z, dtype=float)
    r = homogeneous_weights(z.shape[-1])
    return np.max(np.abs(z) ** (1.0 / r), axis=-1)


def dilate(z: np.ndarray, lam: float | np.ndarray) -> np.ndarray:
    """delta_lambda(z) = (lambda^{r_i} z_i)."""
    z = np.asarray(z, dtype=float)
    lam = np.asarray(lam, dtype=float)[..., None]
    return z * lam ** homogeneous_weights(z.shape[-1])


def homogeneous_plan(method: str, z0: np.ndarray, **timing) -> Plan:
    """A plan steering z0 to 0 whose inputs scale with rho(z0) (module docstring).

    Plans from zhat = delta_{1/rho} z0 with the chapter's planner `method` and multiplies its
    inputs by rho: by the homogeneity of (7.45) the result steers z0 itself to 0 in the same
    time. rho(z0) must be > 0.
    """
    z0 = np.asarray(z0, dtype=float)
    rho = float(homogeneous_norm(z0))
    if not rho > 0.0 or not np.isfinite(rho):
        raise ValueError(f"z0 must be finite and nonzero, got rho(z0) = {rho}")
    p = plan(method, dilate(z0, 1.0 / rho), np.zeros_like(z0), **timing)
    segs = tuple(Segment(seg.duration, (lambda f: (lambda t: tuple(rho * np.asarray(x) for x in f(t))))(seg.v)) for seg in p.segments)
    return Plan(segs, p.method)


class IterativeAgent(OpenLoopAgent):
    """Iterative steering (Lucibello & Oriolo 2001) of a system with a chained chart.

    method: the chapter's planner ("sinusoidal", "polynomial" or "piecewise"); timing: its
    keyword arguments (one iteration lasts the plan's duration, longer only if time-scaled
    for u_max); rest_steps: observations averaged at rest before each re-plan (>= 1);
    rho_min: homogeneous error below which no plan is made; noise_z: no plan either when every
    coordinate of the averaged error is within noise_z standard errors of zero (the standard
    error from the pooled spread of the observations at rest: 0 without sensor noise).
    noisy_timing: planner keyword arguments used instead of `timing` for an env once its
    observations at rest have spread (sensor noise, or an input disturbance moving the system
    while it should rest; the spread is exactly 0 otherwise): e.g. shorter plans, so that
    less noise accumulates in each open-loop stretch. None: `timing` throughout.
    """

    #: defaults per chart dimension n (planner timing on the unit homogeneous sphere)
    DEFAULT_TIMING = {"sinusoidal": {"t1": 0.3, "T": 1.0}, "polynomial": {"T": 3.0}, "piecewise": {"T": 3.0}}

    def __init__(self, constants: EnvConstants, chart: ChainedChart, method: str = "sinusoidal", rest_steps: int = 5,
                 rho_min: float = 1e-4, noise_z: float = 4.0, noisy_timing: dict | None = None, **timing) -> None:
        if int(rest_steps) < 1:
            raise ValueError(f"rest_steps must be >= 1, got {rest_steps}")
        if not rho_min >= 0:
            raise ValueError(f"rho_min must be >= 0, got {rho_min}")
        if not np.allclose(chart.goal_z(), 0.0, atol=1e-12):
            raise ValueError("the chart must map the goal to z = 0 (the dilation's centre)")
        super().__init__(constants, chart, method, **{**self.DEFAULT_TIMING.get(method, {}), **timing})
        self.name = "iterative"
        self.rest_steps = int(rest_steps)
        self.rho_min = float(rho_min)
        self.k0 = np.zeros(0, dtype=np.int64)
        self.noise_z = float(noise_z)
        self._acc = self._sq = self._ss = np.zeros((0, chart.n))
        self._count = self._dof = np.zeros(0, dtype=np.int64)
        self.iterations = np.zeros(0, dtype=np.int64)
        self._noisy_timing = None if noisy_timing is None else {**self.timing, **noisy_timing}

    #: a pooled spread at rest (per-sample std) above this counts as noise; identical samples
    #: leave < 1e-6 by the rounding of the running sums for errors up to 25 (random samples,
    #: windows of 5-20); the leaderboard's sensor noise and input-noise drift are >= 1e-3
    noise_floor: float = 1e-5

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.k0 = np.zeros(n_envs, dtype=np.int64)
        self._acc = np.zeros((n_envs, 0))  # sized by the decoded error at the first act
        self._sq = np.zeros((n_envs, 0))
        self._ss = np.zeros((n_envs, 0))
        self._count = np.zeros(n_envs, dtype=np.int64)
        self._dof = np.zeros(n_envs, dtype=np.int64)
        self.iterations = np.zeros(n_envs, dtype=np.int64)

    def reset_envs(self, mask):
        super().reset_envs(mask)
        self.k0[mask] = 0
        self._acc[mask] = 0.0
        self._count[mask] = 0
        self._dof[mask] = 0
        if self._sq.shape == self._acc.shape:
            self._sq[mask] = 0.0
            self._ss[mask] = 0.0
        self.iterations[mask] = 0

    def in_domain(self, e0: np.ndarray) -> bool:
        """Whether the decoded error lies where the chart is used (all of it by default)."""
        return True

    def _make_plan(self, e0: np.ndarray):
        if not self.in_domain(e0):  # outside the chart's working domain: no plan (u = 0)
            return np.zeros((0, self.constants.m)), 1.0
        return super()._make_plan(e0)

    def plan_from(self, z0: np.ndarray):
        rho = float(homogeneous_norm(z0))
        if not np.isfinite(rho) or rho <= self.rho_min:
            return None
        try:
            return homogeneous_plan(self.method, z0, **self.timing)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return None  # fallback: u = 0, re-plan after the next rest

    def act(self, obs: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """The batch's actions; `active` (B,) bool: only those envs advance (plan, clock),
        the others get u = 0 and keep their state (for a composite agent that hands some envs
        over to this one)."""
        e = self.decode(obs)
        on = np.ones(e.shape[0], dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if self._acc.shape != e.shape:
            self._acc = np.zeros(e.shape)
            self._sq = np.zeros(e.shape)
            self._ss = np.zeros(e.shape)
        d = e.shape[1]
        local = self.steps - self.k0
        replan = self._pending & on
        # envs whose plan is over: measure at rest, re-plan at the last rest step
        resting = on & ~self._pending & (local >= self._length)
        if resting.any():
            idx = np.flatnonzero(resting)
            first = self._count[idx] == 0
            ref = np.where(first[:, None], e[idx], self._acc[idx] / np.maximum(self._count[idx], 1)[:, None])
            # angles unwrapped around the running mean (the system is at rest)
            mask = self._angle_columns(d)
            x = e[idx].copy()
            x[:, mask] = ref[:, mask] + np.angle(np.exp(1j * (x[:, mask] - ref[:, mask])))
            self._acc[idx] += x
            self._sq[idx] += x * x
            self._count[idx] += 1
            # a test every rest_steps samples; while the error is at noise level the window
            # keeps growing (the mean sharpens as 1/sqrt(M), one long test rather than many
            # independent short ones, which would raise false alarms)
            done = idx[(self._count[idx] >= self.rest_steps) & (self._count[idx] % self.rest_steps == 0)]
            if done.size:
                M = self._count[done][:, None].astype(float)
                mean = self._acc[done] / M
                # sensor noise: the spread of the samples at rest, pooled over the episode's
                # finished windows and the current one
                within = np.maximum(self._sq[done] - M * mean * mean, 0.0)
                dof = (self._dof[done] + self._count[done] - 1)[:, None]
                sigma = np.sqrt((self._ss[done] + within) / np.maximum(dof, 1))
                noise_level = np.all(np.abs(mean) <= self.noise_z * sigma / np.sqrt(M), axis=-1)
                go = done[~noise_level]
                self._ss[go] += within[~noise_level]
                self._dof[go] += self._count[go] - 1
                e = e.copy()
                e[done] = mean
                replan[go] = True
        todo = np.flatnonzero(replan)
        if todo.size:
            quiet = self.timing
            noisy = np.zeros(todo.size, dtype=bool)
            if self._noisy_timing is not None and self._ss.shape[1]:
                noisy = np.any(self._ss[todo] > self.noise_floor**2 * np.maximum(self._dof[todo], 1)[:, None], axis=-1)
            try:
                for j, i in enumerate(todo):
                    self.timing = self._noisy_timing if noisy[j] else quiet  # (make_plan reads self.timing)
                    self.plans[i], self.scales[i] = self.make_plan(e[i])
                    self.k0[i] = self.steps[i]
                    self._acc[i] = 0.0
                    self._sq[i] = 0.0
                    self._count[i] = 0
                    self.iterations[i] += 1
            finally:
                self.timing = quiet
            self._pending[todo] = False
            self._pack(todo)
        u = self._replay(self.steps - self.k0)
        u[~on] = 0.0
        self.steps += on
        return scale_to_bounds(u, self.constants.u_max)

    def _angle_columns(self, d: int) -> np.ndarray:
        """Which decoded columns are angles (the env's mask; extra decoded columns are angles:
        the car's absolute phi)."""
        m = tuple(self.constants.angle_mask)
        return np.asarray((m + (True,) * d)[:d], dtype=bool)

    def control(self, e, t):
        raise NotImplementedError("IterativeAgent is observation-driven: use predict/act")


# ----- the systems' charts --------------------------------------------------------------------
from baselines.classical.car import CarChart, _CarDecode  # noqa: E402
from baselines.classical.chained import IdentityChart  # noqa: E402
from baselines.classical.openloop import UnicycleChart  # noqa: E402
from baselines.classical.trailer import _TrailerDecode, trailer_chart  # noqa: E402


def unicycle_iterative(c: EnvConstants, **kw) -> IterativeAgent:
    """Unicycle-v0 through its global chained chart (section 7.8.2)."""
    return IterativeAgent(c, UnicycleChart(), **kw)


def chained_iterative(c: EnvConstants, **kw) -> IterativeAgent:
    """ChainedForm-v0 (any n): the observation is the chained error itself."""
    return IterativeAgent(c, IdentityChart(c.n), **kw)


class CarIterativeAgent(_CarDecode, IterativeAgent):
    """CarLike-v0 (rear drive) through the local chained chart of section 7.8.1.

    Plans only where |theta_e| <= `max_heading` (default 1.2 rad: the chart's sec^3(theta)
    input factor stays below 20; the chart itself ends at pi/2); elsewhere u = 0 (the agent
    keeps measuring). Measured on CarLike-v0 (default starts, heading uniform on the circle,
    30 s): 38.5 % nominal, 35.4 % obs_noise (the starts inside the chart park;
    `parking.CarParkingAgent` is the global agent); without the heading limit 41.5 % nominal.
    """

    def __init__(self, constants: EnvConstants, max_heading: float = 1.2, **kw) -> None:
        super().__init__(constants, CarChart(constants.params.l), **kw)
        if not 0 < max_heading < np.pi / 2:
            raise ValueError(f"max_heading must be in (0, pi/2), got {max_heading}")
        self.max_heading = float(max_heading)

    def in_domain(self, e0: np.ndarray) -> bool:
        return bool(abs(np.angle(np.exp(1j * e0[2]))) <= self.max_heading)


class TrailerIterativeAgent(_TrailerDecode, IterativeAgent):
    """NTrailer-v0 through the flat-output chained chart (`trailer.TrailerChart`).

    Plans only where |theta_N| and every joint angle |theta_i - theta_{i-1}| are <=
    `max_angle` (default 1.2 rad, inside the chart's pi/2 limits); elsewhere u = 0.

    Not registered for the leaderboard: measured from the default start of seed 0 (NTrailer-v0,
    u_max = (1, 2)), the homogeneous sinusoidal plan (t1 = 0.3 s, T = 1 s) needs a time scale
    of 1.8e3 (N = 1) and 9.5e4 (N = 2) to respect the input bounds, beyond `max_plan_steps`:
    no plan is executed (u = 0), and each rejected plan costs 0.1-0.3 s of CPU. The N-trailer's
    global agent is `trailer_parking.TrailerParkingAgent`.
    """

    def __init__(self, constants: EnvConstants, max_angle: float = 1.2, **kw) -> None:
        super().__init__(constants, trailer_chart(constants), **kw)
        if not 0 < max_angle < np.pi / 2:
            raise ValueError(f"max_angle must be in (0, pi/2), got {max_angle}")
        self.max_angle = float(max_angle)

    def in_domain(self, e0: np.ndarray) -> bool:
        th = e0[3:]  # (x, y, phi, theta_0..theta_N) in the goal frame
        rel = np.angle(np.exp(1j * np.diff(th)))
        return bool(abs(np.angle(np.exp(1j * th[-1]))) <= self.max_angle and np.all(np.abs(rel) <= self.max_angle))
