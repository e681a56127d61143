"""The verified model zoo: hashes checked before loading, learned agents via make_agent."""

from __future__ import annotations

import hashlib
import json
import math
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


@pytest.mark.slow
@pytest.mark.parametrize("entry", ENTRIES, ids=[f"{e.env_id}/{e.name}" for e in ENTRIES])
def test_zoo_model_remeasured_on_its_fixed_set(entry):
    """Every model the manifest lists, re-run on its whole fixed evaluation set (deterministic
    and stochastic, through the verified loader), ends every episode as its `eval.json`
    records: success flags and lengths equal, final errors and returns to 1e-4; a
    mismatch names the episodes. So the README's success rates are measured, not read."""
    ev = json.loads((zoo.ZOO_DIR / entry.dir / "eval.json").read_text())
    for key in zoo.PER_EPISODE:  # the record has the per-episode outcomes to compare with
        assert len(ev[key]) == ev["n_episodes"], (entry.dir, key)
    assert ev["success_rate"] == sum(ev["success"]) / ev["n_episodes"]
    measured = zoo.evaluate_entry(entry, n_episodes=ev["n_episodes"])
    diffs = zoo.compare_evaluations(ev, measured)
    assert not diffs, f"{entry.dir}: {len(diffs)} differences from eval.json:\n" + "\n".join(diffs[:40])


def test_compare_evaluations_names_the_episodes():
    rec = {"success_rate": 0.5, "success": [True, False], "final_error": [0.01, 0.3], "length": [50, 400],
           "return": [-1.0, -9.0], "stochastic": None}
    assert zoo.compare_evaluations(rec, json.loads(json.dumps(rec))) == []
    mea = rec | {"success_rate": 1.0, "success": [True, True], "final_error": [0.01, 0.04], "length": [50, 380]}
    diffs = zoo.compare_evaluations(rec, mea)
    assert any("success rate 1.0 measured, 0.5 recorded" in d for d in diffs)
    for key in ("success", "final_error", "length"):
        assert any(d.startswith(f"deterministic: episode 1 (seed 1000001): {key} ") for d in diffs), (key, diffs)
    assert not any("episode 0" in d or "return" in d for d in diffs)
    assert zoo.compare_evaluations(rec | {"length": None}, rec) == ["deterministic: per-episode 'length' not recorded"]


def test_stochastic_zoo_agent_is_seeded_and_remeasured():
    """The seeded stochastic PPO: two agents draw the same actions, different from the mean;
    re-measured here on the whole fixed set (cheap: episodes end on success), it meets the
    >= 95 % target and ends each episode as recorded."""
    e = next(x for x in ENTRIES if x.env_id == "Unicycle-v0" and x.name == "ppo")
    env = gym.make("Unicycle-v0")
    a1, a2 = make_agent("ppo-stochastic", env), make_agent("ppo-stochastic", env)
    obs = np.stack([env.reset(seed=s)[0] for s in range(4)])
    u1, u2 = a1.predict(obs)[0], a2.predict(obs)[0]  # deterministic=True is overridden
    assert np.array_equal(u1, u2) and not np.allclose(u1, make_agent("ppo", env).predict(obs)[0])
    from baselines.sb3.train import evaluate_fixed_set

    rec = json.loads((zoo.ZOO_DIR / e.dir / "eval.json").read_text())["stochastic"]
    a1.reset()
    st = evaluate_fixed_set(lambda o: a1.predict(o)[0], e.env_id, e.env_kwargs, len(rec["success"]))
    assert st["success_rate"] >= 0.95, st["success_rate"]
    diffs = zoo.compare_evaluations(rec | {"stochastic": None}, st | {"stochastic": None})
    assert not diffs, diffs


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
    """The >= 95 % deterministic target: the zoo's Unicycle-v0 SAC, run through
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

    from baselines.agents import agents_for, constants_of

    names = lambda **kw: {a.name for a in agents_for(constants_of(gym.make("CarLike-v0", **kw)))}  # noqa: E731
    assert "sac" in names()
    assert "sac" not in names(drive="front")


def test_listed_but_missing_file_is_refused(zoo_copy):
    """A file the manifest lists but the zoo lacks: refused by name before loading, and
    reported by verify_all."""
    e = next(x for x in ENTRIES if x.env_id == "Unicycle-v0" and x.algo == "ppo")
    (zoo_copy / e.dir / "model.zip").unlink()
    with pytest.raises(zoo.ZooIntegrityError, match=rf"zoo file {e.dir}/model.zip is listed in the manifest but missing"):
        zoo.load_agent(e, zoo_dir=zoo_copy)
    assert f"zoo file {e.dir}/model.zip is listed in the manifest but missing" in zoo.verify_all(zoo_copy)
    c = zoo_copy / e.dir / "config.yml"
    c.unlink()  # the config is checked as well
    shutil.copy(zoo.ZOO_DIR / e.dir / "model.zip", zoo_copy / e.dir / "model.zip")
    with pytest.raises(zoo.ZooIntegrityError, match="config.yml is listed in the manifest but missing"):
        zoo.load_agent(e, zoo_dir=zoo_copy)


def test_every_zoo_model_is_an_agent():
    """Models the per-algorithm agents do not pick (another recipe of the same algorithm) are
    agents under their own names, each loading its own files, so the leaderboard ranks every
    zoo model."""
    from baselines.agents import agents_for, constants_of

    named = zoo.named_models()
    assert {e.name for e in named} >= {"sac-hold", "sac-native16"}
    assert not any(e.name in (e.algo, f"{e.algo}-clock") for e in named)
    for e in named:
        env = gym.make(e.env_id, **{k: v for k, v in e.env_kwargs.items() if k == "clock"})
        assert e.name in {a.name for a in agents_for(constants_of(env))}
        agent = make_agent(e.name, env)
        assert agent.name == e.name and agent.kind == "learned"
        first = [env.reset(seed=s)[0] for s in range(3)]
        # a batch: stacked arrays, or for a goal env's Dict observation stacked per key
        obs = {k: np.stack([o[k] for o in first]) for k in first[0]} if isinstance(first[0], dict) else np.stack(first)
        own = zoo.load_agent(e, constants_of(env))
        assert np.array_equal(agent.predict(obs)[0], own.predict(obs)[0])


def test_learned_agent_version_follows_its_model_files():
    """The leaderboard's cell cache keys on the agent's version: a learned agent's includes the
    SHA-256 of the files it was loaded from, so a retrained model under the same name
    invalidates its cells."""
    from baselines.leaderboard.runner import agent_version

    a, b = (next(e for e in ENTRIES if e.env_id == "Unicycle-v0" and e.name == n) for n in ("sac", "sac-hold"))
    fa, fa2, fb = zoo.load_agent(a).fingerprint(), zoo.load_agent(a).fingerprint(), zoo.load_agent(b).fingerprint()
    assert fa == fa2 and fa != fb
    h = hashlib.sha256()
    for name in ("model.zip", "config.yml"):
        h.update(name.encode())
        h.update((zoo.ZOO_DIR / a.dir / name).read_bytes())
    assert fa == h.hexdigest()  # computed here from the files, independently of the loader
    assert agent_version(zoo.load_agent(a)) != agent_version(zoo.load_agent(b))
