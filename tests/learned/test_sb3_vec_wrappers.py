"""The training env both ways: native adapter + batched wrapper twins vs DummyVecEnv + per-env wrappers."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import nonholonomic_envs  # noqa: E402,F401
from baselines.sb3 import train as T  # noqa: E402
from baselines.sb3.vec_adapter import NativeVecEnv  # noqa: E402
from baselines.sb3.wrappers import ShapedReward  # noqa: E402

SHAPING = {"step_penalty": 0.05, "success_bonus": 2.0, "log_weight": 0.1, "log_scale": 0.05}
WRAPPERS = [("baselines.sb3.wrappers.UnitActions", {}), ("baselines.sb3.wrappers.ShapedReward", dict(SHAPING))]
# large tolerances and a small arena: successes, out-of-bounds ends and time limits all happen
# within a short random rollout, so the shaping's success bonus and the same-step resets are exercised
CASES = {
    "Unicycle-v0": {"pos_tol": 1.0, "ang_tol": 2.0, "state_bound": 2.5, "max_episode_steps": 15},
    "CarLike-v0": {"pos_tol": 1.0, "ang_tol": 2.0, "state_bound": 2.5, "max_episode_steps": 15},
    "SpaceRobot-v0": {"pos_tol": 0.6, "ang_tol": 0.8, "max_episode_steps": 15},
}


def _info_equal(a: dict, b: dict) -> bool:
    if set(a) != set(b):
        return False
    for k in a:
        if k == "episode":
            # Monitor sums float64 rewards and rounds to 6 decimals, VecMonitor sums float32
            # ones; wall-clock times differ
            ea, eb = a[k], b[k]
            if int(ea["l"]) != int(eb["l"]) or abs(float(ea["r"]) - float(eb["r"])) > 1e-5 * max(1.0, abs(float(eb["r"]))):
                return False
            if ea.get("is_success") != eb.get("is_success"):
                return False
        elif not np.array_equal(np.asarray(a[k]), np.asarray(b[k])):
            return False
    return True


@pytest.mark.parametrize("env_id", sorted(CASES))
def test_native_and_dummy_training_envs_give_the_same_transitions(env_id):
    kw = CASES[env_id]
    n = 4
    native = T.make_train_env(env_id, n, 7, kw, WRAPPERS, vec="native")
    dummy = T.make_train_env(env_id, n, 7, kw, WRAPPERS, vec="dummy")
    assert isinstance(native.unwrapped, NativeVecEnv) and type(dummy.unwrapped).__name__ == "DummyVecEnv"
    assert native.action_space == dummy.action_space == gym.spaces.Box(-1.0, 1.0, dummy.action_space.shape, np.float32)
    # the native sub-envs are exact twins of the single envs for these systems (hand-written
    # scalar kernels), so everything is compared bitwise
    assert np.array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(1)
    m = native.action_space.shape[0]
    ends = successes = 0
    for _ in range(120):
        a = rng.uniform(-1.2, 1.2, (n, m)).astype(np.float32)
        on, rn, dn, infn = native.step(a)
        od, rd, dd, infd = dummy.step(a)
        assert np.array_equal(on, od) and np.array_equal(dn, dd)
        assert rn.dtype == rd.dtype == np.float32 and np.array_equal(rn, rd), (rn, rd)
        assert all(_info_equal(x, y) for x, y in zip(infn, infd)), (infn, infd)
        ends += int(dn.sum())
        successes += sum(bool(i["is_success"]) for i in infd if "terminal_observation" in i)
    assert ends > 0 and successes > 0
    native.close()
    dummy.close()


def test_shaped_reward_matches_its_formula():
    """r' - r from the wrapper, against the formula evaluated by hand (math.log) on the bare env."""
    kw = CASES["Unicycle-v0"]
    bare = gym.make("Unicycle-v0", **kw)
    shaped = ShapedReward(gym.make("Unicycle-v0", **kw), **SHAPING)
    bare.reset(seed=3)
    shaped.reset(seed=3)
    rng = np.random.default_rng(0)
    seen_success = False
    for _ in range(600):
        a = rng.uniform(-2, 2, 2).astype(np.float32)
        _, r0, t0, tr0, i0 = bare.step(a)
        _, r1, t1, tr1, i1 = shaped.step(a)
        p, b, w, s = (SHAPING[k] for k in ("step_penalty", "success_bonus", "log_weight", "log_scale"))
        expect = float(np.float32(r0)) - p - w * math.log(1.0 + i0["error"] / s) + b * float(i0["is_success"])
        assert r1 == pytest.approx(expect, rel=1e-12, abs=1e-12)
        seen_success |= bool(i0["is_success"])
        if t0 or tr0:
            bare.reset()
            shaped.reset()
    assert seen_success


