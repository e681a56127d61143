"""Classical unicycle agents through the registered Unicycle-v0 env.

Each agent must reach its documented tolerance from the chapter's cases I and II (goal at the
origin) and from a seeded set of random starts *and random goals* (the agents work in the goal
frame), with terminate_on_success=False and a fixed horizon. The laws themselves are checked
against independent references: the chained-form identity in sympy, and each Lyapunov /
decay identity by finite differences of the exact flow.
"""

import math

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp

import nonholonomic_envs  # noqa: F401
from baselines.agents import make_agent
from baselines.classical.base import decode_error, scale_to_bounds, wrap
from baselines.classical.unicycle import canudas_law, from_chained_inputs, homogeneous_law, polar_law, samson_law, to_chained
from nonholonomic_envs.integrators import unicycle_flow

CASES = {"I": (-1.0, 3.0, math.pi / 3), "II": (1.0, 3.0, math.pi / 3)}

# agent -> (horizon in s, tolerance on the final |e|), as documented in the docstrings
TOLERANCE = {
    "polar": (20.0, 1e-5),
    "canudas": (20.0, 1e-5),
    "hybrid": (20.0, 0.05),
    "rtr": (20.0, 0.02),
    "samson": (40.0, 0.3),
    "sinusoidal": (32.0, 5e-3),
    "piecewise": (32.0, 5e-3),
    "polynomial": (32.0, 5e-3),
}
N_RANDOM = 8


def run_batch(name, options, horizon, **env_kw):
    """Step len(options) envs in lockstep with ONE batched agent; return final |e| and info."""
    envs = [
        gym.make("Unicycle-v0", terminate_on_success=False, max_episode_steps=10**6, goal_low=[-3, -3, -np.pi], goal_high=[3, 3, np.pi], **env_kw)
        for _ in options
    ]
    agent = make_agent(name, envs[0])
    obs = np.stack([e.reset(seed=100 + i, options=o)[0] for i, (e, o) in enumerate(zip(envs, options))])
    start = np.ones(len(envs), dtype=bool)
    infos = [None] * len(envs)
    for _ in range(int(round(horizon / envs[0].unwrapped.dt))):
        a, _ = agent.predict(obs, episode_start=start)
        start[:] = False
        for i, e in enumerate(envs):
            o, _, term, _, infos[i] = e.step(a[i])
            assert not term, (name, i, infos[i])  # never out of bounds
            obs[i] = o
    return np.array([inf["error"] for inf in infos]), agent


@pytest.mark.parametrize("name", list(TOLERANCE))
def test_agent_reaches_documented_tolerance(name):
    horizon, tol = TOLERANCE[name]
    options = [{"state": q0, "goal": [0.0, 0.0, 0.0]} for q0 in CASES.values()] + [None] * N_RANDOM
    err, _ = run_batch(name, options, horizon)
    assert np.all(err < tol), (name, err)


@pytest.mark.parametrize("name", ["polar", "rtr", "sinusoidal"])
def test_agents_work_with_clock_features_and_any_goal(name):
    horizon, tol = TOLERANCE[name]
    options = [{"state": [1.0, -2.0, 2.5], "goal": [-1.5, 2.0, -2.0]}, {"state": [0.0, 0.0, 0.0], "goal": [2.0, 1.0, math.pi / 2]}]
    err, _ = run_batch(name, options, horizon, clock=True)
    assert np.all(err < tol), err


def test_saturation_is_uniform_scaling():
    u = np.array([[4.0, 2.0], [1.0, 8.0], [0.5, 0.5]])
    s = scale_to_bounds(u, np.array([2.0, 4.0]))
    assert np.allclose(s, [[2.0, 1.0], [0.5, 4.0], [0.5, 0.5]])


def test_decode_error_inverts_the_observation():
    env = gym.make("Unicycle-v0", clock=True)
    obs, _ = env.reset(options={"state": [1.0, 2.0, 3.0], "goal": [-0.5, 0.5, -2.9]})
    e = env.unwrapped.task.error(env.unwrapped.state, env.unwrapped.goal)
    assert np.allclose(decode_error(obs[None], (False, False, True))[0], e, atol=1e-6)


# ----- the laws against independent references ----------------------------------------------
def test_chained_coordinates_transform_the_unicycle_into_chained_form():
    x, y, th, v1, v2 = sp.symbols("x y theta v1 v2", real=True)
    z = sp.Matrix([th, x * sp.cos(th) + y * sp.sin(th), x * sp.sin(th) - y * sp.cos(th)])
    u1, u2 = v2 + z[2] * v1, v1
    qdot = sp.Matrix([u1 * sp.cos(th), u1 * sp.sin(th), u2])
    zdot = sp.simplify(z.jacobian([x, y, th]) * qdot)
    assert sp.simplify(zdot - sp.Matrix([v1, v2, z[1] * v1])) == sp.zeros(3, 1)
    # and the numeric helpers implement the same maps
    rng = np.random.default_rng(0)
    e = rng.normal(size=(5, 3))
    v = rng.normal(size=(5, 2))
    zz = to_chained(e)
    for i in range(5):
        sub = {x: e[i, 0], y: e[i, 1], th: e[i, 2]}
        assert np.allclose(zz[i], [float(c.subs(sub)) for c in z])
    assert np.allclose(from_chained_inputs(zz, v), np.stack([v[:, 1] + zz[:, 2] * v[:, 0], v[:, 0]], -1))


