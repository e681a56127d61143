"""Dynamic feedback linearization of the unicycle (`dfl`) at order 2 and at the torque level.

* sympy: along the order-2 unicycle (7.43) with a1 = zeta and the law's (zetadot, a2), the
  third derivative of p = (x, y) equals the commanded jerk j (the linearization is exact);
* from seeded starts (at rest, xi = 0: the guarded singularity) |p| < 1e-3 m after 20 s
  on Unicycle-v0 (order=2) and on UnicycleDynamic-v0;
* the torque level uses plant_params: with (m, J) = (2, 0.3) and tau_max scaled alike the
  closed loop equals the order-2 one;
* batched predict equals per-env predict.
"""

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp
from agent_checks import check_batched_equals_single

import nonholonomic_envs  # noqa: F401
from baselines.agents import make_agent
from baselines.classical.dfl import dfl_law

ENVS = [("Unicycle-v0", {"order": 2}), ("UnicycleDynamic-v0", {})]


def test_law_linearizes_exactly():
    x, y, th, xi, w, zeta, zd, a2 = sp.symbols("x y theta xi w zeta zetadot a2", real=True)
    t = sp.Symbol("t")
    X = {s: sp.Function(s.name)(t) for s in (x, y, th, xi, w, zeta)}
    # order-2 unicycle with the compensator: xi' = zeta, zeta' = zetadot, w' = a2
    rates = {X[x]: X[xi] * sp.cos(X[th]), X[y]: X[xi] * sp.sin(X[th]), X[th]: X[w], X[xi]: X[zeta], X[zeta]: zd, X[w]: a2}

    def d(expr):
        return sp.diff(expr, t).subs({sp.Derivative(f, t): r for f, r in rates.items()})

    p = sp.Matrix([X[x], X[y]])
    p3 = d(d(d(p)))
    back = {X[s]: s for s in X}
    p3 = p3.subs(back)
    rng = np.random.default_rng(1)
    for _ in range(5):
        vals = dict(zip((x, y, th, xi, w, zeta), rng.uniform(-1.5, 1.5, 6)))
        vals[xi] = abs(vals[xi]) + 0.2  # away from the guarded singularity
        e = np.array([[vals[x], vals[y], vals[th]]])
        v = np.array([[vals[xi], vals[w]]])
        gains = (1.0, 3.0, 3.0)
        zdot, a = dfl_law(e, v, np.array([vals[zeta]]), gains, 0.05)
        pd = vals[xi] * np.array([np.cos(vals[th]), np.sin(vals[th])])
        pdd = np.array(
            [np.cos(vals[th]) * vals[zeta] - np.sin(vals[th]) * vals[xi] * vals[w], np.sin(vals[th]) * vals[zeta] + np.cos(vals[th]) * vals[xi] * vals[w]]
        )
        j = -gains[0] * e[0, :2] - gains[1] * pd - gains[2] * pdd
        got = np.array(p3.subs({**vals, zd: float(zdot[0]), a2: float(a[0])}).evalf(), dtype=float).ravel()
        assert np.allclose(got, j, atol=1e-9)


def _rollout(env_id, kw, seed, steps=400):
    env = gym.make(env_id, terminate_on_success=False, max_episode_steps=steps, **kw)
    obs, _ = env.reset(seed=seed)
    agent = make_agent("dfl", env)
    traj = []
    for k in range(steps):
        a, _ = agent.predict(obs, episode_start=np.array([k == 0]))
        obs, _, term, _, info = env.step(a)
        assert not term, info
        traj.append(env.unwrapped.state.copy())
    return np.array(traj)


@pytest.mark.parametrize("env_id, kw", ENVS)
def test_reaches_the_goal_position(env_id, kw):
    for seed in range(4):
        traj = _rollout(env_id, kw, seed)
        q = traj[-1]
        assert np.hypot(q[0], q[1]) < 1e-3, (seed, q)
        assert abs(q[3]) < 1e-3  # at rest in translation
        assert np.hypot(traj[0, 0], traj[0, 1]) > 0.3  # it did move to get there


def test_torque_level_uses_the_plant_inertia():
    ref = _rollout("Unicycle-v0", {"order": 2}, 3, steps=100)
    heavy = _rollout("UnicycleDynamic-v0", {"m": 2.0, "J": 0.3, "tau_max": (8.0, 2.4)}, 3, steps=100)
    assert np.allclose(ref, heavy, atol=1e-9)


@pytest.mark.parametrize("env_id, kw", ENVS)
def test_batched_predict_equals_per_env_predict(env_id, kw):
    envs = [gym.make(env_id, terminate_on_success=False, max_episode_steps=10**6, **kw) for _ in range(3)]
    check_batched_equals_single("dfl", envs, [e.reset(seed=20 + i)[0] for i, e in enumerate(envs)], lambda e: e.reset(seed=99)[0])
