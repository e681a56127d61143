"""Goal-conditioned mode (`envs.goal`): Dict observation, batched compute_reward, HER use.

The generic API tests (check_env of Gymnasium and SB3, determinism, bad actions, frames)
run on every goal env through its registry row; these tests check the goal semantics
against quantities computed independently (hand-written pose distances, the non-goal env).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import nonholonomic_envs  # noqa: F401
from nonholonomic_envs.envs.goal import decode_angles
from nonholonomic_envs.envs.registry import ENVS

GOAL_IDS = [e.id for e in ENVS if e.kwargs.get("goal_conditioned")]
# every kinematic (order-1) env of the suite accepts goal_conditioned=True
ALL_IDS = sorted({e.id for e in ENVS if gym.make(e.id).unwrapped.order == 1})


def rollout(env, steps, seed=0, action_seed=1):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = []
    for _ in range(steps):
        a = rng.uniform(env.action_space.low, env.action_space.high)
        nobs, r, term, trunc, info = env.step(a)
        out.append((nobs, r, info))
        if term or trunc:
            break
    return out


def test_goal_ids_registered():
    assert {"UnicycleGoal-v0", "CarLikeGoal-v0", "SpaceRobotGoal-v0"} <= set(GOAL_IDS)


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_every_env_has_goal_mode(env_id):
    env = gym.make(env_id, goal_conditioned=True)
    obs, info = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    for k, v in obs.items():
        assert env.observation_space[k].contains(v), k
    assert "is_success" in info
    # reachable through the gym.make wrappers, as SB3's VecEnv.env_method does it
    assert callable(env.get_wrapper_attr("compute_reward"))
    env.close()


def test_goal_mode_refuses_order_2():
    with pytest.raises(ValueError, match="order=1"):
        gym.make("Unicycle-v0", goal_conditioned=True, order=2)


def test_non_goal_env_is_not_a_goal_env():
    env = gym.make("Unicycle-v0")
    assert not hasattr(env.unwrapped, "compute_reward")
    assert isinstance(env.observation_space, gym.spaces.Box)


@pytest.mark.parametrize("env_id", GOAL_IDS)
@pytest.mark.parametrize("reward_type", ["sparse", "dense"])
def test_batched_compute_reward_matches_step_rewards(env_id, reward_type):
    env = gym.make(env_id, reward_type=reward_type)
    traj = rollout(env, 60)
    ag = np.stack([o["achieved_goal"] for o, _, _ in traj])
    dg = np.stack([o["desired_goal"] for o, _, _ in traj])
    infos = [i for _, _, i in traj]
    rewards = np.array([r for _, r, _ in traj])
    cr = env.unwrapped.compute_reward
    # (B, g) with a list of infos, and with an object array of infos (as HER stores them)
    assert np.array_equal(cr(ag, dg, infos), rewards)
    assert np.array_equal(cr(ag, dg, np.array(infos, dtype=object)), rewards)
    # single goal pairs
    for k in range(len(traj)):
        assert cr(ag[k], dg[k], infos[k]) == rewards[k]
    # any leading shape
    assert cr(ag.reshape(2, -1, ag.shape[-1])[:, :5], dg.reshape(2, -1, dg.shape[-1])[:, :5], None).shape == (2, 5)


def _unicycle_pose_error(q, qf):
    """Independent: Euclidean position distance and wrapped heading difference."""
    d = np.hypot(q[..., 0] - qf[..., 0], q[..., 1] - qf[..., 1])
    dth = np.angle(np.exp(1j * (q[..., 2] - qf[..., 2])))
    return d, dth


def test_sparse_reward_against_hand_computed_unicycle_success():
    env = gym.make("UnicycleGoal-v0")  # pos_tol 0.05 m, ang_tol 0.1 rad
    rng = np.random.default_rng(3)
    qf = np.column_stack([rng.uniform(-2, 2, 500), rng.uniform(-2, 2, 500), rng.uniform(-np.pi, np.pi, 500)])
    # achieved poses near the goal, straddling both tolerances, across the angle wrap
    q = qf + np.column_stack([rng.uniform(-0.06, 0.06, 500), rng.uniform(-0.06, 0.06, 500), rng.uniform(-0.15, 0.15, 500)])
    enc = lambda p: np.column_stack([p[:, 0], p[:, 1], np.cos(p[:, 2]), np.sin(p[:, 2])])
    r = env.unwrapped.compute_reward(enc(q), enc(qf), [{}] * 500)
    d, dth = _unicycle_pose_error(q, qf)
    expected = np.where((d < 0.05) & (np.abs(dth) < 0.1), 0.0, -1.0)
    assert np.array_equal(r, expected)
    assert 50 < np.sum(expected == 0) < 450  # both outcomes are exercised


def test_goal_distance_wraps_across_pi():
    env = gym.make("UnicycleGoal-v0")
    a, b = np.array([0.3, -0.2, np.pi - 0.02]), np.array([0.3, -0.2, -np.pi + 0.02])
    enc = lambda p: np.array([p[0], p[1], np.cos(p[2]), np.sin(p[2])])
    assert env.unwrapped.compute_reward(enc(a), enc(b), {}) == 0.0  # 0.04 rad apart
    assert np.allclose(decode_angles(enc(a), (False, False, True)), a)


def test_dense_reward_equals_non_goal_reward():
    """Same start, goal and actions: the goal env's dense reward is the task reward."""
    q0, qf = np.array([1.2, -0.7, 2.5]), np.array([-0.4, 0.9, -2.8])
    plain = gym.make("Unicycle-v0", goal=qf)
    goal = gym.make("UnicycleGoal-v0", reward_type="dense", goal=qf)
    plain.reset(seed=0, options={"state": q0})
    obs, _ = goal.reset(seed=0, options={"state": q0})
    assert np.allclose(obs["desired_goal"], [qf[0], qf[1], np.cos(qf[2]), np.sin(qf[2])], atol=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(plain.action_space.low, plain.action_space.high)
        _, r1, *_ = plain.step(a)
        _, r2, *_ = goal.step(a)
        assert np.isclose(r1, r2, rtol=1e-5, atol=1e-6)  # goals are float32 in the observation


def test_random_goals_by_default_and_fixed_goal_kwarg():
    env = gym.make("UnicycleGoal-v0")
    goals = {tuple(np.round(env.reset(seed=s)[0]["desired_goal"], 5)) for s in range(5)}
    assert len(goals) == 5
    dg = np.stack([env.reset(seed=s)[0]["desired_goal"] for s in range(200)])
    assert np.all(np.abs(dg[:, :2]) <= 2.0)  # the start box [-2, 2]^2
    fixed = gym.make("UnicycleGoal-v0", goal=(0.5, 0.5, 1.0))
    assert np.allclose(fixed.reset(seed=1)[0]["desired_goal"], [0.5, 0.5, np.cos(1.0), np.sin(1.0)], atol=1e-6)
    boxed = gym.make("Unicycle-v0", goal_conditioned=True, goal_low=(1, 1, 0), goal_high=(1.5, 1.5, 0.5))
    g = boxed.reset(seed=2)[0]["desired_goal"]
    assert 1 <= g[0] <= 1.5 and 1 <= g[1] <= 1.5


def test_no_termination_on_success_by_default_in_goal_mode():
    qf = np.array([0.0, 0.0, 0.0])
    env = gym.make("UnicycleGoal-v0", goal=qf)
    env.reset(seed=0, options={"state": [0.01, 0.0, 0.0]})
    _, r, term, _, info = env.step(np.zeros(2))
    assert info["is_success"] and r == 0.0 and not term
    env2 = gym.make("UnicycleGoal-v0", goal=qf, terminate_on_success=True)
    env2.reset(seed=0, options={"state": [0.01, 0.0, 0.0]})
    assert env2.step(np.zeros(2))[2]


def test_out_of_bounds_penalized_from_achieved_goal():
    env = gym.make("UnicycleGoal-v0", out_of_bounds_penalty=500.0)
    env.reset(seed=0, options={"state": [9.99, 0.0, 0.0], "goal": [0.0, 0.0, 0.0]})
    _, r, term, _, info = env.step(np.array([2.0, 0.0]))
    assert term and info["out_of_bounds"] and r == -501.0


@pytest.mark.parametrize("kw,name", [({"reward_type": "shaped"}, "reward_type"), ({"goal_conditioned": "yes"}, "goal_conditioned")])
def test_invalid_goal_options(kw, name):
    with pytest.raises(ValueError, match=name):
        gym.make("Unicycle-v0", **({"goal_conditioned": True} | kw))


def test_reward_type_needs_goal_mode():
    with pytest.raises(ValueError, match="reward_type"):
        gym.make("Unicycle-v0", reward_type="sparse")


def test_compute_reward_rejects_bad_shapes():
    env = gym.make("UnicycleGoal-v0")
    with pytest.raises(ValueError, match="goal"):
        env.unwrapped.compute_reward(np.zeros(3), np.zeros(3), {})
    dense = gym.make("UnicycleGoal-v0", reward_type="dense")
    with pytest.raises(ValueError, match="info"):
        dense.unwrapped.compute_reward(np.zeros((4, 4)), np.zeros((4, 4)), [{}] * 3)


def test_her_replay_buffer_relabels_with_compute_reward():
    """SB3's HerReplayBuffer samples relabelled goals and rewards them via compute_reward."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import HerReplayBuffer
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("UnicycleGoal-v0", n_envs=1, seed=0)
    buf = HerReplayBuffer(2000, venv.observation_space, venv.action_space, env=venv, n_sampled_goal=4)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(450):  # one full episode (400 steps) and the start of the next
        a = rng.uniform(-1, 1, (1, 2)).astype(np.float32) * np.array([2.0, 4.0], dtype=np.float32)
        nobs, r, done, infos = venv.step(a)
        buf.add(obs, nobs, a, r, done, infos)
        obs = nobs
    # HerReplayBuffer.sample draws episodes and relabelled goals from the global np.random:
    # seeded here (and put back after), so the "some successes" assertion is reproducible
    saved = np.random.get_state()
    try:
        np.random.seed(0)
        s = buf.sample(256)
    finally:
        np.random.set_state(saved)
    ag = s.next_observations["achieved_goal"].numpy()
    dg = s.observations["desired_goal"].numpy()
    q, qf = decode_angles(ag, (False, False, True)), decode_angles(dg, (False, False, True))
    d, dth = _unicycle_pose_error(q, qf)
    expected = np.where((d < 0.05) & (np.abs(dth) < 0.1), 0.0, -1.0)
    assert np.array_equal(s.rewards.numpy().ravel(), expected)
    assert np.any(expected == 0.0)  # "future" relabelling produces successes
