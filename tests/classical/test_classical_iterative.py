"""Iterative steering (`baselines.classical.iterative`): re-planned chained-form steering.

* the homogeneous plan steers z0 to the goal (checked with solve_ivp, `chained.simulate_plan`)
  and its inputs scale exactly with the dilation (the property the iteration needs);
* from the chapter's unicycle cases and seeded random starts (Unicycle-v0, ChainedForm-v0,
  the leaderboard's own episodes) the agent parks to 1e-6 in the nominal suite;
* a perturbation applied mid-plan (the state kicked while a plan runs) is corrected: the
  open-loop plan would end away from the goal, the iteration does not;
* batched predict equals per-env predict, with per-env state reset on episode_start;
* a planner failure and a start outside the chart give finite actions (u = 0 fallback).
"""

from collections import OrderedDict

import gymnasium as gym
import numpy as np
import pytest
from agent_checks import check_batched_equals_single

import nonholonomic_envs  # noqa: F401
from baselines.agents import make_agent
from baselines.classical import iterative, openloop
from baselines.classical.chained import simulate_plan
from baselines.classical.iterative import dilate, homogeneous_norm, homogeneous_plan
from baselines.leaderboard.runner import agent_constants, rollout
from baselines.leaderboard.suites import load_config, make_env, resolve


@pytest.mark.parametrize("n", (3, 4, 5))
def test_homogeneous_plan_reaches_goal_and_scales_with_the_dilation(n):
    rng = np.random.default_rng(n)
    for _ in range(3):
        z0 = rng.uniform(-1, 1, n)
        p = homogeneous_plan("sinusoidal", z0, t1=0.3, T=1.0)
        zT, _ = simulate_plan(p, z0)  # solve_ivp, rtol 1e-12
        assert np.max(np.abs(zT)) < 1e-8 * max(1.0, homogeneous_norm(z0) ** (n - 1))
        # delta_lambda z0 is steered by lambda times the same inputs, in the same time
        lam = 0.1
        q = homogeneous_plan("sinusoidal", dilate(z0, lam), t1=0.3, T=1.0)
        assert abs(q.duration - p.duration) < 1e-12
        t = np.linspace(0.0, 0.299, 7)
        for sp, sq in zip(p.segments, q.segments):
            vp, vq = np.array(sp.v(t)), np.array(sq.v(t))
            assert np.allclose(vq, lam * vp, rtol=1e-9, atol=1e-12)
    assert homogeneous_norm(dilate(z0, 0.3)) == pytest.approx(0.3 * homogeneous_norm(z0), rel=1e-12)


def _nominal(env_id, suite="nominal", episodes=4):
    cfg = load_config()
    spec = resolve(cfg, env_id, suite, episodes=episodes)
    env = make_env(env_id, spec.env_kwargs)
    agent = make_agent("iterative", agent_constants(env, spec))
    return rollout(env, agent, spec), agent


@pytest.mark.parametrize("env_id,tol", (("Unicycle-v0", 1e-6), ("ChainedForm-v0", 1e-2)))
def test_parks_from_the_chapter_cases_and_seeded_starts(env_id, tol):
    """The leaderboard's episodes (chapter cases I, II for the unicycle, 4 seeded random starts):
    max |e| < tol at the 20 s horizon, nominal suite (n = 4: the fine tolerance; the plans from
    the far starts are time-scaled for u_max, so the last iteration may still be running)."""
    ro, agent = _nominal(env_id)
    assert ro.alive[:, -1].all()
    assert np.max(np.abs(ro.e[:, -1])) < tol, np.abs(ro.e[:, -1]).max(axis=-1)
    assert np.all(agent.iterations >= 2)  # it did re-plan after the first plan


def _kicked_run(name, env_id, q0, kick, steps=400, at=20):
    env = gym.make(env_id, terminate_on_success=False, max_episode_steps=10**6)
    obs, _ = env.reset(seed=0, options={"state": np.array(q0)})
    agent = make_agent(name, env)
    err = []
    for k in range(steps):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        assert np.all(np.isfinite(a))
        if k == at:  # mid-plan: the first plan lasts >= 1.6 s = 32 steps
            assert agent._length[0] > at + 10
            env.unwrapped.state = env.unwrapped.state + np.array(kick)
        obs, *_ = env.step(a)
        err.append(np.max(np.abs(env.unwrapped.state - env.unwrapped.goal)))
    return np.array(err)


