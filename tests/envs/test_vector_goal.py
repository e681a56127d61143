"""The native vector env of the goal-conditioned envs (Dict observations, `envs.goal`).

The reference is gymnasium's own `SyncVectorEnv` over `gym.make` copies: N single envs,
seeded seed + i by gymnasium's vector reset, autoreset and their infos aggregated by
gymnasium's code (not ours), in each of the three autoreset modes. Every goal-conditioned
registered variant is compared step by step through out-of-bounds, success and time-limit
episode ends: every Dict key of the observations, rewards, terminated/truncated, the infos
(values and `_key` masks, `final_obs`/`final_info` included) and the sub-envs' states and
goals.
"""

import gymnasium as gym
import numpy as np
import pytest
from conftest import variant_id
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from test_vector import GOAL_VARIANTS, _small_arena

from nonholonomic_envs.envs.vector import NonholonomicVectorEnv

GOAL_IDS = [variant_id(v) for v in GOAL_VARIANTS]
MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED]
MODE_IDS = ["next", "same", "disabled"]

#: Envs whose task error differs in the last bit between a single configuration and a
#: batch: ChainedForm's `_free_orbit` raises the error coordinate to integer powers, and
#: numpy's `x ** k` of a 0-d operand (the single env) and of an array (the batch) round
#: differently (e.g. ~3% of random x for k = 3). Compared to 1e-12 instead of bitwise.
_POWER_ROUNDING = {"ChainedForm-v0"}


def _exact(env_id: str) -> bool:
    return env_id not in _POWER_ROUNDING


def _episode_kwargs(env_id, kw):
    """kw plus a small arena (out-of-bounds ends), success termination with loose tolerances
    (success ends), for the comparison runs; the time limit is passed separately."""
    return _small_arena(env_id, {**kw, "terminate_on_success": True, "pos_tol": 1.0, "ang_tol": 1.2})


def _same(a, b, exact, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, (what, a.shape, b.shape)
    if exact or a.dtype == bool:
        assert np.array_equal(a, b), (what, a, b)
    else:
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=what)


def _same_obs(a, b, exact, what):
    assert isinstance(a, dict) and set(a) == set(b) == {"observation", "achieved_goal", "desired_goal"}, (what, a.keys())
    for k in b:
        assert a[k].dtype == np.float32 == b[k].dtype, (what, k)
        # float32 observations: the 1e-12 differences of `_POWER_ROUNDING` envs may flip the
        # last float32 bit
        if exact:
            assert np.array_equal(a[k], b[k]), (what, k, a[k], b[k])
        else:
            np.testing.assert_allclose(a[k], b[k], rtol=1e-6, atol=1e-6, err_msg=f"{what} {k}")


def _same_info(a, b, exact, what, n):
    """Vector infos equal: each key's `_key` mask, and its values where the mask holds (a key
    absent from one side counts as an all-False mask, as gymnasium creates keys lazily)."""
    none = np.zeros(n, dtype=bool)
    for k in sorted({k for k in set(a) | set(b) if not k.startswith("_")}):
        ma, mb = a.get("_" + k, none), b.get("_" + k, none)
        assert np.array_equal(ma, mb), (what, k, ma, mb)
        if not mb.any():
            continue
        if k == "final_obs":
            for i in np.flatnonzero(mb):
                if isinstance(b[k][i], dict):
                    _same_obs(a[k][i], b[k][i], exact, f"{what} final_obs[{i}]")
                else:  # Box envs
                    assert np.array_equal(a[k][i], b[k][i]), what
        elif k == "final_info":
            _same_info(a[k], b[k], exact, f"{what} final_info", n)
        else:
            _same(np.asarray(a[k])[mb], np.asarray(b[k])[mb], exact, f"{what} {k}")


def _actions(rng, n, hi):
    """Row 0: every input at its bound (+30%, clipped); row 1: the first input only (drives
    straight out of the arena); the others uniform in 1.3 x the bounds (clipping exercised)."""
    act = (rng.uniform(-1.3, 1.3, (n, hi.size)) * hi).astype(np.float32)
    act[0] = 1.3 * hi
    act[1] = 0.0
    act[1, 0] = hi[0]
    return act


def _reversing(rng, n, hi):
    """`_actions` with row 2 reversing at full steering (jackknifes a trailer train)."""
    act = _actions(rng, n, hi)
    act[2] = 1.3 * hi
    act[2, 0] = -1.3 * hi[0]
    return act


