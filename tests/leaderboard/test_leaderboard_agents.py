"""Small local agents for the leaderboard tests, and checks that they do what they claim.

`register()` adds them to the agent registry (the leaderboard tests do it inside a fixture and
remove them afterwards; a subprocess gets them with `--plugin test_leaderboard_agents:register`).
They are deliberately simple, written from the formulas in the notes, independent of the
classical agents of `baselines.classical`:

* `lbt_polar`: the discontinuous polar feedback of Aicardi et al. (1995) on the unicycle;
* `lbt_openloop`: rotate-translate-rotate *planned once* from the first observation and
  replayed open loop (exact for the unperturbed unicycle, not robust);
* `lbt_slow`: u = 0 with a sleep per step; with `LBT_GATE=FILE` and `LBT_GATE_CELLS=DIR`, once
  DIR holds `LBT_GATE_AFTER` (2) finished cells it creates FILE and holds the process there
  (the interruption test kills it then: synchronised on the file, not on the clock);
* `lbt_nan`: non-finite actions on the odd episodes of the batch;
* `lbt_crash`: raises inside predict;
* `lbt_learned`: the polar law again, registered with kind "learned" (schema tests);
* `lbt_push`: order-2 envs: a constant force for 10 steps, then braking a = -2 v (the
  observation ends with the m reduced velocities v).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from baselines.agents import Agent, register_agent

NAMES = ("lbt_polar", "lbt_openloop", "lbt_slow", "lbt_nan", "lbt_crash", "lbt_learned", "lbt_push")


def _pose(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return obs[:, 0], obs[:, 1], np.arctan2(obs[:, 3], obs[:, 2])


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class PolarAgent(Agent):
    """Aicardi et al. polar law: v = k1 rho cos g, w = k2 g + k1 (sin g cos g / g)(g + k3 d)."""

    name = "lbt_polar"
    k1, k2, k3 = 1.0, 2.5, 3.0

    def act(self, obs: np.ndarray) -> np.ndarray:
        x, y, th = _pose(obs)
        rho = np.hypot(x, y)
        g = _wrap(np.arctan2(y, x) - th + np.pi)
        d = _wrap(g + th)
        sc = np.where(np.abs(g) > 1e-9, np.sin(g) * np.cos(g) / np.where(g == 0, 1.0, g), 1.0)
        v = self.k1 * rho * np.cos(g)
        w = self.k2 * g + self.k1 * sc * (g + self.k3 * d)
        return np.stack([v, w], axis=-1)


class LearnedPolarAgent(PolarAgent):
    kind = "learned"
    name = "lbt_learned"


class OpenLoopRTR(Agent):
    """Rotate to face the goal (or away from it, driving backwards if that turns less),
    translate, rotate to the goal heading: planned from the first observation at half the
    input bounds, replayed by step count. Phases end mid-period with a scaled input, so the
    unperturbed plan is exact under the zero-order hold."""

    name = "lbt_openloop"

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.plan = np.zeros((n_envs, 0, 2))
        self.k = np.zeros(n_envs, dtype=int)
        self.fresh = np.ones(n_envs, dtype=bool)

    def reset_envs(self, mask: np.ndarray) -> None:
        self.fresh[mask] = True
        self.k[mask] = 0

    def _plan_one(self, x: float, y: float, th: float) -> np.ndarray:
        dt = self.constants.dt
        vm, wm = 0.5 * self.constants.u_max[0], 0.5 * self.constants.u_max[1]
        rho = math.hypot(x, y)
        segs = []  # (input, duration)
        if rho > 1e-12:
            face = math.atan2(-y, -x)
            d1f = float(_wrap(face - th))
            d1b = float(_wrap(face + math.pi - th))
            d1, sgn = (d1f, 1.0) if abs(d1f) <= abs(d1b) else (d1b, -1.0)
            segs.append(((0.0, math.copysign(wm, d1)), abs(d1) / wm))
            segs.append(((sgn * vm, 0.0), rho / vm))
            th = th + d1
        d3 = float(_wrap(-th))
        segs.append(((0.0, math.copysign(wm, d3)), abs(d3) / wm))
        steps = []
        for (u1, u2), dur in segs:
            full = int(dur // dt)
            steps += [(u1, u2)] * full
            frac = dur / dt - full
            if frac > 1e-12:
                steps.append((u1 * frac, u2 * frac))
        return np.asarray(steps, dtype=float).reshape(-1, 2)

    def act(self, obs: np.ndarray) -> np.ndarray:
        if self.fresh.any():
            x, y, th = _pose(obs)
            plans = [self._plan_one(x[i], y[i], th[i]) if self.fresh[i] else None for i in range(obs.shape[0])]
            length = max([self.plan.shape[1]] + [p.shape[0] for p in plans if p is not None])
            new = np.zeros((obs.shape[0], length, 2))
            new[:, : self.plan.shape[1]] = self.plan
            for i, p in enumerate(plans):
                if p is not None:
                    new[i] = 0.0
                    new[i, : p.shape[0]] = p
            self.plan = new
            self.fresh[:] = False
        u = np.zeros((obs.shape[0], 2))
        inside = self.k < self.plan.shape[1]
        idx = np.minimum(self.k, max(self.plan.shape[1] - 1, 0))
        if self.plan.shape[1]:
            u[inside] = self.plan[np.arange(obs.shape[0]), idx][inside]
        self.k += 1
        return u


class SlowAgent(Agent):
    name = "lbt_slow"

    def act(self, obs: np.ndarray) -> np.ndarray:
        gate = os.environ.get("LBT_GATE")
        if gate:
            from pathlib import Path

            finished = list(Path(os.environ["LBT_GATE_CELLS"]).glob("*.json"))  # not the *.tmp of a write
            if len(finished) >= int(os.environ.get("LBT_GATE_AFTER", "2")):
                Path(gate).touch()
                while True:  # held mid-cell until the test kills the process
                    time.sleep(1.0)
        time.sleep(float(os.environ.get("LBT_SLEEP", "0.002")))
        return np.zeros((obs.shape[0], self.constants.m))


class NanAgent(PolarAgent):
    name = "lbt_nan"

    def act(self, obs: np.ndarray) -> np.ndarray:
        u = super().act(obs)
        u[1::2] = np.nan
        return u


class CrashAgent(Agent):
    name = "lbt_crash"

    def act(self, obs: np.ndarray) -> np.ndarray:
        raise RuntimeError("lbt_crash always fails")


class PushAgent(Agent):
    name = "lbt_push"

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.k = np.zeros(n_envs, dtype=int)

    def reset_envs(self, mask: np.ndarray) -> None:
        self.k[mask] = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        m = self.constants.m
        v = obs[:, -m:]
        u = np.where((self.k < 10)[:, None], 0.02 * self.constants.u_max, -2.0 * v)
        self.k += 1
        return u


def _unicycle(c) -> bool:
    return c.system == "unicycle" and not c.clock


def register() -> None:
    register_agent("lbt_polar", PolarAgent, _unicycle, "test: Aicardi polar feedback")
    register_agent("lbt_openloop", OpenLoopRTR, _unicycle, "test: open-loop rotate-translate-rotate plan")
    register_agent("lbt_slow", SlowAgent, lambda c: True, "test: zero input, slowly")
    register_agent("lbt_nan", NanAgent, _unicycle, "test: NaN actions on odd episodes")
    register_agent("lbt_crash", CrashAgent, lambda c: True, "test: raises")
    register_agent("lbt_learned", LearnedPolarAgent, _unicycle, "test: polar law labelled learned", kind="learned")
    register_agent("lbt_push", PushAgent, lambda c: c.order == 2 and not c.clock, "test: push, then brake (order 2)")


def unregister() -> None:
    from baselines import agents

    for n in NAMES:
        agents._REGISTRY.pop(n, None)


# ----- the test agents are themselves checked against the exact unicycle flow ---------------
def _run(agent_cls, q0, steps=400, dt=0.05):
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401
    from baselines.agents import constants_of

    env = gym.make("Unicycle-v0", terminate_on_success=False)
    agent = agent_cls(constants_of(env))
    obs, info = env.reset(seed=0, options={"state": q0, "goal": [0.0, 0.0, 0.0]})
    start = True
    for _ in range(steps):
        a, _ = agent.predict(obs[None], episode_start=np.array([start]))
        start = False
        obs, r, term, trunc, info = env.step(a[0])
    env.close()
    return info["error"]


def test_polar_test_agent_converges_from_case_I():
    assert _run(PolarAgent, [-1.0, 3.0, math.pi / 3]) < 1e-4


def test_openloop_test_agent_is_exact_without_perturbation():
    # exact up to the float32 resolution of the observation the plan is made from
    for q0 in ([-1.0, 3.0, math.pi / 3], [1.0, 3.0, math.pi / 3], [0.5, -1.2, -2.0]):
        assert _run(OpenLoopRTR, q0) < 1e-6