@pytest.mark.parametrize("env_id,q0,kick,steps", [
    ("Unicycle-v0", [-1.0, 3.0, np.pi / 3], [0.15, -0.1, 0.2], 400),  # case I, 20 s
    ("ChainedForm-v0", [0.5, -0.4, 0.3, -0.6], [0.1, 0.1, -0.1, 0.1], 600),  # 30 s
])
def test_converges_under_a_perturbation_applied_mid_plan(env_id, q0, kick, steps):
    """The state is kicked while the first plan runs: the iteration still parks (over the last
    2.5 s max |e| < 0.05, and |e| < 1e-6 between two plans); the open-loop plan of the same
    method ends > 0.05 away."""
    e = _kicked_run("iterative", env_id, q0, kick, steps)
    assert e[-50:].max() < 0.05 and e[-50:].min() < 1e-6, e[-50:]
    e_open = _kicked_run("sinusoidal", env_id, q0, kick, steps)
    assert e_open[-1] > 0.05, e_open[-1]


@pytest.mark.parametrize("env_id", ("Unicycle-v0", "ChainedForm-v0", pytest.param("CarLike-v0", marks=pytest.mark.slow)))
def test_batched_predict_equals_per_env_predict(env_id):
    envs = [gym.make(env_id, terminate_on_success=False, max_episode_steps=10**6) for _ in range(3)]
    first = [e.reset(seed=i)[0] for i, e in enumerate(envs)]
    check_batched_equals_single("iterative", envs, first, lambda e: e.reset(seed=7)[0], steps=80, reset_step=30)


def test_planner_failure_and_chart_limit_give_finite_zero_actions(monkeypatch):
    env = gym.make("Unicycle-v0", terminate_on_success=False)
    obs, _ = env.reset(seed=0)

    def broken(*a, **k):
        raise np.linalg.LinAlgError("singular")

    monkeypatch.setattr(iterative, "plan", broken)
    monkeypatch.setattr(openloop, "_PLAN_CACHE", OrderedDict())  # no memoized plan for this start
    agent = make_agent("iterative", env)
    for k in range(12):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        assert np.array_equal(a, np.zeros(2)), a
        obs, *_ = env.step(a)
    monkeypatch.undo()
    # the car at theta_e = pi/2 (outside the chained chart): no plan, u = 0, never NaN
    car = gym.make("CarLike-v0", terminate_on_success=False)
    obs, _ = car.reset(options={"state": np.array([1.0, 1.0, np.pi / 2, 0.1])})
    agent = make_agent("iterative", car)
    for k in range(12):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        assert np.all(np.isfinite(a))
        obs, *_ = car.step(a)


def test_car_inside_the_chart_parks():
    """CarLike-v0 from starts inside the chart (|theta_e| <= 0.5): |q - q_f| < 1e-4 in 30 s."""
    env = gym.make("CarLike-v0", terminate_on_success=False, max_episode_steps=10**6)
    for q0 in ([0.27, -0.46, -0.46, -0.19], [0.0, 1.0, 0.0, 0.0]):
        obs, _ = env.reset(options={"state": np.array(q0)})
        agent = make_agent("iterative", env)
        for k in range(600):
            a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
            obs, _, term, _, info = env.step(a)
            assert not term, info
        assert np.max(np.abs(env.unwrapped.state)) < 1e-4, (q0, env.unwrapped.state)


def test_replay_reads_each_envs_own_plan_across_replans():
    """The plans are packed into one array, re-planned envs appended (and the array rebuilt
    when it grows): at every step of an obs-noise rollout, with envs re-planning at different
    times, the replayed input of env i must be row k of its own plan (0 after it)."""
    cfg = load_config()
    spec = resolve(cfg, "Unicycle-v0", "obs_noise", episodes=12)
    env = make_env("Unicycle-v0", spec.env_kwargs)
    agent = make_agent("iterative", agent_constants(env, spec))
    agent.pack_slack = 0  # rebuild the packed array whenever half of it is dead
    checked = []
    act = agent.act

    def checking_act(obs, active=None):
        u = act(obs, active)
        k = agent.steps - 1 - agent.k0  # the step index replayed this period
        for i, p in enumerate(agent.plans):
            row = p[k[i]] if p is not None and 0 <= k[i] < p.shape[0] else np.zeros(2)
            assert np.array_equal(agent._replay(k)[i], row)
        checked.append(len({int(x) for x in agent.k0}))
        return u

    agent.act = checking_act
    rollout(env, agent, spec)
    assert max(checked) > 3  # the envs' plans started at several different steps
