"""The verified model zoo: hashes checked before loading, learned agents via make_agent."""

from __future__ import annotations

import hashlib
import math
import json
import shutil

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

import nonholonomic_envs  # noqa: E402,F401
from baselines.agents import make_agent  # noqa: E402
from baselines.sb3 import zoo  # noqa: E402

ENTRIES = zoo.entries()
MANIFEST = json.loads((zoo.ZOO_DIR / "MANIFEST.json").read_text())


def test_manifest_hashes_match_files():
    for rel, digest in MANIFEST["files"].items():
        # hashed here with hashlib directly, not with the module's helper
        assert hashlib.sha256((zoo.ZOO_DIR / rel).read_bytes()).hexdigest() == digest, rel
    assert zoo.verify_all() == []


def test_zoo_is_small_and_complete():
    total = sum((zoo.ZOO_DIR / rel).stat().st_size for rel in MANIFEST["files"])
    assert total < 20 * 2**20
    ids = {(e.env_id, e.algo) for e in ENTRIES}
    assert ("Unicycle-v0", "ppo") in ids
    for e in ENTRIES:
        for f in ("model.zip", "config.yml", "summary.json", "eval.json"):
            assert f"{e.dir}/{f}" in MANIFEST["files"], (e.dir, f)
        s = json.loads((zoo.ZOO_DIR / e.dir / "summary.json").read_text())
        assert s["command"] and s["timesteps"] > 0 and s["wall_time_s"] > 0 and "seed" in s


@pytest.fixture
def zoo_copy(tmp_path):
    d = tmp_path / "zoo"
    shutil.copytree(zoo.ZOO_DIR, d)
    return d


def test_tampered_model_is_refused_before_loading(zoo_copy, monkeypatch):
    e = next(x for x in ENTRIES if x.env_id == "Unicycle-v0" and x.algo == "ppo")
    p = zoo_copy / e.dir / "model.zip"
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0xFF
    p.write_bytes(bytes(data))
    import stable_baselines3

    def boom(*a, **k):
        raise AssertionError("an unverified file was loaded")

    monkeypatch.setattr(stable_baselines3.PPO, "load", boom)
    with pytest.raises(zoo.ZooIntegrityError, match=rf"{e.dir}/model.zip: its SHA-256 [0-9a-f]{{64}} does not match the manifest"):
        zoo.load_agent(e, zoo_dir=zoo_copy)
    assert any("model.zip" in msg for msg in zoo.verify_all(zoo_copy))


def test_tampered_config_and_unlisted_files_are_refused(zoo_copy):
    e = next(x for x in ENTRIES if x.env_id == "Unicycle-v0" and x.algo == "ppo")
    cfg = zoo_copy / e.dir / "config.yml"
    cfg.write_text(cfg.read_text() + "\n# edited\n")
    with pytest.raises(zoo.ZooIntegrityError, match="config.yml.*does not match the manifest"):
        zoo.load_agent(e, zoo_dir=zoo_copy)
    shutil.copy(zoo.ZOO_DIR / e.dir / "config.yml", cfg)  # restore
    zoo.load_agent(e, zoo_dir=zoo_copy)  # loads again
    (zoo_copy / e.dir / "vecnormalize.pkl").write_bytes(b"not listed")
    with pytest.raises(zoo.ZooIntegrityError, match="vecnormalize.pkl is not listed"):
        zoo.load_agent(e, zoo_dir=zoo_copy)


@pytest.mark.parametrize("entry", ENTRIES, ids=[f"{e.env_id}/{e.name}" for e in ENTRIES])
def test_make_agent_loads_zoo_model_and_predicts(entry):
    env = gym.make(entry.env_id, **entry.env_kwargs)
    agent = make_agent(entry.algo, env)
    assert agent.kind == "learned"
    obs = [env.reset(seed=s)[0] for s in range(6)]
    batch = {k: np.stack([o[k] for o in obs]) for k in obs[0]} if isinstance(obs[0], dict) else np.stack(obs)
    u, _ = agent.predict(batch, episode_start=np.ones(6, dtype=bool))
    m = env.action_space.shape[0]
    assert u.shape == (6, m) and u.dtype == np.float32
    assert np.all(np.abs(u) <= env.unwrapped.u_max + 1e-6)
    u0, _ = agent.predict(obs[0])
    assert u0.shape == (m,) and np.allclose(u0, u[0], atol=1e-6)


