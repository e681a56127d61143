"""The holonomy-angle method for the PPR robot (section 7.8.2): closed form, side, agent.

The closed-form holonomy of the square is checked against solve_ivp of (7.37) in joint space;
the agent is run through the registered PPR-v0 from the chapter's example and seeded starts.
"""

import math

import gymnasium as gym
import numpy as np
import pytest
from agent_checks import check_batched_equals_single
from scipy.integrate import solve_ivp

import nonholonomic_envs  # noqa: F401
from baselines.agents import make_agent
from baselines.classical.holonomy import ppr_alpha, ppr_holonomy, ppr_side


def square_ivp(q3, delta, l, w, heading, ccw):
    """(7.37) integrated in joint space along the square (first side along `heading`)."""
    k2 = (l / w) ** 2

    def rhs(t, q, u):
        s3, c3 = math.sin(q[2]), math.cos(q[2])
        G = np.array([[1 + k2 * c3 * c3, k2 * s3 * c3], [k2 * s3 * c3, 1 + k2 * s3 * s3], [-(l / w ** 2) * s3, (l / w ** 2) * c3]]) / (1 + k2)
        return G @ u

    ex = np.array([math.cos(heading), math.sin(heading)])
    ey = np.array([-ex[1], ex[0]])
    sides = [ex, ey, -ex, -ey] if ccw else [ey, ex, -ey, -ex]
    q = np.array([0.3, -0.2, q3])
    for d in sides:
        q = solve_ivp(rhs, (0, 1.0), q, args=(delta * d,), method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    return q[2] - q3


def test_closed_form_holonomy_matches_solve_ivp():
    rng = np.random.default_rng(0)
    for _ in range(12):
        l, w = rng.uniform(0.5, 1.5, 2)
        q3, heading = rng.uniform(-math.pi, math.pi, 2)
        delta = rng.uniform(-2.5, 2.5)
        ccw = bool(rng.integers(2))
        assert ppr_holonomy(q3, delta, ppr_alpha(l, w), heading, ccw) == pytest.approx(square_ivp(q3, delta, l, w, heading, ccw), abs=1e-9)


def test_side_of_the_chapter_example():
    """q03 = pi/3, gamma = pi/3, l = w = 1: the smallest root is Delta = 1.5776 (chapter: 1.578)."""
    delta, ccw = ppr_side(math.pi / 3, math.pi / 3, ppr_alpha(1.0, 1.0), ccw=True)
    assert delta == pytest.approx(1.5776, abs=1e-4) and ccw
    assert square_ivp(math.pi / 3, delta, 1.0, 1.0, 0.0, True) == pytest.approx(math.pi / 3, abs=1e-9)


def _run(env, agent, options, steps):
    obs, _ = env.reset(**options)
    for k in range(steps):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        obs, _, term, _, info = env.step(a)
        assert not term or info["is_success"]
    return info


def test_holonomy_agent_reconfigures_the_chapter_example_and_random_tasks():
    env = gym.make("PPR-v0", terminate_on_success=False, max_episode_steps=10**6)
    agent = make_agent("holonomy", env)
    info = _run(env, agent, {"options": {"state": [1, 1, math.pi / 3], "goal": [2, 1, 2 * math.pi / 3]}}, 120)
    assert info["error"] < 1e-5
    assert abs(agent.sides[0][0] - 1.5776) < 1e-3
    for seed in range(6):  # random goal, start with k(q0) = k(qf), |gamma| in [pi/6, pi/2]
        info = _run(env, agent, {"seed": seed}, 200)
        assert info["error"] < 1e-5, (seed, info)


def test_holonomy_agent_batched_equals_single_and_refuses_the_holonomic_inverse():
    envs = [gym.make("PPR-v0", terminate_on_success=False, max_episode_steps=10**6) for _ in range(3)]
    batched = make_agent("holonomy", envs[0])
    obs = np.stack([e.reset(seed=40 + i)[0] for i, e in enumerate(envs)])
    log = []
    for k in range(60):
        a, _ = batched.predict(obs, episode_start=np.full(3, k == 0))
        log.append((obs.copy(), a.copy()))
        obs = np.stack([e.step(a[i])[0] for i, e in enumerate(envs)])
    for i in range(3):
        single = make_agent("holonomy", envs[0])
        for k, (o, a) in enumerate(log):
            b, _ = single.predict(o[i], episode_start=np.array([k == 0]))
            assert np.allclose(b, a[i], atol=1e-6)
    with pytest.raises(ValueError, match="does not apply"):
        make_agent("holonomy", gym.make("PPR-v0", inverse="holonomic"))


def test_holonomy_agent_with_evaluate_policy():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: Monitor(gym.make("PPR-v0")) for _ in range(2)])
    venv.seed(3)
    agent = make_agent("holonomy", venv.envs[0])
    rewards, lengths = evaluate_policy(agent, venv, n_eval_episodes=4, return_episode_rewards=True)
    assert len(lengths) == 4 and max(lengths) < 200 and np.all(np.isfinite(rewards))  # all succeeded