def _vdot(fun, e, u, h=1e-6):
    return (fun(unicycle_flow(e, u[0], u[1], h)) - fun(unicycle_flow(e, u[0], u[1], -h))) / (2 * h)


def test_polar_law_lyapunov_derivative():
    k1, k2, k3 = 1.0, 2.5, 3.0

    def parts(e):
        rho = math.hypot(e[0], e[1])
        g = float(wrap(math.atan2(e[1], e[0]) - e[2] + math.pi))
        return rho, g, float(wrap(g + e[2]))

    def V(e):
        rho, g, d = parts(e)
        return 0.5 * (rho**2 + g**2 + k3 * d**2)

    rng = np.random.default_rng(1)
    for _ in range(20):
        e = rng.uniform([-3, -3, -3], [3, 3, 3])
        u = polar_law(e[None], k1, k2, k3)[0]
        rho, g, _ = parts(e)
        assert _vdot(V, e, u) == pytest.approx(-k1 * math.cos(g) ** 2 * rho**2 - k2 * g**2, rel=1e-5, abs=1e-6)


def test_canudas_law_decay_rates():
    """Independent a(x, y) = theta_d r^2 / (2 y) (the defining formula): adot = -k1 b1^2 a, alphadot = -k2 alpha."""
    k1, k2 = 1.0, 2.0

    def a_of(e):
        td = float(wrap(2 * math.atan2(e[1], e[0])))
        return td * (e[0] ** 2 + e[1] ** 2) / (2 * e[1])

    def alpha_of(e):
        return float(wrap(e[2] - wrap(2 * math.atan2(e[1], e[0]))))

    rng = np.random.default_rng(2)
    for _ in range(20):
        e = rng.uniform([-3, -3, -3], [3, 3, 3])
        if abs(e[0]) < 0.2 or abs(e[1]) < 0.05:
            continue  # away from the discontinuity (y axis) and the removable 0/0 of the formula
        u = canudas_law(e[None], k1, k2)[0]
        a = a_of(e)
        h = 1e-6
        b1 = (a_of(e + h * np.array([math.cos(e[2]), math.sin(e[2]), 0])) - a_of(e - h * np.array([math.cos(e[2]), math.sin(e[2]), 0]))) / (2 * h)
        assert _vdot(a_of, e, u) == pytest.approx(-k1 * b1**2 * a, rel=1e-4, abs=1e-6)
        assert _vdot(alpha_of, e, u) == pytest.approx(-k2 * alpha_of(e), rel=1e-4, abs=1e-6)
    # on the x axis the smooth form is used: a = x, and the law is finite
    assert np.all(np.isfinite(canudas_law(np.array([[1.0, 0.0, 0.3], [-2.0, 0.0, -0.1], [0.0, 0.0, 0.5]]))))


def test_samson_law_lyapunov_derivative():
    """V = (z2^2 + k2 z3^2)/2 has Vdot = -k3 z2^2 for any t (by finite differences of the flow)."""
    k1, k2, k3, c, w = 2.0, 4.0, 2.0, 3.0, 1.0
    rng = np.random.default_rng(3)
    for _ in range(20):
        e = rng.uniform([-3, -3, -3], [3, 3, 3])
        t = rng.uniform(0, 10)
        z = to_chained(e[None])
        u = from_chained_inputs(z, samson_law(z, np.array([t]), k1, k2, k3, c, w))[0]

        def V(q):
            zz = to_chained(q[None])[0]
            return 0.5 * (zz[1] ** 2 + k2 * zz[2] ** 2)

        assert _vdot(V, e, u) == pytest.approx(-k3 * z[0, 1] ** 2, rel=1e-5, abs=1e-6)


def test_homogeneous_law_is_finite_and_zero_at_origin():
    z = np.array([[0.0, 0.0, 0.0], [1e-30, 0.0, 1e-30], [0.1, -0.2, 0.05]])
    v = homogeneous_law(z, np.array([0.3, 0.3, 0.3]))
    assert np.all(np.isfinite(v)) and np.allclose(v[0], 0.0)


def test_rtr_as_printed_drives_away_from_the_goal():
    """Section 7.8.3 prints u1 = -k_p e_p with the unsigned distance e_p, so u1 <= 0 always.
    Case I: after stage 1 the goal lies ahead (theta* = atan(-3) points at it) and the robot
    reverses away at once. Case II: the goal is behind, the robot reverses towards it, but
    the line misses the goal by ~distance x heading tolerance, e_p never vanishes, and past
    the closest point u1 = -k_p e_p keeps reversing: unstable. The signed longitudinal error
    converges in both cases (docs/errata.md)."""
    env = gym.make("Unicycle-v0", terminate_on_success=False, max_episode_steps=10**6)
    from baselines.agents import constants_of
    from baselines.classical.unicycle import RTRAgent

    final, closest = {}, {}
    for signed in (True, False):
        for case, q0 in CASES.items():
            agent = RTRAgent(constants_of(env), signed=signed)
            obs, info = env.reset(options={"state": q0})
            closest[(signed, case)] = info["error"]
            for k in range(400):  # 20 s
                a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
                obs, _, term, _, info = env.step(a)
                closest[(signed, case)] = min(closest[(signed, case)], math.hypot(*env.unwrapped.state[:2]))
                if term:
                    break
            final[(signed, case)] = info["error"]
    assert final[(True, "I")] < 0.02 and final[(True, "II")] < 0.02
    assert closest[(False, "I")] > 3.0  # never came closer than where it started
    assert closest[(False, "II")] < 0.01 and final[(False, "II")] > 1.0  # passed by, then left
