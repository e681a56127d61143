"""Car parking (`baselines.classical.parking`): Reeds-Shepp paths checked independently, agent runs.

* the planner's path, integrated in closed form (arcs of radius R and segments), ends at the
  goal pose;
* its length equals the shortest found by a brute-force numerical search over every
  Reeds-Shepp word (type words CSC, CCC, CCCC, CCSC, CSCC, CCSCC, every direction pattern,
  SLSQP from several starts on the end-point constraint): no word gives a shorter path,
  and the planner's length is attained;
* the agent parks from the env's default (any-heading) starts and the parallel-parking case;
* batched predict equals per-env predict; a planner failure gives finite actions.
"""

import itertools

import gymnasium as gym
import numpy as np
import pytest
from agent_checks import check_batched_equals_single
from scipy.optimize import minimize

import nonholonomic_envs  # noqa: F401
from baselines.agents import make_agent
from baselines.classical import parking
from baselines.classical.parking import integrate_segments, rs_segments, turning_radius

R = turning_radius(0.5, np.pi / 4)
WORDS = ["LSL", "LSR", "RSL", "RSR", "LRL", "RLR", "LRLR", "RLRL", "LRSL", "LRSR", "RLSL", "RLSR",
         "LSRL", "RSRL", "LSLR", "RSLR", "LRSLR", "RLSRL"]
TURN = {"L": 1, "R": -1, "S": 0}


def _brute_force_length(q0, starts=3, seed=0):
    """min total length over every word and direction pattern whose end point is the origin."""
    rng = np.random.default_rng(seed)
    best = np.inf
    for w in WORDS:
        turns = [TURN[c] for c in w]
        for signs in itertools.product((1.0, -1.0), repeat=len(w)):
            sg = np.array(signs)

            def end(x):
                return integrate_segments(q0, list(zip(turns, sg * x)), R)

            def cons(x):
                d = end(x)
                return np.array([d[0], d[1], np.sin(d[2]), 1 - np.cos(d[2])])[:3]

            for _ in range(starts):
                x0 = rng.uniform(0, 2.0, len(w))
                r = minimize(np.sum, x0, jac=lambda x: np.ones_like(x), method="SLSQP", bounds=[(0, 4 * np.pi * R)] * len(w),
                             constraints=[{"type": "eq", "fun": cons}], options={"maxiter": 200, "ftol": 1e-12})
                d = end(r.x)
                if np.hypot(d[0], d[1]) < 1e-7 and abs(np.angle(np.exp(1j * d[2]))) < 1e-7 and r.x.sum() < best:
                    best = float(r.x.sum())
    return best


def _queries(k, seed):
    rng = np.random.default_rng(seed)
    return [np.array([*rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi)]) for _ in range(k)]


@pytest.mark.parametrize("q0", _queries(20, 1))
def test_reeds_shepp_path_ends_at_the_goal(q0):
    segs = rs_segments(q0, R)
    d = integrate_segments(q0, segs, R)
    assert np.max(np.abs(d)) < 1e-9, (q0, segs, d)


def _check_shortest(q0):
    L = sum(abs(s) for _, s in rs_segments(q0, R))
    bf = _brute_force_length(q0)
    assert bf >= L - 1e-6, (q0, L, bf)  # no word gives a shorter path
    assert bf <= L + 1e-5, (q0, L, bf)  # the planner's length is found by the search


@pytest.mark.slow  # ~25 s: the search solves ~1700 small SLSQP problems
def test_reeds_shepp_length_is_the_brute_force_minimum_one_query():
    _check_shortest(np.array([0.4, 0.9, 2.0]))


@pytest.mark.slow
@pytest.mark.parametrize("q0", _queries(8, 2))
def test_reeds_shepp_length_is_the_brute_force_minimum(q0):
    _check_shortest(q0)


def _park(q0, steps=600):
    env = gym.make("CarLike-v0", terminate_on_success=False, max_episode_steps=10**6)
    obs, _ = env.reset(options={"state": np.asarray(q0, dtype=float)})
    agent = make_agent("parking", env)
    for k in range(steps):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        assert np.all(np.isfinite(a))
        obs, _, term, _, info = env.step(a)
        assert not term, info
    return env.unwrapped.state


def test_parks_from_any_heading_and_the_parallel_parking_case():
    """Parallel parking and two starts facing away from the goal heading (outside the chained
    chart): |q - q_f| < 1e-4 after 30 s."""
    for q0 in ([0.0, 1.0, 0.0, 0.0], [1.5, -1.0, 3.0, 0.2], [-1.2, 1.7, -2.0, -0.3]):
        q = _park(q0)
        assert np.max(np.abs(q)) < 1e-4, (q0, q)


