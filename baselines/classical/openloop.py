"""Open-loop steering agents (section 7.8.1-7.8.2): plan once, replay by the agent's clock.

At the first step of an episode the agent reads the goal-frame error e0, maps it to chained
coordinates z0 = phi(e0) through a `ChainedChart`, plans a steering of the chained form
(7.45) from z0 to the chained image of the goal with one of the chapter's three methods
(`chained.plan_*`), integrates the plan (spectrally, `chained.input_sampler`) into the
physical inputs averaged over each control period, and from then on replays them by its own step counter, ignoring the
observations (it is open loop: no disturbance or model error is corrected). After the plan
ends it outputs u = 0.

Saturation: if a planned input exceeds u_max, the whole plan is time-scaled (v(t) ->
v(t/s)/s, s > 1): the system is driftless, so the path is unchanged and the inputs never hit
the bounds. The episode must then be long enough for the stretched plan (`plans[i]` holds
the per-step inputs, `scales[i]` the time scale). A plan that would exceed `max_plan_steps`
is not executed (u = 0); when that is already clear from the first time scale, it is decided
on a 1e-6 estimate of the inputs (`chained.InputSampler.estimate`; `scales[i]` then holds
that estimate's scale).

Accuracy: the replayed inputs are per-step averages, so the zero-order-hold error is O(dt^2):
measured |e| at the end of the plan < 5e-3 at dt = 0.05 and < 1e-4 at dt = 0.01 (unicycle,
chapter cases and random starts).

Cost: a plan is a pure function of (chart and its parameters, method, timing, dt, u_max,
e0), and integrating it (a few ms; the chart's input map at the Chebyshev nodes dominates
for the car) is most of an open-loop agent's CPU time; plans are therefore memoized (`_PLAN_CACHE`, least recently used, `PLAN_CACHE_SIZE` entries), so that
evaluations that start from the same first observation (the leaderboard's nominal, input
disturbance and perturbed-start suites) integrate each plan once.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from baselines.agents import EnvConstants
from baselines.classical.base import ClassicalAgent, scale_to_bounds, wrap
from baselines.classical.chained import ChainedChart, input_sampler, plan
from baselines.classical.unicycle import from_chained_inputs, to_chained

__all__ = ["UnicycleChart", "OpenLoopAgent", "PLAN_CACHE_SIZE"]

#: Number of memoized plans (each a (K, m) float array, K <= a few thousand steps).
PLAN_CACHE_SIZE = 4096
_PLAN_CACHE: "OrderedDict[tuple, tuple[np.ndarray, float]]" = OrderedDict()


def _exact(v) -> object:
    """A hashable, exact stand-in for a parameter value (array reprs round to 8 digits)."""
    if isinstance(v, np.ndarray):
        return (v.dtype.str, v.shape, v.tobytes())
    return repr(v)


def _chart_key(chart: ChainedChart) -> tuple:
    """The chart's class and its parameters, e.g. the car's wheelbase l, the trailer lengths."""
    return (type(chart).__module__, type(chart).__qualname__, tuple(sorted((k, _exact(v)) for k, v in vars(chart).items())))


class UnicycleChart(ChainedChart):
    """z = (theta, x c + y s, x s - y c), u = (v2 + z3 v1, v1): global (section 7.8.2)."""

    n = 3

    def to_z(self, e):
        e = np.array(e, dtype=float, copy=True)
        e[..., 2] = wrap(e[..., 2])
        return to_chained(e)

    def inputs(self, z, v):
        return from_chained_inputs(z, v)


class OpenLoopAgent(ClassicalAgent):
    """Open-loop steering planned in chained form from the first observation (section 7.8.1).

    method: "sinusoidal", "piecewise" or "polynomial"; timing: the planner's keyword
    arguments (durations T, t1; intermediate-point thresholds). Per-env plans (arrays of
    averaged inputs) are built on the first step after `episode_start` and replayed.
    """

    def __init__(self, constants: EnvConstants, chart: ChainedChart, method: str, **timing) -> None:
        super().__init__(constants)
        self.chart, self.method = chart, method
        self.timing = {**chart.default_timing(method), **timing}
        self.name = method
        self.plans: list[np.ndarray | None] = []
        self.scales: list[float] = []
        self._pending = np.zeros(0, dtype=bool)  # envs whose plan is made at their next step
        self._pack()

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.plans = [None] * n_envs
        self.scales = [1.0] * n_envs
        self._pending = np.ones(n_envs, dtype=bool)
        self._pack()

    def reset_envs(self, mask):
        super().reset_envs(mask)
        for i in np.flatnonzero(mask):
            self.plans[i] = None
        self._pending[mask] = True

    #: rows of dead plan stretches tolerated in the packed array beyond the live plans' size
    pack_slack: int = 4096

    def _pack(self, rows: np.ndarray | None = None) -> None:
        """All plans in one (sum K_i, m) array with per-env offsets: `control` is one gather.

        rows: only these envs' plans changed; they are appended (the rows' old stretches are
        left unused until the array holds twice the live plans, then it is rebuilt), so an
        iterative agent re-planning a few envs does not copy every env's plan each time.
        """
        if rows is None or self._length.shape[0] != len(self.plans):
            lengths = np.array([0 if p is None else p.shape[0] for p in self.plans], dtype=np.int64)
            self._length = lengths
            self._offset = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
            parts = [p for p in self.plans if p is not None and p.shape[0]]
            self._flat = np.concatenate(parts) if parts else np.zeros((0, self.constants.m))
            return
        rows = np.asarray(rows, dtype=np.int64)
        lengths = np.array([0 if self.plans[i] is None else self.plans[i].shape[0] for i in rows], dtype=np.int64)
        self._length[rows] = lengths
        self._offset[rows] = self._flat.shape[0] + np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        parts = [self.plans[i] for i in rows if self.plans[i] is not None and self.plans[i].shape[0]]
        if parts:
            self._flat = np.concatenate([self._flat, *parts])
        if self._flat.shape[0] > 2 * int(self._length.sum()) + self.pack_slack:
            self._pack()

    #: Longest plan (in control periods) the agent executes. Near a chart limit of the chained
    #: transformation (heading +-pi/2 for the car) z0 is huge and the time-scaled plan would
    #: last ~1e16 s; such a start gets no plan (u = 0, as after a plan) instead of an error.
    max_plan_steps: int = 100_000
    #: Same for a start whose chained image is astronomically far (|z| > this; e.g. the
    #: N-trailer with theta_N at +-pi/2, where tan gives ~1e16): planning would overflow.
    max_chart_norm: float = 1e6

    def make_plan(self, e0: np.ndarray) -> tuple[np.ndarray, float]:
        """Per-step inputs (K, m) steering e0 to the goal within u_max, and the time scale used.

        Memoized (read-only arrays): see the module docstring.
        """
        e0 = np.ascontiguousarray(e0, dtype=float)
        key = (self._plan_key(), e0.tobytes())
        hit = _PLAN_CACHE.get(key)
        if hit is not None:
            _PLAN_CACHE.move_to_end(key)
            return hit
        u, s = self._make_plan(e0)
        u.flags.writeable = False
        _PLAN_CACHE[key] = (u, s)
        if len(_PLAN_CACHE) > PLAN_CACHE_SIZE:
            _PLAN_CACHE.popitem(last=False)
        return u, s

    def _plan_key(self) -> tuple:
        """Everything but e0 that a plan depends on. Built once per timing dict: an iterative
        agent looks plans up every few steps, and the chart's and timing's exact stand-ins cost
        more than the lookup itself. Rebuilt if the timing, dt, u_max or max_plan_steps are
        replaced (the chart's parameters are fixed at construction)."""
        stamp = (id(self.timing), len(self.timing), self.dt, self.max_plan_steps, id(self.constants))
        memo = self.__dict__.setdefault("_keys", {})
        hit = memo.get(stamp)
        if hit is None:
            key = (_chart_key(self.chart), self.method, tuple(sorted((k, _exact(v)) for k, v in self.timing.items())),
                   float(self.dt), tuple(np.asarray(self.constants.u_max, dtype=float).ravel()), self.max_plan_steps)
            # the timing dict is kept alive with its key, so its id is not reused by another
            hit = memo[stamp] = (self.timing, key)
        return hit[1]

    def plan_from(self, z0: np.ndarray):
        """The chained-form plan from z0 to the goal (`chained.plan`); None: no plan (u = 0)."""
        return plan(self.method, z0, self.chart.goal_z(), **self.timing)

    def _make_plan(self, e0: np.ndarray) -> tuple[np.ndarray, float]:
        none = np.zeros((0, self.constants.m))
        z0 = self.chart.to_z(e0[None])[0]
        if not np.all(np.isfinite(z0)) or np.max(np.abs(z0)) > self.max_chart_norm:
            return none, 1.0
        p = self.plan_from(z0)
        if p is None:
            return none, 1.0
        s = 1.0
        sample = input_sampler(p, z0, self.chart)
        # the first time scale below, from a 1e-6 estimate: a plan that would need far more
        # than max_plan_steps is rejected without resolving its inputs to full accuracy
        # (near a chart singularity that is costly and pointless); the margin 2 covers the
        # estimate's error many times over. The estimate's averages are only sampled when
        # its peak input (>= every average, up to the interpolant between nodes) allows it.
        hopeless = max(1.0, 2.0 * self.max_plan_steps * self.dt / (1.02 * p.duration)) if p.duration > 0 else np.inf
        if np.max(sample.estimate_peak() / self.constants.u_max) > hopeless:
            est = sample.estimate(self.dt, s)
            ratio = float(np.max(np.abs(est) / self.constants.u_max)) if est.size else 0.0
            if ratio > hopeless:
                return none, ratio * 1.02
        u = sample(self.dt, s)
        for _ in range(6):
            ratio = float(np.max(np.abs(u) / self.constants.u_max)) if u.size else 0.0
            if ratio <= 1.0:
                break
            s *= ratio * 1.02
            if not p.duration * s / self.dt <= self.max_plan_steps:
                return none, s
            u = sample(self.dt, s)
        if not np.all(np.isfinite(u)):
            return none, s
        return u, s

    def update(self, e, t):
        todo = np.flatnonzero(self._pending)
        if todo.size:
            for i in todo:
                self.plans[i], self.scales[i] = self.make_plan(e[i])
            self._pending[todo] = False
            self._pack()

    def act(self, obs: np.ndarray) -> np.ndarray:
        if self._pending.any():
            return super().act(obs)
        # every env replays its plan: the observation is not needed, skip decoding it; the
        # step counter is the clock (control(e, t) with t = steps * dt gives the same)
        u = self._replay(self.steps)
        self.steps += 1
        return scale_to_bounds(u, self.constants.u_max)

    def control(self, e, t):
        """The planned input of the current step (t = k dt), 0 after the plan; e is ignored."""
        k = np.broadcast_to(np.rint(np.asarray(t) / self.dt).astype(np.int64), (e.shape[0],))
        return self._replay(k)

    def _replay(self, k: np.ndarray) -> np.ndarray:
        """Row k[i] of plan i ((B,) step indices), 0 outside the plan."""
        u = np.zeros((k.shape[0], self.constants.m))
        live = (k >= 0) & (k < self._length)
        u[live] = self._flat[self._offset[live] + k[live]]
        return u