@pytest.mark.parametrize("entry", ENTRIES, ids=[f"{e.env_id}/{e.name}" for e in ENTRIES])
def test_zoo_agent_reproduces_recorded_evaluation(entry):
    """The first episodes of the fixed set, replayed through make_agent, end as recorded."""
    from baselines.sb3.train import evaluate_fixed_set

    ev = json.loads((zoo.ZOO_DIR / entry.dir / "eval.json").read_text())
    # this entry's own files (make_agent picks one model per algo and variant: the best recorded)
    agent = zoo.load_agent(entry)
    k = 10
    res = evaluate_fixed_set(lambda o: agent.predict(o)[0], entry.env_id, entry.env_kwargs, n_episodes=k)
    assert res["success"] == ev["success"][:k]
    assert np.allclose(res["final_error"], ev["final_error"][:k], rtol=1e-4, atol=1e-6)


def test_stochastic_zoo_agent_is_seeded_and_matches_record():
    from baselines.sb3.train import evaluate_fixed_set

    e = next(x for x in ENTRIES if x.env_id == "Unicycle-v0" and x.name == "ppo")
    env = gym.make("Unicycle-v0")
    a1, a2 = make_agent("ppo-stochastic", env), make_agent("ppo-stochastic", env)
    obs = np.stack([env.reset(seed=s)[0] for s in range(4)])
    u1, u2 = a1.predict(obs)[0], a2.predict(obs)[0]  # deterministic=True is overridden
    assert np.array_equal(u1, u2) and not np.allclose(u1, make_agent("ppo", env).predict(obs)[0])
    ev = json.loads((zoo.ZOO_DIR / e.dir / "eval.json").read_text())
    assert ev["stochastic"]["success_rate"] >= 0.95  # the recorded >= 95 % target (stochastic policy)


def test_variant_selection_and_refusal():
    c_env = gym.make("Unicycle-v0", dt=0.1)
    with pytest.raises(ValueError, match="does not apply"):
        make_agent("ppo", c_env)  # no zoo model for dt = 0.1
    clock = [e for e in ENTRIES if e.env_id == "Unicycle-v0" and e.env_kwargs.get("clock")]
    if clock:
        env = gym.make("Unicycle-v0", clock=True)
        agent = make_agent(clock[0].algo, env)
        assert agent.model.observation_space.shape == env.observation_space.shape


def test_deterministic_unicycle_target_replays():
    """The >= 95 % deterministic target of issue 7: the zoo's Unicycle-v0 SAC, run through
    make_agent on the first 20 fixed episodes, ends each one inside the tolerance, judged
    from the unicycle's state (not the env's success flag)."""
    env = gym.make("Unicycle-v0")
    agent = make_agent("sac", env)
    for k in range(20):
        obs, _ = env.reset(seed=1_000_000 + k)
        for _ in range(400):
            obs, _, term, trunc, _ = env.step(agent.predict(obs)[0])
            if term or trunc:
                break
        x, y, th = env.unwrapped.state
        assert math.hypot(x, y) < 0.05 and abs(math.remainder(th, 2 * math.pi)) < 0.1, (k, env.unwrapped.state)


def test_best_recorded_model_is_chosen(zoo_copy):
    from baselines.agents import constants_of

    src = zoo_copy / "Unicycle-v0" / "ppo"
    shutil.copytree(src, zoo_copy / "Unicycle-v0" / "ppo-b")
    models = json.loads((zoo_copy / "MANIFEST.json").read_text())["models"]
    models.append({"env_id": "Unicycle-v0", "name": "ppo-b", "algo": "ppo", "dir": "Unicycle-v0/ppo-b", "env_kwargs": {}})
    c = constants_of(gym.make("Unicycle-v0"))
    for rate, expect in ((1.0, "ppo-b"), (0.0, "ppo")):
        ev = json.loads((src / "eval.json").read_text()) | {"success_rate": rate}
        (zoo_copy / "Unicycle-v0" / "ppo-b" / "eval.json").write_text(json.dumps(ev))
        zoo.write_manifest(zoo_copy, models)
        assert zoo.find_entry("ppo", c, zoo_copy).name == expect


def test_zoo_model_is_not_offered_for_another_system_option():
    """The rear-drive CarLike-v0 `sac` has the same dimensions as a front-drive car, but it was
    not trained on it: the variant match compares the system options too."""
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401
    from baselines.agents import agents_for, constants_of

    names = lambda **kw: {a.name for a in agents_for(constants_of(gym.make("CarLike-v0", **kw)))}  # noqa: E731
    assert "sac" in names()
    assert "sac" not in names(drive="front")