def test_batched_predict_equals_per_env_predict():
    envs = [gym.make("CarLike-v0", terminate_on_success=False, max_episode_steps=10**6) for _ in range(3)]
    first = [e.reset(seed=i)[0] for i, e in enumerate(envs)]
    check_batched_equals_single("parking", envs, first, lambda e: e.reset(seed=7)[0], steps=60, reset_step=25)


def test_planner_failure_falls_back_to_the_local_stabilizer(monkeypatch):
    def broken(*a, **k):
        raise RuntimeError("no path")

    monkeypatch.setattr(parking, "rs_segments", broken)
    env = gym.make("CarLike-v0", terminate_on_success=False)
    obs, _ = env.reset(options={"state": np.array([1.0, 1.0, np.pi / 2, 0.1])})
    agent = make_agent("parking", env)
    for k in range(10):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        assert np.all(np.isfinite(a))
        obs, *_ = env.step(a)
    assert agent.stage[0] == parking.LOCAL


def _park_with(q0, steps=600, **env_kwargs):
    env = gym.make("CarLike-v0", terminate_on_success=False, max_episode_steps=10**6, **env_kwargs)
    obs, _ = env.reset(options={"state": np.asarray(q0, dtype=float)})
    agent = make_agent("parking", env)
    for k in range(steps):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        assert np.all(np.isfinite(a))
        obs, _, term, _, info = env.step(a)
        assert not term, info
    return env.unwrapped.state


def test_front_drive_parks():
    for q0 in ([0.0, 1.0, 0.0, 0.0], [1.5, -1.0, 3.0, 0.2]):
        q = _park_with(q0, drive="front")
        assert np.max(np.abs(q)) < 1e-4, (q0, q)


def test_constant_input_bias_is_rejected():
    """The input_disturbance suite's constant bias (3 % of u_max, random sign per input and
    episode) without its white noise, through the leaderboard's rollout (the bias added after
    the action bounds): the parallel-parking case and 3 seeded starts park within the nominal
    tolerance (0.05 m, 0.1 rad)."""
    import dataclasses

    from baselines.leaderboard.runner import agent_constants, rollout
    from baselines.leaderboard.suites import load_config, make_env, resolve

    spec = resolve(load_config(), "CarLike-v0", "input_disturbance", episodes=3)
    spec = dataclasses.replace(spec, perturbation=dataclasses.replace(spec.perturbation, input_noise=(0.0, 0.0)))
    env = make_env("CarLike-v0", spec.env_kwargs)
    ro = rollout(env, make_agent("parking", agent_constants(env, spec)), spec)
    e = ro.e[:, -1]
    assert ro.alive[:, -1].all()
    assert np.all(np.hypot(e[:, 0], e[:, 1]) < 0.05) and np.all(np.abs(e[:, 2:]) < 0.1), e


def _suite_rollout(suite, episodes=6, **kw):
    from baselines.leaderboard.runner import agent_constants, rollout
    from baselines.leaderboard.suites import load_config, make_env, resolve

    spec = resolve(load_config(), "CarLike-v0", suite, episodes=episodes)
    env = make_env("CarLike-v0", spec.env_kwargs)
    agent = make_agent("parking", agent_constants(env, spec), **kw)
    lengths = []
    act = agent.local.act

    def recording_act(obs, active=None):
        k0 = agent.local.k0.copy()
        u = act(obs, active)
        lengths.extend(agent.local.plans[i].shape[0] for i in np.flatnonzero(agent.local.k0 != k0) if agent.local.plans[i].shape[0])
        return u

    agent.local.act = recording_act
    return rollout(env, agent, spec), lengths


def test_finisher_keeps_its_long_plans_without_noise_and_shortens_them_with_noise():
    """Without noise the observations at rest do not spread: the rollout is the same as with
    noisy_timing switched off. With sensor noise the finisher's plans after the first noisy
    rest window last t1 + 2 T = 0.69 s (14 periods of 0.05 s; time-scaled for u_max: longer)
    instead of 2.3 s (46 periods)."""
    quiet, _ = _suite_rollout("nominal")
    off, _ = _suite_rollout("nominal", noisy_timing=None)
    assert np.array_equal(quiet.u, off.u) and np.array_equal(quiet.q, off.q)
    _, lengths = _suite_rollout("obs_noise")
    assert min(lengths) == int(np.ceil(0.69 / 0.05 - 1e-9))  # time scaling only lengthens a plan
    _, lengths_off = _suite_rollout("obs_noise", noisy_timing=None)
    assert min(lengths_off) == int(np.ceil(2.3 / 0.05 - 1e-9))
