"""The SB3 VecEnv adapter of the native vector env, against SB3's own DummyVecEnv."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize  # noqa: E402
from test_vector import NATIVE_IDS, NATIVE_VARIANTS, _flat, _small_arena  # noqa: E402

from baselines.sb3.vec_adapter import NativeVecEnv, make_native_vec_env  # noqa: E402


def _pair(env_id, kw, n, max_steps):
    native = NativeVecEnv(env_id, n, max_episode_steps=max_steps, **kw)
    dummy = DummyVecEnv([lambda: gym.make(env_id, max_episode_steps=max_steps, **kw) for _ in range(n)])
    return native, dummy


def _same(a, b, exact):
    a, b = _flat(a), _flat(b)
    if exact:
        return np.array_equal(a, b)
    return np.allclose(a, b, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("variant", NATIVE_VARIANTS, ids=NATIVE_IDS)
def test_adapter_transitions_equal_dummy_vec_env(variant):
    """Same seeds, same actions: observations, rewards, dones, infos (terminal_observation,
    TimeLimit.truncated, ...) and reset_infos equal DummyVecEnv over gym.make copies."""
    env_id, kw = variant
    kw = _small_arena(env_id, kw)  # frequent out-of-bounds terminations
    n = 3
    native, dummy = _pair(env_id, kw, n, max_steps=20)
    exact = True  # the same compiled step (or numpy methods) row by row in both
    native.seed(3)
    dummy.seed(3)
    assert _same(native.reset(), dummy.reset(), exact)
    assert native.reset_infos == dummy.reset_infos if exact else True
    rng = np.random.default_rng(0)
    hi = native.action_space.high
    dones_seen = truncs_seen = 0
    for _ in range(50):
        act = (rng.uniform(-1.3, 1.3, (n, hi.size)) * hi).astype(np.float32)
        on, rn, dn, infn = native.step(act)
        od, rd, dd, infd = dummy.step(act)
        assert _same(on, od, exact) and _same(rn, rd, exact) and np.array_equal(dn, dd)
        assert rn.dtype == rd.dtype == np.float32 and dn.dtype == dd.dtype
        for a, b in zip(infn, infd):
            assert set(a) == set(b), (a, b)
            for k in a:
                if isinstance(a[k], (bool, np.bool_)):
                    assert a[k] == b[k], k
                else:
                    assert _same(a[k], b[k], exact), (k, a[k], b[k])
        for a, b in zip(native.reset_infos, dummy.reset_infos):
            assert set(a) == set(b) and all(_same(a[k], b[k], exact) for k in a)
        dones_seen += int(dn.sum())
        truncs_seen += sum(i["TimeLimit.truncated"] for i in infn)
    assert dones_seen > 0 and truncs_seen > 0  # episode ends (and same-step resets) happened
    native.close()
    dummy.close()


def test_ppo_smoke_run_through_adapter():
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    venv = make_native_vec_env("Unicycle-v0", n_envs=4, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    obs = venv.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (4, 2) and np.all(np.isfinite(actions))
    venv.close()


def test_vec_monitor_and_vec_normalize_on_top():
    """VecMonitor's episode records and VecNormalize's statistics equal those over DummyVecEnv."""
    n = 3
    native, dummy = _pair("Unicycle-v0", {}, n, max_steps=15)
    mons = [VecNormalize(VecMonitor(v, info_keywords=("is_success",)), gamma=0.9) for v in (native, dummy)]
    for v in (native, dummy):
        v.seed(1)
    obs = [m.reset() for m in mons]
    assert np.array_equal(*obs)
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(40):
        act = rng.uniform(-2, 2, (n, 2)).astype(np.float32)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = (m.step(act) for m in mons)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        for a, b in zip(i1, i2):
            if "episode" in a:
                episodes += 1
                assert a["episode"]["r"] == b["episode"]["r"] and a["episode"]["l"] == b["episode"]["l"] == 15
                assert a["is_success"] == b["is_success"]
                # VecNormalize normalizes the terminal observation too
                assert np.array_equal(a["terminal_observation"], b["terminal_observation"])
    assert episodes == 2 * n
    assert np.array_equal(mons[0].obs_rms.mean, mons[1].obs_rms.mean)
    assert np.array_equal(mons[0].ret_rms.var, mons[1].ret_rms.var)


def test_attributes_methods_seed():
    venv = NativeVecEnv("Unicycle-v0", 3)
    assert venv.seed(7) == [7, 8, 9]
    venv.reset()
    single = gym.make("Unicycle-v0")
    single.reset(seed=8)
    assert np.array_equal(venv.get_attr("state", indices=1)[0], single.unwrapped.state)
    assert venv.get_attr("dt") == [0.05] * 3
    assert venv.get_attr("render_mode") == [None] * 3
    venv.set_attr("state", np.zeros(3), indices=[2])
    assert np.array_equal(venv.get_attr("state", 2)[0], np.zeros(3))
    with pytest.raises(ValueError, match="set_attr"):
        venv.set_attr("dt", 0.1, indices=[0])
    venv.set_attr("terminate_on_success", False)
    assert venv.get_attr("terminate_on_success") == [False] * 3
    errs = venv.env_method("clip_action", np.array([9.0, -9.0]), indices=[0, 1])
    assert all(np.array_equal(e, [2.0, -4.0]) for e in errs)
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * 3
    with pytest.raises(ValueError, match="action"):
        venv.step(np.full((3, 2), np.nan, dtype=np.float32))
    venv.close()


def test_reset_options_through_set_options():
    venv = NativeVecEnv("Unicycle-v0", 2)
    states = [[0.3, 0.1, 0.2], [-0.5, 0.4, 1.0]]
    venv.set_options([{"state": states[0]}, {"state": states[1]}])
    venv.reset()
    assert np.allclose(venv.get_attr("state", 0)[0], states[0]) and np.allclose(venv.get_attr("state", 1)[0], states[1])


def test_render_tiles_sub_envs():
    venv = NativeVecEnv("Unicycle-v0", 2, render_mode="rgb_array")
    venv.reset()
    imgs = venv.get_images()
    assert len(imgs) == 2 and imgs[0].shape == (512, 512, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tiled = venv.render(mode="rgb_array")
    assert tiled.ndim == 3 and tiled.shape[0] * tiled.shape[1] == 2 * 512 * 512  # SB3 tiles them


# ----- goal-conditioned envs (Dict observations, HER) -------------------------------------------
from collections import OrderedDict  # noqa: E402

from test_vector_goal import GOAL_IDS, GOAL_VARIANTS, _actions, _episode_kwargs, _exact  # noqa: E402


def _same_goal_value(a, b, exact, what):
    if isinstance(b, dict):
        assert isinstance(a, dict) and list(a) == list(b), (what, a, b)
        for k in b:
            _same_goal_value(a[k], b[k], exact, f"{what}[{k}]")
        return
    assert type(a) is type(b), (what, type(a), type(b))
    assert _same(a, b, exact), (what, a, b)


@pytest.mark.parametrize("variant", GOAL_VARIANTS, ids=GOAL_IDS)
def test_goal_adapter_transitions_equal_dummy_vec_env(variant):
    """Dict observations through the adapter: the same OrderedDict of arrays (keys in the
    space's order), rewards, dones, infos (u, TimeLimit.truncated, terminal_observation as a
    per-env dict) and reset_infos as DummyVecEnv over gym.make copies, through out-of-bounds,
    success and time-limit ends."""
    env_id, kw = variant
    kw = _episode_kwargs(env_id, kw)
    n = 4
    native, dummy = _pair(env_id, kw, n, max_steps=30)
    exact = _exact(env_id)
    native.seed(9)
    dummy.seed(9)
    on, od = native.reset(), dummy.reset()
    assert type(on) is type(od) is OrderedDict and list(on) == list(od) == list(native.observation_space.spaces)
    assert all(_same(on[k], od[k], exact) for k in od)
    assert native.reset_infos == dummy.reset_infos if exact else True
    rng = np.random.default_rng(9)
    hi = native.action_space.high
    ends = truncs = 0
    for _ in range(90):
        act = _actions(rng, n, hi)
        (on, rn, dn, infn), (od, rd, dd, infd) = native.step(act), dummy.step(act)
        assert type(on) is OrderedDict and list(on) == list(od)
        assert all(on[k].dtype == np.float32 and _same(on[k], od[k], exact) for k in od)
        assert rn.dtype == rd.dtype == np.float32 and _same(rn, rd, exact) and np.array_equal(dn, dd)
        for i, (a, b) in enumerate(zip(infn, infd)):
            assert set(a) == set(b), (a, b)
            for k in b:
                _same_goal_value(a[k], b[k], exact, f"info[{i}][{k}]")
            if dd[i]:
                assert isinstance(a["terminal_observation"], dict)
        for a, b in zip(native.reset_infos, dummy.reset_infos):
            assert set(a) == set(b) and all(_same(a[k], b[k], exact) for k in a)
        ends += int(dd.sum())
        truncs += sum(i["TimeLimit.truncated"] for i in infd)
    assert ends > truncs > 0  # terminations and time-limit ends both happened
    native.close()
    dummy.close()


def _her_transitions(venv, steps, seed):
    """(achieved_goal of s', desired_goal of s, infos, rewards) of `steps` batched steps of
    random actions, with the terminal observation standing for s' at episode ends (what SB3's
    replay buffer stores)."""
    venv.seed(seed)
    obs = venv.reset()
    rng = np.random.default_rng(seed)
    n, hi = venv.num_envs, venv.action_space.high
    ag, dg, infos, rewards = [], [], [], []
    for _ in range(steps):
        new_obs, r, d, inf = venv.step(_actions(rng, n, hi))
        for i in range(n):
            nxt = inf[i]["terminal_observation"] if d[i] else {k: v[i] for k, v in new_obs.items()}
            ag.append(nxt["achieved_goal"])
            dg.append(obs["desired_goal"][i])
            infos.append(inf[i])
            rewards.append(r[i])
        obs = new_obs
    return np.stack(ag), np.stack(dg), infos, np.array(rewards, dtype=np.float32)


@pytest.mark.parametrize("env_id", ["UnicycleGoal-v0", "CarLikeGoal-v0", "SpaceRobotGoal-v0"])
@pytest.mark.parametrize("reward_type", ["sparse", "dense"])
def test_her_compute_reward_through_adapter(env_id, reward_type):
    """HER's relabelling call, `env_method("compute_reward", achieved (B, g), desired (B, g),
    infos, indices=[0])`, through train's native chain (adapter, VecMonitor, VecUnitActions):
    on the stored goals it returns the rewards the single envs (DummyVecEnv) gave; on
    relabelled goals, with the infos (HER's copy_info_dict=True) or empty ones (its default),
    the same rewards as through DummyVecEnv."""
    from baselines.sb3 import train as T

    kw = {**_episode_kwargs(env_id, {}), "reward_type": reward_type, "max_episode_steps": 25}
    wrappers = [("baselines.sb3.wrappers.UnitActions", {})]
    native = T.make_train_env(env_id, 3, None, kw, wrappers, vec="native")
    dummy = T.make_train_env(env_id, 3, None, kw, wrappers, vec="dummy")
    assert type(native.unwrapped).__name__ == "NativeVecEnv" and type(dummy.unwrapped).__name__ == "DummyVecEnv"
    ag, dg, infos, rewards = _her_transitions(dummy, 60, seed=4)
    ag_n, dg_n, infos_n, rewards_n = _her_transitions(native, 60, seed=4)
    assert np.array_equal(ag, ag_n) and np.array_equal(dg, dg_n) and np.array_equal(rewards, rewards_n)
    assert sum("terminal_observation" in i for i in infos) >= 3
    exact = _exact(env_id)

    def her(venv, a, d, inf):
        out = venv.env_method("compute_reward", a, d, inf, indices=[0])
        assert len(out) == 1
        return out[0].astype(np.float32)  # as HerReplayBuffer does

    assert _same(her(native, ag, dg, infos_n), rewards, exact)
    relabelled = dg[np.random.default_rng(0).permutation(len(dg))]
    relabelled[::7] = ag[::7]  # some relabelled goals are achieved (sparse reward 0)
    for inf in (infos_n, [{} for _ in infos_n]):
        got, ref = her(native, ag, relabelled, inf), her(dummy, ag, relabelled, [dict(i) for i in inf])
        assert _same(got, ref, exact)
    assert np.any(her(native, ag, relabelled, infos_n) == 0.0) == (reward_type == "sparse")
    native.close()
    dummy.close()


def test_her_sac_through_adapter_equals_dummy_vec_env():
    """A few hundred steps of SAC + HerReplayBuffer on UnicycleGoal-v0 through the adapter run
    exactly as through DummyVecEnv (same seeds): the same actions, observations, rewards,
    dones and terminal observations at every step, the same replay buffer and the same final
    policy weights. The replay buffer's next observation of an ended episode is its
    terminal_observation (what HER relabels with), not the next episode's first one."""
    import torch
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)

    class Record(BaseCallback):
        def __init__(self):
            super().__init__()
            self.steps = []

        def _on_step(self):
            loc = self.locals
            self.steps.append((loc["actions"].copy(), {k: v.copy() for k, v in loc["new_obs"].items()}, loc["rewards"].copy(),
                               loc["dones"].copy(), [dict(i) for i in loc["infos"]]))
            return True

    kw = {"max_episode_steps": 30, "state_bound": 2.5}
    runs = []
    for kind in ("native", "dummy"):
        env = (NativeVecEnv("UnicycleGoal-v0", 2, **kw) if kind == "native"
               else DummyVecEnv([lambda: gym.make("UnicycleGoal-v0", **kw) for _ in range(2)]))
        model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
                    replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"), learning_starts=100,
                    batch_size=32, buffer_size=2000, policy_kwargs=dict(net_arch=[32, 32]), seed=0, device="cpu")
        rec = Record()
        model.learn(total_timesteps=300, callback=rec)
        runs.append((model, rec.steps))
    (mn, sn), (md, sd) = runs
    assert mn.num_timesteps == md.num_timesteps == 300 and len(sn) == len(sd) == 150
    ended = 0
    for t, ((an, on, rn, dn, inn), (ad, od, rd, dd, ind)) in enumerate(zip(sn, sd)):
        assert np.array_equal(an, ad) and np.array_equal(rn, rd) and np.array_equal(dn, dd), t
        assert all(np.array_equal(on[k], od[k]) for k in od), t
        for i in np.flatnonzero(dn):
            ended += 1
            term_n, term_d = inn[i]["terminal_observation"], ind[i]["terminal_observation"]
            assert all(np.array_equal(term_n[k], term_d[k]) for k in term_d)
            # the buffer's s' of that transition is the terminal observation
            buf = mn.replay_buffer
            for k in term_d:
                assert np.array_equal(buf.next_observations[k][t, i], term_n[k]), (t, k)
            assert not np.array_equal(term_n["desired_goal"], on["desired_goal"][i])  # a new goal after the reset
    assert ended >= 4
    for k in md.replay_buffer.observations:
        assert np.array_equal(mn.replay_buffer.observations[k], md.replay_buffer.observations[k])
        assert np.array_equal(mn.replay_buffer.next_observations[k], md.replay_buffer.next_observations[k])
    assert np.array_equal(mn.replay_buffer.rewards, md.replay_buffer.rewards)
    for pn, pd in zip(mn.policy.parameters(), md.policy.parameters()):
        assert torch.equal(pn, pd)


def test_goal_adapter_under_vec_monitor_and_vec_normalize():
    """VecMonitor's episodes and VecNormalize's per-key statistics of Dict observations (the
    terminal observation normalized too) equal those over DummyVecEnv."""
    n = 3
    native, dummy = _pair("UnicycleGoal-v0", {"state_bound": 2.5}, n, max_steps=15)
    mons = [VecNormalize(VecMonitor(v, info_keywords=("is_success",)), gamma=0.9) for v in (native, dummy)]
    for v in (native, dummy):
        v.seed(2)
    o1, o2 = (m.reset() for m in mons)
    assert list(o1) == list(o2) and all(np.array_equal(o1[k], o2[k]) for k in o2)
    rng = np.random.default_rng(2)
    episodes = 0
    for _ in range(40):
        act = _actions(rng, n, native.action_space.high)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = (m.step(act) for m in mons)
        assert all(np.array_equal(o1[k], o2[k]) for k in o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        for a, b in zip(i1, i2):
            if "episode" in a:
                episodes += 1
                assert a["episode"]["r"] == b["episode"]["r"] and a["episode"]["l"] == b["episode"]["l"]
                assert all(np.array_equal(a["terminal_observation"][k], b["terminal_observation"][k]) for k in o2)
    assert episodes >= n
    for k in o2:
        assert np.array_equal(mons[0].obs_rms[k].mean, mons[1].obs_rms[k].mean)
    assert np.array_equal(mons[0].ret_rms.var, mons[1].ret_rms.var)
