"""Expert datasets (Minari) and the policies learned from them (baselines/datasets/)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import nonholonomic_envs  # noqa: F401

minari = pytest.importorskip("minari")

from baselines.agents import agents_for, constants_of, make_agent  # noqa: E402
from baselines.datasets import collect as C  # noqa: E402
from baselines.datasets import offline as O  # noqa: E402
from baselines.datasets.shipped import DATA_DIR, SHIPPED, regenerate  # noqa: E402
from baselines.leaderboard.runner import rollout  # noqa: E402
from baselines.leaderboard.suites import load_config, make_env, resolve  # noqa: E402

FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


def _episodes_equal(a, b) -> None:
    for e1, e2 in zip(a.iterate_episodes(), b.iterate_episodes(), strict=True):
        for k in FIELDS:
            x, y = getattr(e1, k), getattr(e2, k)
            assert data_equivalence(x, y, exact=True), (e1.id, k)


@pytest.fixture(scope="module")
def polar_suite(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    rec = C.record("Unicycle-v0", "polar", 3, suite="nominal")
    return rec, C.write_dataset(rec, root=root), root


def test_round_trip_equals_the_leaderboards_rollouts(polar_suite):
    """Recorded, written, loaded with minari: every episode is the leaderboard's rollout of
    the same agent on the same suite (actions; observations re-formed from its states)."""
    rec, _, root = polar_suite
    ds = C.load("nonholonomic/Unicycle-v0/polar-v0", root=root)
    spec = resolve(load_config(), "Unicycle-v0", "nominal", episodes=3)
    env = make_env("Unicycle-v0", spec.env_kwargs)
    ro = rollout(env, make_agent("polar", env), spec)
    assert ds.total_episodes == spec.episodes == 5  # two named cases + 3 random starts
    for i, ep in enumerate(ds.iterate_episodes()):
        T = len(ep.actions)
        assert T == spec.horizon and ro.alive[i].all()
        np.testing.assert_array_equal(ep.actions, ro.u[i].astype(np.float32))
        obs = np.stack([env.observe(ro.q[i, k][None], spec.goals[i][None], ro.t[k])[0] for k in range(T + 1)])
        np.testing.assert_array_equal(ep.observations, obs.astype(np.float32))
        assert not ep.terminations.any() and ep.truncations[-1] and not ep.truncations[:-1].any()


@pytest.mark.parametrize("agent, mode", [("polar", "suite"), ("hybrid", "distribution"), ("canudas", "distribution")])
def test_batched_recording_equals_minari_data_collector(tmp_path, agent, mode):
    """The batched recorder and minari.DataCollector over gym.make (one episode at a time)
    write the same episodes, bit for bit (episodes ending on success included)."""
    pytest.importorskip("jax")  # minari.DataCollector needs minari[create]
    kw = {"suite": "nominal"} if mode == "suite" else {"seed": 7}
    rec = C.record("Unicycle-v0", agent, 3, **kw)
    batched = C.write_dataset(rec, root=tmp_path / "a")
    coll, plan, returns = C.record_with_collector("Unicycle-v0", agent, 3, **kw)
    ref = C.write_collected(coll, plan, returns, "Unicycle-v0", agent, root=tmp_path / "b")
    _episodes_equal(batched, ref)
    if mode == "distribution":
        assert any(ep.terminations[-1] for ep in batched.iterate_episodes())  # ends on success
    # the rewards are equal bitwise (above); their sums differ by the summation order only
    np.testing.assert_allclose(returns, rec.returns, rtol=1e-13)


def test_metadata(polar_suite):
    rec, ds, _ = polar_suite
    meta = ds.storage.metadata
    assert meta["dataset_id"] == "nonholonomic/Unicycle-v0/polar-v0"
    assert meta["algorithm_name"] == "polar"
    assert "nonholonomic-envs" in meta["code_permalink"]
    assert any(r.startswith("gymnasium==") for r in meta["requirements"])
    assert "Aicardi" in meta["description"] and "nominal" in meta["description"]
    assert ds.spec.env_spec.id == "Unicycle-v0" and ds.spec.env_spec.kwargs["terminate_on_success"] is False
    # reference scores, recomputed by hand through gym.make: zero input, and the episodes' returns
    spec = resolve(load_config(), "Unicycle-v0", "nominal", episodes=3)
    zero = []
    for q0, g in zip(spec.starts, spec.goals):
        env = gym.make("Unicycle-v0", **{**spec.env_kwargs, "terminate_on_success": False})
        env.reset(options={"state": q0, "goal": g})
        zero.append(sum(env.step(np.zeros(2, dtype=np.float32))[1] for _ in range(spec.horizon)))
    assert meta["ref_min_score"] == pytest.approx(np.mean(zero), rel=1e-12)
    assert meta["ref_max_score"] == pytest.approx(np.mean([ep.rewards.sum() for ep in ds.iterate_episodes()]), rel=1e-12)
    assert meta["ref_min_score"] < meta["ref_max_score"]


def test_bad_requests_are_refused():
    with pytest.raises(ValueError, match="perturbs the episodes"):
        C.plan_episodes("Unicycle-v0", 2, "obs_noise", 0, None)
    with pytest.raises(ValueError, match="episodes must be an integer"):
        C.plan_episodes("Unicycle-v0", 0, None, 0, None)
    with pytest.raises(ValueError, match="seed must be"):
        C.plan_episodes("Unicycle-v0", 2, None, -1, None)
    with pytest.raises(ValueError, match="env_kwargs cannot be combined"):
        C.plan_episodes("Unicycle-v0", 2, "nominal", 0, {"dt": 0.1})
    with pytest.raises(ValueError, match="unknown agent"):
        C.record("Unicycle-v0", "nope", 2)


def _copy(polar_suite, tmp_path) -> Path:
    _, _, root = polar_suite
    dst = tmp_path / "copy"
    shutil.copytree(root, dst)
    return dst


def test_truncated_dataset_file_is_named_in_the_error(polar_suite, tmp_path):
    root = _copy(polar_suite, tmp_path)
    h5 = root / "nonholonomic/Unicycle-v0/polar-v0/data/main_data.hdf5"
    h5.write_bytes(h5.read_bytes()[: h5.stat().st_size // 3])
    with pytest.raises(C.DatasetError, match="nonholonomic/Unicycle-v0/polar-v0.*(corrupt|truncated)"):
        C.load("nonholonomic/Unicycle-v0/polar-v0", root=root)


def test_mismatched_env_spec_is_named_in_the_error(polar_suite, tmp_path):
    root = _copy(polar_suite, tmp_path)
    meta_file = root / "nonholonomic/Unicycle-v0/polar-v0/data/metadata.json"
    meta = json.loads(meta_file.read_text())
    meta["env_spec"] = meta["env_spec"].replace('"Unicycle-v0"', '"RollingDisk-v0"').replace(
        "nonholonomic_envs.envs.unicycle:UnicycleEnv", "nonholonomic_envs.envs.rolling_disk:RollingDiskEnv")
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(C.DatasetError, match="nonholonomic/Unicycle-v0/polar-v0.*RollingDisk-v0"):
        C.load("nonholonomic/Unicycle-v0/polar-v0", root=root)
    with pytest.raises(C.DatasetError, match="nonholonomic/Unicycle-v0/nothing-v0.*not found"):
        C.load("nonholonomic/Unicycle-v0/nothing-v0", root=root)


def test_cli_writes_a_loadable_dataset(tmp_path):
    out = subprocess.run([sys.executable, "-m", "baselines.cli", "dataset", "Unicycle-v0", "--agent", "rtr",
                          "--episodes", "2", "--seed", "3", "--out", str(tmp_path), "--no-progress"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "nonholonomic/Unicycle-v0/rtr-v0: 2 episodes" in out.stdout
    ds = C.load("nonholonomic/Unicycle-v0/rtr-v0", root=tmp_path)
    assert C.episode_seeds(ds) == [3, 4]
    bad = subprocess.run([sys.executable, "-m", "baselines.cli", "dataset", "Unicycle-v0", "--agent", "rtr"],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "--episodes is required" in bad.stderr


# ----- shipped datasets ------------------------------------------------------------------------------
def _shipped(i: int):
    item = SHIPPED[i]
    return item, C.load(item.dataset_id, root=DATA_DIR)


def test_shipped_datasets_load_with_their_metadata():
    for i, item in enumerate(SHIPPED):
        _, ds = _shipped(i)
        assert ds.total_episodes == item.episodes
        assert C.episode_seeds(ds) == list(range(item.seed, item.seed + item.episodes))
        assert ds.storage.metadata["ref_min_score"] < ds.storage.metadata["ref_max_score"]


@pytest.mark.parametrize("i", [0, *(pytest.param(i, marks=pytest.mark.slow) for i in range(1, len(SHIPPED)))])
def test_regenerated_dataset_equals_the_shipped_one(tmp_path, i):
    item, shipped = _shipped(i)
    fresh = regenerate(item, tmp_path)
    _episodes_equal(fresh, shipped)
    assert C.content_digest(fresh) == C.content_digest(shipped)


# ----- learned from the datasets ------------------------------------------------------------------------
def test_bc_smoke(polar_suite):
    _, ds, _ = polar_suite
    net, rec = O.train_bc(ds, steps=300, batch_size=256, seed=0)
    first, last = rec["loss_curve"][0][1], rec["final_mse_unit_actions"]
    assert last < 0.5 * first
    env = gym.make("Unicycle-v0")
    agent = O.OfflineAgent(constants_of(env), net, np.asarray(rec["obs_mean"]), np.asarray(rec["obs_std"]))
    obs = np.stack([env.reset(seed=s)[0] for s in range(8)])
    u, _ = agent.predict(obs)
    assert u.shape == (8, 2) and np.all(np.isfinite(u)) and np.all(np.abs(u) <= env.unwrapped.u_max + 1e-6)


def test_td3bc_smoke(polar_suite):
    _, ds, _ = polar_suite
    net, rec = O.train_td3bc(ds, steps=40, batch_size=64, seed=0)
    assert len(rec["critic_loss_curve"]) >= 2 and all(np.isfinite(v) for _, v in rec["critic_loss_curve"])
    x = np.asarray(ds.sample_episodes(1)[0].observations[:5], dtype=np.float32)
    import torch

    with torch.no_grad():
        a = net(torch.as_tensor((x - np.asarray(rec["obs_mean"], dtype=np.float32)) / np.asarray(rec["obs_std"], dtype=np.float32)))
    assert torch.all(a.abs() <= 1.0)


def test_training_leaves_the_multiprocessing_start_method_alone():
    """torchrl sets multiprocessing's start method to 'spawn' on import; TD3+BC's import of it
    restores the caller's (a fresh process: none set, fork on Linux), so later fork-based
    workers (AsyncVectorEnv) still see this process's registered envs."""
    import subprocess
    import sys

    code = ("import multiprocessing as mp, sys\n"
            "from baselines.datasets import offline as O\n"
            "O._import_torchrl()\n"
            "assert 'torchrl' in sys.modules\n"
            "print(mp.get_start_method(allow_none=True))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().splitlines()[-1] == "None"


def test_shipped_offline_models_are_verified_agents():
    from baselines.sb3.zoo import verify_all

    assert verify_all(O.MODELS_DIR) == []
    names = {e.name for e in O._entries()}
    assert {"bc-polar", "bc-hybrid", "td3bc-polar"} <= names
    plain, clock = gym.make("Unicycle-v0"), gym.make("Unicycle-v0", clock=True)
    on_plain = {a.name for a in agents_for(constants_of(plain))}
    on_clock = {a.name for a in agents_for(constants_of(clock))}
    assert {"bc-polar", "td3bc-polar"} <= on_plain and "bc-hybrid" not in on_plain
    assert "bc-hybrid" in on_clock and "bc-polar" not in on_clock
    agent = make_agent("bc-polar", plain)
    assert agent.kind == "learned" and agent.fingerprint()
    obs = plain.reset(seed=0)[0]
    u, _ = agent.predict(obs)
    assert u.shape == (2,) and np.all(np.isfinite(u))


OFFLINE_ENTRIES = O._entries()


@pytest.mark.slow
@pytest.mark.parametrize("entry", OFFLINE_ENTRIES, ids=[f"{e.env_id}/{e.name}" for e in OFFLINE_ENTRIES])
def test_offline_model_remeasured_on_its_fixed_set(entry):
    """Every shipped clone and offline policy, loaded through the verified loader and re-run on
    its fixed evaluation set (with its recorded episode length), ends every episode as its
    policy.json records: success flags (and lengths, where recorded) equal, final errors to 1e-4. So the
    success rates of the zoo README's imitation table are measured, not read."""
    from baselines.sb3.train import evaluate_fixed_set

    meta = json.loads((O.MODELS_DIR / entry.dir / "policy.json").read_text())
    rec = meta["eval"]
    env = gym.make(entry.env_id, **entry.env_kwargs)
    agent = O.load_model(O.MODELS_DIR / entry.dir, constants_of(env), entry.name)
    extra = {"max_episode_steps": meta["eval_horizon"]} if meta.get("eval_horizon") else {}
    ev = evaluate_fixed_set(lambda o: agent.predict(o)[0], entry.env_id, dict(entry.env_kwargs), rec["n_episodes"], **extra)
    assert ev["success"] == rec["success"], entry.dir
    if "length" in rec:  # (the first offline models' records have no lengths)
        assert ev["length"] == rec["length"], entry.dir
    np.testing.assert_allclose(ev["final_error"], rec["final_error"], rtol=1e-4, atol=1e-9, err_msg=entry.dir)
    assert ev["success_rate"] == rec["success_rate"]


def test_a_tampered_offline_model_is_refused(tmp_path):
    from baselines.sb3.zoo import ZooIntegrityError

    models = tmp_path / "models"
    shutil.copytree(O.MODELS_DIR, models)
    pt = models / "Unicycle-v0/bc-polar/policy.pt"
    pt.write_bytes(pt.read_bytes() + b"\0")
    env = gym.make("Unicycle-v0")
    with pytest.raises(ZooIntegrityError, match="bc-polar/policy.pt"):
        O.load_model(models / "Unicycle-v0/bc-polar", constants_of(env), "bc-polar", models)


@pytest.mark.parametrize("suite", ["nominal", "obs_noise", "input_disturbance", "start_perturbed"])
def test_brockett_study_at_the_horizon_is_the_leaderboards_cell(suite):
    """The study runs 2T; its metrics at T equal the leaderboard's own cell (same draws)."""
    from baselines.agents import agents_for
    from baselines.datasets.brockett import METRICS, study
    from baselines.leaderboard.runner import evaluate_cell

    res = study("Unicycle-v0", [suite], episodes=2, agents=(("polar", {}),))
    spec = resolve(load_config(), "Unicycle-v0", suite, episodes=2)
    entry = next(a for a in agents_for(constants_of(make_env("Unicycle-v0", spec.env_kwargs))) if a.name == "polar")
    payload, _ = evaluate_cell(spec, "polar", entry, {})
    for k in METRICS:
        assert res["rows"][0]["at_T"][k] == payload["row"][k], k
