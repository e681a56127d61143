"""SpaceRobotDynamic-v0 vs SpaceRobotPhysics-v0 (section 7.7): the same torque sequence on
both envs, pymunk's angular momentum, shared spaces and arguments.

(check_env, determinism, bad actions, frames, kernels vs sympy and RK4 vs solve_ivp for both
IDs run in the generic tests over the registry.)
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nonholonomic_envs.physics.validation import torque_sequence

#: max over 5 s (100 steps of 0.05 s) of |theta_1| and |phi_i| differences between the
#: two envs under the same torques [rad]; measured 1.9e-4 rad (theta_1), 4.2e-4 rad (phi).
ENV_ANGLE_TOL = 1e-3
#: drift of pymunk's total angular momentum in SpaceRobotPhysics-v0 over 5 s [kg m^2/s];
#: measured 1.2e-6 in the cross-validation test (L scale ~1.7 kg m^2/s).
ENV_MOMENTUM_TOL = 2e-5


def _run(env_id: str, x0: np.ndarray, taus: np.ndarray):
    env = gym.make(env_id)
    env.reset(seed=0, options={"state": x0})
    states, momenta = [env.unwrapped.state.copy()], []
    for tau in taus:
        obs, r, term, trunc, info = env.step(tau.astype(np.float32))
        assert not term, info
        states.append(env.unwrapped.state.copy())
        sims = getattr(env.unwrapped.plant, "_sims", None)
        if sims:
            momenta.append(sims[0][0].angular_momentum())
    env.close()
    return np.array(states), np.array(momenta)


def _unwrap(a: np.ndarray) -> np.ndarray:
    return np.unwrap(a, axis=0)


def test_dynamic_and_physics_envs_agree_under_the_same_torques():
    x0 = np.array([0.6, -0.8, 0.5, 0.0, 0.0])
    taus = torque_sequence(3, 100, tau_max=2.0, seed=3)
    xd, _ = _run("SpaceRobotDynamic-v0", x0, taus)
    xp, L = _run("SpaceRobotPhysics-v0", x0, taus)
    dq = np.abs(_unwrap(xd[:, :3]) - _unwrap(xp[:, :3]))
    assert np.max(dq[:, 0]) < ENV_ANGLE_TOL, np.max(dq[:, 0])
    assert np.max(dq[:, 1:]) < ENV_ANGLE_TOL, np.max(dq[:, 1:])
    assert np.max(np.abs(xd[:, 3:] - xp[:, 3:])) < 10 * ENV_ANGLE_TOL
    # the torques really moved the chain, theta_1 included
    assert np.ptp(_unwrap(xd[:, 0])) > 0.1 and np.max(np.abs(xd[:, 3:])) > 0.2
    assert np.max(np.abs(L)) < ENV_MOMENTUM_TOL


def test_dynamic_env_matches_solve_ivp_over_5_s():
    env = gym.make("SpaceRobotDynamic-v0")
    x0 = np.array([0.1, 0.4, -0.3, 0.0, 0.0])
    env.reset(options={"state": x0})
    sysm = env.unwrapped.plant
    taus = torque_sequence(3, 100, seed=9)
    x = x0.copy()
    for tau in taus:
        env.step(tau.astype(np.float32))
        x = solve_ivp(lambda t, y: sysm.qdot(y, tau.astype(np.float32).astype(float)), (0, 0.05), x, rtol=1e-11, atol=1e-12, method="DOP853").y[:, -1]
    assert np.allclose(env.unwrapped.state, sysm.wrap(x), atol=1e-7)


def test_physics_env_momentum_stays_zero_and_com_fixed():
    env = gym.make("SpaceRobotPhysics-v0")
    env.reset(seed=4)
    sim_L = []
    for tau in torque_sequence(3, 100, seed=4):
        env.step(tau.astype(np.float32))
        sim = env.unwrapped.plant._sims[0][0]
        sim_L.append(sim.angular_momentum())
    assert np.max(np.abs(sim_L)) < ENV_MOMENTUM_TOL
    assert np.allclose(sim.linear_momentum(), 0.0, atol=1e-10)
    # reset re-creates the chain at rest at the new start
    env.reset(seed=5)
    env.step(np.zeros(2, dtype=np.float32))
    assert abs(env.unwrapped.plant._sims[0][0].angular_momentum()) < 1e-12
    assert env.unwrapped.plant._sims[0][0].kinetic_energy() < 1e-20


def test_same_spaces_and_an_agent_runs_unchanged_on_both():
    def policy(obs):  # a fixed linear feedback of the observation
        return np.clip(-0.5 * obs[[3, 5]] - 0.8 * obs[6:8], -2, 2).astype(np.float32)

    envs = [gym.make("SpaceRobotDynamic-v0"), gym.make("SpaceRobotPhysics-v0")]
    assert envs[0].observation_space == envs[1].observation_space
    assert envs[0].action_space == envs[1].action_space
    assert envs[0].observation_space.shape == (12,) and envs[0].action_space.shape == (2,)  # e (cos, sin) x3, absolute phi (cos, sin) x2, v x2
    finals = []
    for env in envs:
        obs, _ = env.reset(seed=2)
        ret = 0.0
        for _ in range(60):
            obs, r, term, trunc, info = env.step(policy(obs))
            ret += r
            if term or trunc:
                break
        finals.append((obs, ret))
    assert np.allclose(finals[0][0], finals[1][0], atol=5e-3)
    assert finals[0][1] == pytest.approx(finals[1][1], rel=1e-3)


def test_tau_max_argument_and_order_constant():
    env = gym.make("SpaceRobotDynamic-v0", tau_max=(1.0, 3.0), n_bodies=3)
    assert np.allclose(env.action_space.high, [1.0, 3.0]) and env.unwrapped.order == 2
    assert env.unwrapped.plant.action_bound_name == "tau_max" and env.unwrapped.system.n == 3
    with pytest.raises(ValueError, match="tau_max"):
        gym.make("SpaceRobotDynamic-v0", tau_max=-1.0)
    for other in ("u_max", "a_max"):
        with pytest.raises(ValueError, match=other):
            gym.make("SpaceRobotDynamic-v0", **{other: 1.0})
    with pytest.raises(ValueError, match="order"):
        gym.make("SpaceRobotPhysics-v0", order=1)
    for bad in ({"substep": 0.0}, {"substep": 0.05}, {"iterations": 0}, {"iterations": 2.5}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            gym.make("SpaceRobotPhysics-v0", **bad)
    fine = gym.make("SpaceRobotPhysics-v0", substep=0.003)  # 0.05 s = 17 equal pymunk steps
    fine.reset(seed=0)
    fine.step(np.ones(2, dtype=np.float32))
    assert fine.unwrapped.plant._sims[0][0].substep == pytest.approx(0.05 / 17)
    with pytest.raises(ValueError, match="n_bodies"):
        gym.make("SpaceRobotPhysics-v0", n_bodies=1)
    with pytest.raises(ValueError, match=r"d\[1\]"):
        gym.make("SpaceRobotPhysics-v0", d=(0.5, 2.0, 0.5))
    e4 = gym.make("SpaceRobotPhysics-v0", n_bodies=4)
    assert e4.observation_space.shape == (17,) and e4.action_space.shape == (3,)
    e4.reset(seed=0)
    e4.step(e4.action_space.sample())
