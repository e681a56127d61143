"""N-trailer parking (`baselines.classical.trailer_parking`) and its Dubins paths (`dubins`).

* Dubins paths, integrated in closed form, end at the goal; their length equals the minimum of
  a brute-force numerical search over the six words with nonnegative lengths (SLSQP from
  several starts on the end-point constraint);
* the steady joint angles on the chosen arc radius are those of the circular steady state
  (checked by integrating the env's own model on the circle);
* the agent parks one and two trailers from seeded default starts without a jackknife;
* batched predict equals per-env predict.
"""

import gymnasium as gym
import numpy as np
import pytest
from agent_checks import check_batched_equals_single
from scipy.optimize import minimize

import nonholonomic_envs  # noqa: F401
from baselines.agents import make_agent
from baselines.classical.dubins import dubins_segments, steady_state_radius
from baselines.classical.parking import integrate_segments

#: random starting points of the search per word (the end-point constraint is nonconvex)
STARTS = 24
WORDS = ["LSL", "LSR", "RSL", "RSR", "LRL", "RLR"]
TURN = {"L": 1, "R": -1, "S": 0}


def _queries(k, seed):
    rng = np.random.default_rng(seed)
    return [np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)]) for _ in range(k)]


@pytest.mark.parametrize("q0", _queries(30, 5))
def test_dubins_path_ends_at_the_goal(q0):
    segs = dubins_segments(q0, (0.0, 0.0, 0.0), 0.9)
    assert all(s >= 0 for _, s in segs)
    assert np.max(np.abs(integrate_segments(q0, segs, 0.9))) < 1e-7


@pytest.mark.slow  # ~15 s per query: 6 words x 24 SLSQP starts
@pytest.mark.parametrize("q0", [*_queries(2, 3), *_queries(8, 4)])
def test_dubins_is_the_brute_force_shortest_forward_path(q0):
    R = 0.9
    segs = dubins_segments(q0, (0.0, 0.0, 0.0), R)
    L = sum(s for _, s in segs)
    rng = np.random.default_rng(0)
    best = np.inf
    for w in WORDS:
        turns = [TURN[c] for c in w]

        def cons(x):
            d = integrate_segments(q0, list(zip(turns, x)), R)
            return np.array([d[0], d[1], np.angle(np.exp(1j * d[2]))])

        for _ in range(STARTS):
            r = minimize(np.sum, rng.uniform(0, 2 * np.pi * R, 3), jac=lambda x: np.ones(3), method="SLSQP", bounds=[(0, 4 * np.pi * R)] * 3,
                         constraints=[{"type": "eq", "fun": cons}], options={"maxiter": 200, "ftol": 1e-12})
            d = integrate_segments(q0, list(zip(turns, r.x)), R)
            if np.hypot(d[0], d[1]) < 1e-7 and abs(np.angle(np.exp(1j * d[2]))) < 1e-7:
                best = min(best, float(r.x.sum()))
    assert best >= L - 1e-6, (L, best)
    assert best <= L + 1e-5, (L, best)


@pytest.mark.parametrize("n_trailers", (1, 2))
def test_steady_joint_angles_on_the_arc_radius(n_trailers):
    """Driving forward on a circle of radius R = steady_state_radius(lengths, 0.6), the env's
    train settles at joint angles <= 0.6 rad, the last one at 0.6 (the bound is tight)."""
    env = gym.make("NTrailer-v0", n_trailers=n_trailers, terminate_on_success=False, max_episode_steps=10**6)
    env.reset(options={"state": np.zeros(3 + n_trailers + 1)})
    sys_ = env.unwrapped.system
    R = steady_state_radius(sys_.lengths, 0.6)
    phi = np.arctan(sys_.params.l / R)
    q = np.zeros(3 + n_trailers + 1)
    q[2] = phi
    for _ in range(3000):  # 150 m at 1 m/s, dt = 0.05
        q = sys_.step(q[None], np.array([[1.0, 0.0]]), 0.05)[0]
    joints = -np.diff(q[3:])
    assert np.max(np.abs(joints)) == pytest.approx(0.6, abs=2e-3), joints
    assert np.all(np.abs(joints) <= 0.6 + 2e-3)


@pytest.mark.parametrize("n_trailers", (1, pytest.param(2, marks=pytest.mark.slow)))
def test_parks_the_train_from_seeded_starts(n_trailers):
    """From 4 seeded default starts: success tolerance (0.05 m, 0.1 rad) within the 40 s
    episode, never jackknifed."""
    env = gym.make("NTrailer-v0", n_trailers=n_trailers, terminate_on_success=False, max_episode_steps=10**6)
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        agent = make_agent("parking", env)
        for k in range(800):
            a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
            assert np.all(np.isfinite(a))
            obs, _, term, _, info = env.step(a)
            assert not term, info
        q = env.unwrapped.state
        assert np.hypot(q[0], q[1]) < 0.05 and np.max(np.abs(np.angle(np.exp(1j * q[2:])))) < 0.1, (seed, q)


def test_batched_predict_equals_per_env_predict():
    envs = [gym.make("NTrailer-v0", n_trailers=1, terminate_on_success=False, max_episode_steps=10**6) for _ in range(3)]
    first = [e.reset(seed=i)[0] for i, e in enumerate(envs)]
    check_batched_equals_single("parking", envs, first, lambda e: e.reset(seed=7)[0], steps=60, reset_step=25)


@pytest.mark.parametrize("n_trailers", (1, 2))
def test_plan_path_is_the_shortest_over_every_approach_entry(n_trailers):
    """The agent skips entries by the straight-line bound; the plan it returns must be the
    minimum total over every entry of its grid, each planned by `dubins_segments` directly."""
    env = gym.make("NTrailer-v0", n_trailers=n_trailers)
    agent = make_agent("parking", env)
    rng = np.random.default_rng(7)
    for _ in range(40):
        x, y, th = rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(-np.pi, np.pi)
        e = np.concatenate([[x, y, 0.0], np.full(n_trailers + 1, th) + rng.uniform(-0.3, 0.3, n_trailers + 1)])
        pose = np.array([x, y, th])
        segs = agent.plan_path(e, pose)
        need = agent.approach_needed(e)
        if segs == []:
            continue
        entries = [need + 0.25 * k for k in range(25)] + ([-x] if -x > need else [])
        totals = [sum(s for _, s in dubins_segments(pose, (-a, 0.0, 0.0), agent.R)) + a for a in entries]
        best = entries[int(np.argmin(totals))]
        assert segs == dubins_segments(pose, (-best, 0.0, 0.0), agent.R)
