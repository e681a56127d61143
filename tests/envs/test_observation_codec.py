"""The observation's angle codec (`nonholonomic_envs.envs.observation`) is one codec: the envs
encode with it, the goal-conditioned mode and the classical agents decode with it, and
decoding an encoding gives the wrapped input on every registered env's angle mask."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import registered_variants, variant_id

from nonholonomic_envs.envs import observation
from nonholonomic_envs.envs.observation import decode_angles, encode_angles, encoded_dim

VARIANTS = registered_variants()


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _mask(env_id, kw):
    env = gym.make(env_id, **kw)
    try:
        return tuple(bool(a) for a in env.unwrapped.system.angle_mask)
    finally:
        env.close()


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_decode_of_encode_is_the_wrapped_input(variant):
    mask = _mask(*variant)
    rng = np.random.default_rng(len(mask))
    e = rng.uniform(-20.0, 20.0, size=(64, len(mask)))
    e[0] = 0.0
    e[1, list(mask)] = np.pi  # the wrap point itself
    enc = encode_angles(e, mask)
    assert enc.shape == (64, encoded_dim(mask)) and encoded_dim(mask) == len(mask) + sum(mask)
    dec = decode_angles(enc, mask)
    expected = np.where(np.array(mask), _wrap(e), e)
    # atan2 returns pi where wrap returns -pi: compare the angles through their difference
    diff = np.where(np.array(mask), _wrap(dec - expected), dec - expected)
    assert np.max(np.abs(diff)) < 1e-12
    assert np.array_equal(dec[:, ~np.array(mask)], e[:, ~np.array(mask)])  # lengths pass through exactly
    assert np.all(dec[:, list(mask)] >= -np.pi) and np.all(dec[:, list(mask)] <= np.pi)
    # unbatched and higher-rank batches
    assert np.allclose(decode_angles(encode_angles(e[2], mask), mask), dec[2])
    assert np.allclose(decode_angles(encode_angles(e.reshape(8, 8, -1), mask), mask), dec.reshape(8, 8, -1))


def test_trailing_entries_are_ignored_only_when_asked():
    mask = (False, False, True)
    e = np.array([[0.5, -1.0, 2.0]])
    enc = np.concatenate([encode_angles(e, mask), [[7.0, 8.0]]], axis=-1)  # e.g. clock features
    assert np.allclose(decode_angles(enc, mask, trailing=True), e)
    with pytest.raises(ValueError, match="4 entries"):
        decode_angles(enc, mask)
    with pytest.raises(ValueError, match="4 entries"):
        decode_angles(enc[:, :3], mask, trailing=True)


def test_one_codec_behind_every_name():
    from nonholonomic_envs import envs
    from nonholonomic_envs.envs import goal, tasks

    assert tasks.encode_angles is goal.encode_angles is envs.encode_angles is observation.encode_angles
    assert tasks.encoded_dim is goal.encoded_dim is envs.encoded_dim is observation.encoded_dim
    assert goal.decode_angles is envs.decode_angles is observation.decode_angles


@pytest.mark.parametrize("env_id", ["Unicycle-v0", "CarLike-v0", "NTrailer-v0", "ChainedForm-v0", "SpaceRobot-v0", "PPR-v0"])
def test_the_env_observation_starts_with_the_encoded_error(env_id):
    """What the classical agents decode: the observation's leading entries are the encoded
    goal-frame error system.relative(q, goal)."""
    env = gym.make(env_id)
    try:
        obs, _ = env.reset(seed=1)
        u = env.unwrapped
        mask = u.system.angle_mask
        e = decode_angles(np.asarray(obs, dtype=float)[None], mask, trailing=True)[0]
        ref = u.system.relative(u.q, u.goal)
        diff = np.where(np.array(mask), _wrap(e - ref), e - ref)
        assert np.max(np.abs(diff)) < 1e-5  # float32 observations
    finally:
        env.close()


def test_the_classical_decoders_use_the_codec(monkeypatch):
    """baselines.classical has no decoder of its own: replacing the shared one changes theirs."""
    pytest.importorskip("baselines")
    from baselines.classical import base, car, trailer

    calls = []

    def spy(g, mask, **kw):
        calls.append(len(mask))
        return observation.decode_angles(g, mask, **kw)

    for mod in (base, car, trailer):
        monkeypatch.setattr(mod, "decode_angles", spy, raising=False)
    env = gym.make("NTrailer-v0", n_trailers=1)
    obs, _ = env.reset(seed=0)
    mask = env.unwrapped.system.angle_mask
    q = trailer.trailer_decode(np.asarray(obs)[None], mask)
    env.close()
    assert q.shape == (1, 5) and calls == [len(mask), 2]  # the error, then the shape angles (phi, theta_1 - theta_0)
    calls.clear()
    env = gym.make("CarLike-v0")
    obs, _ = env.reset(seed=0)
    assert car.car_decode(np.asarray(obs)[None], env.unwrapped.system.angle_mask).shape == (1, 5)
    env.close()
    assert calls == [4, 1]