def _run(env_id, kw, mode, n=4, steps=120, seed=9, max_steps=40, actions=_actions):
    """Yield (native step result, SyncVectorEnv step result, native venv, sync venv) per step
    (the reset first), stepping both with the same actions. In DISABLED mode the ended
    sub-envs are reset by `reset(options={"reset_mask": done})` after the step (yielded too)."""
    native = gym.make_vec(env_id, num_envs=n, max_episode_steps=max_steps, autoreset_mode=mode, **kw)
    assert isinstance(native, NonholonomicVectorEnv)
    sync = gym.vector.SyncVectorEnv(
        [lambda: gym.make(env_id, max_episode_steps=max_steps, **kw) for _ in range(n)], autoreset_mode=mode
    )
    yield "reset", native.reset(seed=seed), sync.reset(seed=seed), native, sync
    rng = np.random.default_rng(seed)
    hi = native.single_action_space.high
    for _ in range(steps):
        act = actions(rng, n, hi)
        rn, rs = native.step(act), sync.step(act)
        yield "step", rn, rs, native, sync
        done = rs[2] | rs[3]
        if mode is AutoresetMode.DISABLED and done.any():
            yield "reset", native.reset(options={"reset_mask": done}), sync.reset(options={"reset_mask": done.copy()}), native, sync
    native.close()
    sync.close()


@pytest.mark.parametrize("mode", MODES, ids=MODE_IDS)
@pytest.mark.parametrize("variant", GOAL_VARIANTS, ids=GOAL_IDS)
def test_goal_vector_env_equals_sync_vector_env(variant, mode):
    env_id, kw = variant
    kw = _episode_kwargs(env_id, kw)
    exact = _exact(env_id)
    ends = {"out_of_bounds": 0, "success": 0, "truncated": 0}
    n = 4
    for kind, rn, rs, native, sync in _run(env_id, kw, mode, n=n):
        for i, e in enumerate(sync.envs):
            _same(native.state[i], e.unwrapped.state, exact, "state")
            _same(native.goal[i], e.unwrapped.goal, True, "goal")  # drawn, not computed: bitwise
        if kind == "reset":
            _same_obs(rn[0], rs[0], exact, "reset obs")
            _same_info(rn[1], rs[1], exact, "reset info", n)
            continue
        (on, r_n, te_n, tr_n, in_), (os_, r_s, te_s, tr_s, is_) = rn, rs
        _same_obs(on, os_, exact, "obs")
        assert r_n.dtype == np.float64 and r_n.shape == (n,)
        _same(r_n, r_s, exact, "reward")
        assert np.array_equal(te_n, te_s) and np.array_equal(tr_n, tr_s)
        _same_info(in_, is_, exact, "info", n)
        # the kinds of episode end seen (from gymnasium's side)
        step_info = is_.get("final_info", is_) if mode is AutoresetMode.SAME_STEP else is_
        for i in np.flatnonzero(te_s | tr_s):
            if tr_s[i] and not te_s[i]:
                ends["truncated"] += 1
            elif step_info["out_of_bounds"][i]:
                ends["out_of_bounds"] += 1
            elif step_info["is_success"][i]:
                ends["success"] += 1
    assert ends["truncated"] >= 2 and ends["success"] >= 1, ends
    if len(native.env.task._lin_idx):  # an arena to leave (the space robot's q is all angles)
        assert ends["out_of_bounds"] >= 1, ends


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP], ids=["next", "same"])
@pytest.mark.parametrize("variant", GOAL_VARIANTS, ids=GOAL_IDS)
def test_compute_reward_on_batches_equals_step_rewards(variant, mode):
    """HER's call pattern: the prototype's `compute_reward(achieved (B, g), desired (B, g),
    [info_0, ..., info_B-1])` on the step's own goals and per-row infos (with the applied
    input u) returns the rewards the vector env gave. SAME_STEP: the goals of an ended
    episode are in final_obs, its u in final_info."""
    env_id, kw = variant
    kw = _episode_kwargs(env_id, kw)
    venv = gym.make_vec(env_id, num_envs=4, max_episode_steps=30, autoreset_mode=mode, **kw)
    venv.reset(seed=3)
    rng = np.random.default_rng(3)
    hi = venv.single_action_space.high
    ag, dg, infos, rewards = [], [], [], []
    zero_rows = 0
    for _ in range(80):
        obs, r, te, tr, info = venv.step(_actions(rng, 4, hi))
        for i in range(4):
            src_obs, src_info = obs, info
            if mode is AutoresetMode.SAME_STEP and (te[i] or tr[i]):
                src_obs, src_info = {k: v[None] for k, v in info["final_obs"][i].items()}, info["final_info"]
                row = 0
            else:
                row = i
            # NEXT_STEP's reset step: no transition, reward 0 (on a step where every sub-env
            # resets, none reports u and the key is absent, as in SyncVectorEnv)
            if "_u" not in src_info or not src_info["_u"][i]:
                assert r[i] == 0.0
                zero_rows += 1
                continue
            ag.append(src_obs["achieved_goal"][row])
            dg.append(src_obs["desired_goal"][row])
            infos.append({"u": src_info["u"][i], "error": float(src_info["error"][i])})
            rewards.append(r[i])
    assert (zero_rows > 0) == (mode is AutoresetMode.NEXT_STEP)
    got = venv.env.compute_reward(np.stack(ag), np.stack(dg), infos)
    assert got.shape == (len(rewards),)
    _same(got, rewards, _exact(env_id), "compute_reward")
    # the dense reward's input term comes from info["u"]: without it the rewards change
    # (sparse: they do not)
    bare = venv.env.compute_reward(np.stack(ag), np.stack(dg), [{} for _ in infos])
    dense = venv.env.goal_mode.reward_type == "dense"
    assert np.array_equal(bare, got) != dense
    venv.close()