def test_wrapper_without_batched_twin_is_refused_natively():
    wrappers = [("gymnasium.wrappers.ClipAction", {})]
    with pytest.raises(ValueError, match="no batched twin.*--vec dummy"):
        T.make_train_env("Unicycle-v0", 2, 0, {}, wrappers, vec="native")
    venv = T.make_train_env("Unicycle-v0", 2, 0, {}, wrappers, vec="dummy")
    venv.reset()
    venv.close()
    with pytest.raises(ValueError, match="vec must be one of"):
        T.make_train_env("Unicycle-v0", 2, 0, {}, [], vec="subproc")


def test_goal_env_trains_natively():
    """Dict-observation (HER) envs use the native adapter by default, DummyVecEnv on request;
    both give the same first transitions (the full comparison: tests/learned/test_sb3_adapter.py)."""
    venvs = [T.make_train_env("UnicycleGoal-v0", 2, 0, {}, WRAPPERS[:1], vec=vec) for vec in ("native", "dummy")]
    assert [type(v.unwrapped).__name__ for v in venvs] == ["NativeVecEnv", "DummyVecEnv"]
    assert venvs[0].has_attr("compute_reward")
    obs = [v.reset() for v in venvs]
    assert list(obs[0]) == list(obs[1]) and all(np.array_equal(obs[0][k], obs[1][k]) for k in obs[1])
    act = np.array([[0.5, -1.0], [1.0, 0.3]], dtype=np.float32)
    (o1, r1, d1, _), (o2, r2, d2, _) = (v.step(act) for v in venvs)
    assert all(np.array_equal(o1[k], o2[k]) for k in o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
    for v in venvs:
        v.close()


def test_shaping_arguments_validated():
    with pytest.raises(ValueError, match="log_scale"):
        ShapedReward(gym.make("Unicycle-v0"), log_scale=0.0)
    with pytest.raises(ValueError, match="log_weight"):
        ShapedReward(gym.make("Unicycle-v0"), log_weight=-1.0)


def test_alive_bonus_adds_a_constant_per_step_both_ways():
    """alive_bonus: r' - r = alive_bonus per step (nothing else set), per-env wrapper and batched twin alike."""
    from baselines.sb3.vec_wrappers import VecShapedReward
    from baselines.sb3.wrappers import RewardShaping

    r = np.array([-0.3, -1.5, 0.0])
    out = RewardShaping(alive_bonus=1.0)(r, np.array([0.1, 2.0, 0.0]), np.array([False, False, True]))
    np.testing.assert_allclose(out, r + 1.0)
    with pytest.raises(ValueError, match="alive_bonus"):
        RewardShaping(alive_bonus=-1.0)
    kw = CASES["Unicycle-v0"]
    bare, shaped = gym.make("Unicycle-v0", **kw), ShapedReward(gym.make("Unicycle-v0", **kw), alive_bonus=0.5)
    bare.reset(seed=5)
    shaped.reset(seed=5)
    for a in np.random.default_rng(1).uniform(-2, 2, (10, 2)).astype(np.float32):
        _, r0, t0, tr0, _ = bare.step(a)
        _, r1, _, _, _ = shaped.step(a)
        assert r1 == pytest.approx(float(np.float32(r0)) + 0.5, abs=1e-12)
        if t0 or tr0:
            break
    venv = NativeVecEnv("Unicycle-v0", 2)
    assert VecShapedReward(venv, alive_bonus=0.5).shaping.alive_bonus == 0.5


GOAL_WRAPPERS = [("baselines.sb3.wrappers.UnitActions", {}), ("baselines.sb3.wrappers.GoalShapedReward", dict(SHAPING))]
# starts and goals drawn from a small box with loose tolerances: successes, ends and resets happen
GOAL_CASE = {"pos_tol": 1.0, "ang_tol": 3.0, "state_bound": 2.5, "start_low": [-0.6, -0.6, -1.0], "start_high": [0.6, 0.6, 1.0],
             "max_episode_steps": 15}


def _by_hand(env, achieved, desired, base):
    """The shaping of (achieved, desired) by hand: decode with atan2, the unicycle's goal-frame
    error written out (R(theta_g)^T (p - p_g), wrapped theta - theta_g), math.log."""
    p, b, w, s = (SHAPING[k] for k in ("step_penalty", "success_bonus", "log_weight", "log_scale"))
    out = []
    for ag, dg, r in zip(np.atleast_2d(achieved), np.atleast_2d(desired), np.atleast_1d(base)):
        th, thg = math.atan2(ag[3], ag[2]), math.atan2(dg[3], dg[2])
        dx, dy = ag[0] - dg[0], ag[1] - dg[1]
        ex, ey = math.cos(thg) * dx + math.sin(thg) * dy, -math.sin(thg) * dx + math.cos(thg) * dy
        eth = (th - thg + math.pi) % (2 * math.pi) - math.pi
        err = math.sqrt(ex * ex + ey * ey + eth * eth)
        ok = math.hypot(ex, ey) < env.task.pos_tol and abs(eth) < env.task.ang_tol
        out.append(r - p - w * math.log1p(err / s) + b * ok)
    return np.array(out)


def test_goal_shaped_reward_relabels_with_hers_call_both_ways():
    """GoalShapedReward (per env, DummyVecEnv) and VecGoalShapedReward (native): HER's call
    `env_method("compute_reward", achieved, desired, infos, indices=[0])` on relabelled goals
    gives the bare env's compute_reward plus the shaping of those goals, computed by hand; the
    step reward is the shaped compute_reward of the step's own goals; both paths agree."""
    venvs = {vec: T.make_train_env("UnicycleGoal-v0", 3, 5, GOAL_CASE, GOAL_WRAPPERS, vec=vec) for vec in ("native", "dummy")}
    bare = gym.make("UnicycleGoal-v0", **{k: v for k, v in GOAL_CASE.items() if k != "max_episode_steps"}).unwrapped
    rng = np.random.default_rng(4)
    for v in venvs.values():
        v.reset()
    successes = 0
    for _ in range(40):
        a = rng.uniform(-1.0, 1.0, (3, 2)).astype(np.float32)
        out = {vec: v.step(a) for vec, v in venvs.items()}
        (on, rn, dn, _), (od, rd, dd, infd) = out["native"], out["dummy"]
        assert np.array_equal(dn, dd) and all(np.array_equal(on[k], od[k]) for k in od)
        np.testing.assert_allclose(rn, rd, rtol=1e-6, atol=1e-6)
        for i, info in enumerate(infd):
            last = info.get("terminal_observation", {k: od[k][i] for k in od})
            base = bare.compute_reward(last["achieved_goal"], last["desired_goal"], info)
            np.testing.assert_allclose(rd[i], _by_hand(bare, last["achieved_goal"], last["desired_goal"], base)[0], rtol=1e-5, atol=1e-5)
            successes += bool(info["is_success"])
        # relabelled goals: other sub-envs' achieved goals
        ag = np.asarray(od["achieved_goal"], dtype=float)
        dg = np.roll(ag, 1, axis=0) + rng.normal(scale=0.2, size=ag.shape) * (rng.uniform(size=(3, 1)) < 0.5)
        infos = [{} for _ in range(3)]
        want = _by_hand(bare, ag, dg, bare.compute_reward(ag, dg, infos))
        for v in venvs.values():
            got = np.asarray(v.env_method("compute_reward", ag, dg, infos, indices=[0])[0], dtype=float)
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert successes > 0
    for v in venvs.values():
        v.close()
    with pytest.raises(ValueError, match="goal-conditioned"):
        T.make_train_env("Unicycle-v0", 2, 0, {}, GOAL_WRAPPERS, vec="native")


def test_goal_frame_extractor_is_the_task_error_and_se2_invariant():
    """GoalFrameExtractor's features against the unicycle task's own goal-frame error (numpy,
    `task.error` of the decoded configurations), and unchanged when start and goal move by
    the same planar rigid motion."""
    import torch as th

    from baselines.sb3.features import GoalFrameExtractor

    env = gym.make("UnicycleGoal-v0", clock=True).unwrapped
    ext = GoalFrameExtractor(env.observation_space)
    rng = np.random.default_rng(0)
    B = 64
    q = env.system.wrap(rng.uniform([-3, -3, -4], [3, 3, 4], (B, 3)))
    g = env.system.wrap(rng.uniform([-3, -3, -4], [3, 3, 4], (B, 3)))
    t = rng.uniform(0, 10, B)
    obs = env.observe(q, g, t)
    feats = ext({k: th.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in obs.items()}).numpy()
    assert feats.shape == (B, ext.features_dim) == (B, 4 + 2 * len(env.clock_frequencies))
    e = env.task.error(q, g)
    np.testing.assert_allclose(feats[:, :2], e[:, :2], atol=1e-5)
    np.testing.assert_allclose(feats[:, 2], np.cos(e[:, 2]), atol=1e-5)
    np.testing.assert_allclose(feats[:, 3], np.sin(e[:, 2]), atol=1e-5)
    np.testing.assert_allclose(feats[:, 4:], env.clock_features(t), atol=1e-6)
    # a rigid motion h = (a, b, phi) applied to both
    a, b, phi = 1.3, -0.7, 2.1
    R = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])

    def move(x):
        out = x.copy()
        out[:, :2] = x[:, :2] @ R.T + [a, b]
        out[:, 2] = x[:, 2] + phi
        return env.system.wrap(out)

    obs2 = env.observe(move(q), move(g), t)
    feats2 = ext({k: th.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in obs2.items()}).numpy()
    np.testing.assert_allclose(feats2, feats, atol=2e-5)
    with pytest.raises(ValueError, match="goal-env Dict"):
        GoalFrameExtractor(gym.spaces.Dict({"observation": gym.spaces.Box(-1, 1, (4,))}))
