"""The SB3 VecEnv adapter of the native vector env, against SB3's own DummyVecEnv."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize  # noqa: E402

from baselines.sb3.vec_adapter import NativeVecEnv, make_native_vec_env  # noqa: E402
from conftest import registered_variants, variant_id  # noqa: E402
from test_vector import NATIVE_VARIANTS, NATIVE_IDS, _exact_twins, _flat, _small_arena  # noqa: E402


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
    exact = _exact_twins(native.venv.env)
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