# ----- three-body space robot (section 7.8.4) ---------------------------------------------------
def _first_principles_theta1dot(q, u, m=10.0, l=1.0, d=0.5):
    """theta_1dot from zero angular momentum, computed from the rods' positions (not (7.33))."""
    J = m * l * l / 12
    th = np.cumsum(q)
    e = lambda a: np.array([math.cos(a), math.sin(a)])  # noqa: E731
    de = lambda a: np.array([-math.sin(a), math.cos(a)])  # noqa: E731
    R, D = np.zeros((3, 2)), np.zeros((3, 3, 2))
    for i in range(3):
        for j in range(i):
            R[i] += l * e(th[j]); D[i, j] += l * de(th[j])
        R[i] += d * e(th[i]); D[i, i] += d * de(th[i])
    R -= R.mean(0); D -= D.mean(0)  # equal masses: the centre of mass is the mean
    a = np.full(3, J)
    for i in range(3):
        for j in range(3):
            a[j] += m * (R[i, 0] * D[i, j, 1] - R[i, 1] * D[i, j, 0])
    S = np.array([[0, 0], [1, 0], [1, 1.0]])
    return -(a @ S @ u) / a.sum()


def test_space_square_holonomy_matches_solve_ivp_from_first_principles():
    from baselines.classical.holonomy import space_square_holonomy
    from nonholonomic_envs.systems.space_robot import SpaceRobot

    sysm = SpaceRobot()
    phi0 = np.radians([30.0, -30.0])
    for delta in np.radians([-146.14, -60.0, 45.0]):
        q = np.array([0.0, *phi0])
        for j, sgn in ((0, 1), (1, 1), (0, -1), (1, -1)):
            u = np.zeros(2); u[j] = sgn * np.sign(delta)
            q = solve_ivp(lambda t, x: [_first_principles_theta1dot(x, u), *u], (0, abs(delta)), q, rtol=1e-11, atol=1e-12).y[:, -1]
        assert space_square_holonomy(sysm, phi0, delta) == pytest.approx(q[0], abs=1e-8)


def test_space_robot_case_study():
    """Phase 1 ends with theta_1(t1) = 1.134 deg (not the chapter's 58.5 deg); the goal is reached."""
    d = math.pi / 180
    q0, qf = np.array([30, -30, 30]) * d, np.array([90, 30, -30]) * d
    ref = solve_ivp(lambda t, x: [_first_principles_theta1dot(x, np.array([1.0, -1.0])), 1.0, -1.0], (0, math.pi / 3), q0, rtol=1e-12, atol=1e-13).y[0, -1]
    env = gym.make("SpaceRobot-v0", terminate_on_success=False, max_episode_steps=10**6)
    agent = make_agent("holonomy", env, goal=qf)
    obs, _ = env.reset(options={"state": q0, "goal": qf})
    for k in range(500):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        obs, _, _, _, info = env.step(a)
    assert agent.theta1_t1[0] == pytest.approx(ref, abs=1e-6) and abs(math.degrees(ref) - 1.134) < 1e-3
    assert agent.t1[0] == pytest.approx(1.05)  # pi/3 s, on the dt = 0.05 grid
    assert info["error"] < 1e-5 and agent.stage[0] == 3


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_space_robot_random_starts_to_the_default_goal(seed):
    env = gym.make("SpaceRobot-v0", terminate_on_success=False, max_episode_steps=10**6)
    agent = make_agent("holonomy", env)
    if True:
        info = _run(env, agent, {"seed": seed}, 900)
        assert info["error"] < 1e-4 and agent.stage[0] == 3, (seed, info)


def _first_principles_square_holonomy(phi0, delta):
    """Change of theta_1 over the square phi_1 += delta, phi_2 += delta, phi_1 -= delta,
    phi_2 -= delta from phi0: theta_1dot = s(phi) . phidot from the zero-angular-momentum
    model of the rods (`_first_principles_theta1dot`), integrated side by side with quad."""
    from scipy.integrate import quad

    phi, total = np.array(phi0, dtype=float), 0.0
    for j, sgn in ((0, 1.0), (1, 1.0), (0, -1.0), (1, -1.0)):
        e_j = np.eye(2)[j]
        start = phi.copy()
        val, _ = quad(lambda r: _first_principles_theta1dot(np.array([0.0, *(start + r * e_j)]), e_j), 0.0, sgn * delta,
                      epsabs=1e-13, epsrel=1e-12)
        total += val
        phi[j] += sgn * delta
    return total


def _first_principles_side(phi0, gamma, delta_max=math.pi, max_cycles=8):
    """The smallest number of cycles N, and then the smallest |Delta| <= delta_max, with
    N h(Delta) = gamma (a cycle's holonomy does not depend on theta_1, section 7.8.4)."""
    from scipy.optimize import brentq

    grid = np.linspace(-delta_max, delta_max, 73)
    h = np.array([_first_principles_square_holonomy(phi0, d) for d in grid])
    for N in range(1, max_cycles + 1):
        f = N * h - gamma
        roots = [brentq(lambda d: N * _first_principles_square_holonomy(phi0, d) - gamma, grid[i], grid[i + 1], xtol=1e-13)
                 for i in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)]
        if roots:
            return min(roots, key=abs), N
    raise AssertionError(f"no square of <= {max_cycles} cycles gives gamma = {gamma}")


