"""The sweep's definition (seeds, grid, variants) and its summary, without Ray: the summary
is checked against numpy on run directories laid out as `train` writes them."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from baselines.sb3.sweep import apply_variant, parse_grid, parse_seeds, summarize, variant_label, variants


def test_seeds_ranges_and_lists():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("0,3,7") == [0, 3, 7]
    assert parse_seeds("0-2,5,1") == [0, 1, 2, 5]
    for bad in ("4-1", "a", "-1", "1-", ""):
        with pytest.raises(ValueError, match="seeds"):
            parse_seeds(bad)


def test_grid_values_and_product():
    g = parse_grid(["learning_rate=1e-3,3e-4", "policy_kwargs=dict(net_arch=[64, 64]),dict(net_arch=[32])", "env_kwargs.clock=True,False"])
    assert g == {"learning_rate": [1e-3, 3e-4], "policy_kwargs": ["dict(net_arch=[64, 64])", "dict(net_arch=[32])"],
                 "env_kwargs.clock": [True, False]}
    vs = variants(g)
    assert len(vs) == 8 and len({variant_label(v) for v in vs}) == 8
    assert variants({}) == [{}] and variant_label({}) == "base"
    hp = apply_variant({"n_timesteps": 10, "env_kwargs": {"max_episode_steps": 50}}, {"env_kwargs.clock": True, "gamma": 0.9})
    assert hp == {"n_timesteps": 10, "gamma": 0.9, "env_kwargs": {"max_episode_steps": 50, "clock": True}}
    for bad in (["x"], ["x="], ["=1"], ["a=1", "a=2"], ["a=1,,2"]):
        with pytest.raises(ValueError, match="grid"):
            parse_grid(bad)


def test_summary_statistics_and_files(tmp_path):
    spec = {"env_id": "Unicycle-v0", "algo": "sac", "seeds": [0, 1, 2], "grid": {"learning_rate": [0.001, 0.0003]},
            "config": "c.yml", "timesteps": 100, "final_eval_episodes": 10, "asha": True}
    (tmp_path / "sweep.json").write_text(json.dumps(spec))
    rng = np.random.default_rng(0)
    truth = {}
    for lr in (0.001, 0.0003):
        label = variant_label({"learning_rate": lr})
        truth[label] = []
        for seed in (0, 1, 2):
            rd = tmp_path / "runs" / label / f"s{seed}"
            rd.mkdir(parents=True)
            steps = np.array([50, 100]) if not (lr == 0.0003 and seed == 2) else np.array([50])
            np.savez(rd / "evaluations.npz", timesteps=steps, results=np.zeros((len(steps), 10)),
                     successes=rng.random((len(steps), 10)) < 0.5)
            if lr == 0.0003 and seed == 2:
                continue  # stopped early (ASHA): no summary.json
            s, w = float(rng.random()), float(rng.uniform(1, 9))
            truth[label].append((s, w))
            (rd / "summary.json").write_text(json.dumps({"final_success_rate": s, "wall_time_s": w, "timesteps": 100}))
    out = summarize(tmp_path)
    by = {v["variant"]: v for v in out["variants"]}
    for label, sw in truth.items():
        s = np.array([x[0] for x in sw])
        w = np.array([x[1] for x in sw])
        assert by[label]["success"]["mean"] == pytest.approx(s.mean()) and by[label]["success"]["std"] == pytest.approx(s.std(ddof=1))
        assert by[label]["wall_time_s"]["mean"] == pytest.approx(w.mean()) and by[label]["wall_time_s"]["max"] == pytest.approx(w.max())
    assert [r["status"] for r in by["learning_rate=0.0003"]["runs"]] == ["finished", "finished", "stopped at 50 steps"]
    rows = list(csv.DictReader(open(tmp_path / "summary.csv")))
    assert [(r["variant"], r["finished"], r["seeds"]) for r in rows] == [("learning_rate=0.001", "3", "3"), ("learning_rate=0.0003", "2", "3")]
    assert float(rows[1]["success_mean"]) == pytest.approx(np.mean([x[0] for x in truth["learning_rate=0.0003"]]))
    md = (tmp_path / "SUMMARY.md").read_text()
    assert "| `learning_rate=0.0003` | 2 / 3 |" in md and "s2: stopped at 50 steps" in md
    assert (tmp_path / "learning_curves.png").stat().st_size > 0


@pytest.mark.slow
def test_train_calls_after_eval_once_per_fixed_set_evaluation(tmp_path):
    """The hook a sweep reports through: called after every evaluation with the history in
    its parent (checked against evaluations.npz); returning False stops training."""
    pytest.importorskip("stable_baselines3")
    import yaml
    from stable_baselines3.common.callbacks import BaseCallback

    from baselines.sb3.train import train

    hp = {"n_envs": 2, "n_timesteps": 256, "policy": "MlpPolicy", "n_steps": 32, "batch_size": 32, "n_epochs": 1,
          "policy_kwargs": "dict(net_arch=[8])", "env_kwargs": {"max_episode_steps": 20}}
    cfg = tmp_path / "ppo.yml"
    cfg.write_text(yaml.safe_dump({"Unicycle-v0": hp}))

    class Record(BaseCallback):
        def __init__(self, stop_after: int | None = None) -> None:
            super().__init__()
            self.seen: list[tuple[int, float]] = []
            self.stop_after = stop_after

        def _on_step(self) -> bool:
            self.seen.append((int(self.num_timesteps), float(np.mean(self.parent.evaluations_successes[-1]))))
            return self.stop_after is None or len(self.seen) < self.stop_after

    rec = Record(stop_after=3)
    res = train("Unicycle-v0", "ppo", config=cfg, out=tmp_path / "a", eval_freq=64, n_eval_episodes=10, n_final_eval_episodes=10,
                progress_bar=False, after_eval=rec)
    d = np.load(tmp_path / "a" / "evaluations.npz")
    assert [t for t, _ in rec.seen] == [int(t) for t in d["timesteps"]] == [64, 128, 192]
    assert [r for _, r in rec.seen] == pytest.approx(list(np.mean(d["successes"], axis=1)))
    assert res.summary["timesteps"] < 256  # stopped after the third evaluation