@pytest.mark.parametrize("env_id", ["UnicycleGoal-v0", "CarLikeGoal-v0", "SpaceRobotGoal-v0"])
def test_make_vec_goal_env_is_native(env_id):
    venv = gym.make_vec(env_id, num_envs=5)
    assert isinstance(venv, NonholonomicVectorEnv)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert venv.max_episode_steps == gym.spec(env_id).max_episode_steps
    single = gym.make(env_id)
    assert venv.single_observation_space == single.observation_space
    assert venv.observation_space == batch_space(single.observation_space, 5)
    obs, _ = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    for _ in range(3):
        obs, r, te, tr, info = venv.step(venv.action_space.sample())
        assert venv.observation_space.contains(obs) and r.shape == (5,)
        assert info["u"].shape == (5, venv.single_action_space.shape[0]) and info["u"].dtype == np.float64
    # goal_conditioned=True on a Box ID is native as well
    v2 = gym.make_vec("Unicycle-v0", num_envs=2, goal_conditioned=True)
    assert isinstance(v2, NonholonomicVectorEnv) and isinstance(v2.single_observation_space, gym.spaces.Dict)


def test_goal_autoresets_draw_new_goals_per_sub_env():
    """Each autoreset draws a new random goal from the sub-env's own generator: the desired
    goal changes at the reset step and equals the single env's second episode."""
    venv = gym.make_vec("UnicycleGoal-v0", num_envs=3, max_episode_steps=2)
    obs0, _ = venv.reset(seed=20)
    a = np.zeros((3, 2), dtype=np.float32)
    venv.step(a)
    venv.step(a)
    obs, *_ = venv.step(a)  # NEXT_STEP: the reset step
    single = gym.make("UnicycleGoal-v0")
    for i in range(3):
        first, _ = single.reset(seed=20 + i)
        second, _ = single.reset()
        assert np.array_equal(obs0["desired_goal"][i], first["desired_goal"])
        assert np.array_equal(obs["desired_goal"][i], second["desired_goal"])
        assert not np.array_equal(second["desired_goal"], first["desired_goal"])
    assert len({tuple(g) for g in obs["desired_goal"]}) == 3


def test_goal_reset_options_per_sub_env():
    """options["goal"] of shape (N, n) sets one goal per sub-env (desired_goal = its encoding)."""
    goals = np.array([[0.5, -0.5, 0.3], [1.0, 1.0, -3.0], [-1.0, 0.0, 3.1]])
    venv = gym.make_vec("UnicycleGoal-v0", num_envs=3)
    obs, _ = venv.reset(seed=1, options={"goal": goals})
    single = gym.make("UnicycleGoal-v0")
    for i in range(3):
        ref, _ = single.reset(seed=1 + i, options={"goal": goals[i]})
        for k in ref:
            assert np.array_equal(obs[k][i], ref[k]), k


@pytest.mark.parametrize("mode", MODES, ids=MODE_IDS)
@pytest.mark.parametrize("env_id", ["Unicycle-v0", "NTrailer-v0", "UnicycleDynamic-v0"])
def test_box_env_infos_equal_sync_vector_env(env_id, mode):
    """The info convention above (keys, `_key` masks, final_info, a SAME_STEP reset row with
    its reset info only) holds for Box-observation envs too (the compiled Unicycle-v0 step, the
    jackknife key of NTrailer-v0, a dynamic plant); their observations and rewards are compared
    in tests/envs/test_vector.py."""
    n = 4
    kw = _small_arena(env_id, {})
    seen = set()
    for kind, rn, rs, native, sync in _run(env_id, kw, mode, n=n, steps=80, max_steps=25, actions=_reversing):
        if kind == "reset":
            _same_info(rn[1], rs[1], False, "reset info", n)
            continue
        assert np.array_equal(rn[2], rs[2]) and np.array_equal(rn[3], rs[3])
        np.testing.assert_allclose(rn[1], rs[1], rtol=1e-12, atol=1e-12)
        _same_info(rn[4], rs[4], False, "info", n)
        seen |= {k for k in rs[4] if not k.startswith("_")} | {f"final_info.{k}" for k in rs[4].get("final_info", {})}
    assert "out_of_bounds" in seen
    if mode is AutoresetMode.SAME_STEP:
        assert {"final_obs", "final_info.out_of_bounds"} <= seen
    if env_id == "NTrailer-v0":
        assert "jackknife" in seen or "final_info.jackknife" in seen