# ----- holonomy+lift: the same method at the torque level -----------------------------------------
def _run_lift(env_id, options, goal=None, max_steps=2000):
    env = gym.make(env_id, terminate_on_success=False, max_episode_steps=10**6)
    obs, _ = env.reset(**options)
    agent = make_agent("holonomy+lift", env, **({} if goal is None else {"goal": goal}))
    for k in range(max_steps):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        obs, _, _, _, info = env.step(a)
        if agent.stage[0] == 3 and info["error"] < 1e-3 and np.max(np.abs(env.unwrapped.state[3:])) < 1e-3:
            break
    return agent, info, env, k


@pytest.mark.parametrize("env_id", ["SpaceRobotDynamic-v0", "SpaceRobotPhysics-v0"])
def test_holonomy_lift_case_study(env_id):
    """(30, -30, 30) deg -> (90, 30, -30) deg with torques: |e| < 1e-3 rad at rest (measured 5.6e-4 / 6.2e-4)."""
    d = math.pi / 180
    q0, qf = np.array([30, -30, 30]) * d, np.array([90, 30, -30]) * d
    agent, info, env, k = _run_lift(env_id, {"options": {"state": q0, "goal": qf}}, goal=qf)
    assert agent.stage[0] == 3 and info["error"] < 1e-3, info
    # the side solves the holonomy equation h(Delta) = gamma, gamma = theta_1f - theta_1(t1),
    # re-derived here from the first-principles model (quadrature along the square, brentq)
    gamma = math.remainder(qf[0] - agent.theta1_t1[0], 2 * math.pi)
    side, cycles = _first_principles_side(qf[1:], gamma)
    assert cycles == 2  # gamma is out of reach of one square with |Delta| <= pi here
    assert agent.deltas[0][0] == pytest.approx(side, abs=1e-7), (math.degrees(agent.deltas[0][0]), math.degrees(side))
    assert abs(math.degrees(agent.theta1_t1[0]) - 1.134) < 0.05  # phase 1 tracked closely
    assert np.all(np.abs(env.unwrapped.state[3:]) < 1e-3)


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_holonomy_lift_random_starts(seed):
    agent, info, env, k = _run_lift("SpaceRobotDynamic-v0", {"seed": seed})
    assert agent.stage[0] == 3 and info["error"] < 1e-3, (seed, info)


def test_holonomy_lift_batched_equals_single_and_evaluate_policy():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    envs = [gym.make("SpaceRobotDynamic-v0") for _ in range(2)]
    check_batched_equals_single("holonomy+lift", envs, [e.reset(seed=3 + i)[0] for i, e in enumerate(envs)],
                                lambda e: e.reset(seed=9)[0], reset_step=20)
    venv = DummyVecEnv([lambda: Monitor(gym.make("SpaceRobotDynamic-v0", max_episode_steps=60)) for _ in range(2)])
    venv.seed(0)
    rewards, _ = evaluate_policy(make_agent("holonomy+lift", venv.envs[0]), venv, n_eval_episodes=2, return_episode_rewards=True)
    assert np.all(np.isfinite(rewards))


def test_space_square_holonomy_batched_over_sides_equals_one_side_at_a_time():
    from baselines.classical.holonomy import space_square_holonomy
    from nonholonomic_envs.systems.space_robot import SpaceRobot

    sysm = SpaceRobot()
    phi0 = np.array([-0.6, 0.9])
    sides = np.linspace(-2.5, 2.5, 11)
    batched = space_square_holonomy(sysm, phi0, sides)
    assert batched.shape == sides.shape
    one = np.array([space_square_holonomy(sysm, phi0, float(d)) for d in sides])
    assert isinstance(space_square_holonomy(sysm, phi0, 0.3), float)
    np.testing.assert_allclose(batched, one, rtol=0, atol=1e-14)
    assert space_square_holonomy(sysm, phi0, 0.0) == 0.0


def test_ppr_holonomy_grid_batched_equals_the_scalar_map():
    """The batched bracketing grid of `ppr_side` is the closed-form map of each side to rounding
    (both orientations, headings, the fold of the half angle included)."""
    from baselines.classical.holonomy import _ppr_holonomy_grid

    rng = np.random.default_rng(5)
    grid = np.linspace(-4.0, 4.0, 801)
    for _ in range(20):
        q3, alpha, heading = rng.uniform(-np.pi, np.pi), rng.uniform(0.2, 1.0), rng.uniform(-np.pi, np.pi)
        for ccw in (True, False):
            one = np.array([ppr_holonomy(q3, float(d), alpha, heading, ccw) for d in grid])
            np.testing.assert_allclose(_ppr_holonomy_grid(q3, grid, alpha, heading, ccw), one, rtol=0, atol=1e-11)
