"""The leaderboard's command-line flags (--episodes, --include-builtins, --force) and a real
zoo SB3 model evaluated through a leaderboard cell, checked against a rollout written here."""

from __future__ import annotations

import csv
import math

import gymnasium as gym
import numpy as np
import pytest
import yaml
from test_leaderboard import ROOT, small_config

from baselines.cli import main


def _ppr_config(tmp_path, horizon: int = 20, episodes: int = 3):
    """The shipped config, PPR-v0 (one applicable classical agent: a cheap default selection)
    with a short horizon."""
    data = yaml.safe_load((ROOT / "configs" / "leaderboard.yaml").read_text())
    data["episodes"] = episodes
    data["envs"]["PPR-v0"]["horizon"] = horizon
    p = tmp_path / "lb.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _rows(out):
    with open(out / "leaderboard.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_cli_episodes_include_builtins_and_force(tmp_path, capsys):
    cfg = _ppr_config(tmp_path)
    out = tmp_path / "lb"
    base = ["leaderboard", "--envs", "PPR-v0", "--config", str(cfg), "--out", str(out), "--suite", "nominal",
            "--no-progress", "--no-plots"]
    named = len(yaml.safe_load(cfg.read_text())["envs"]["PPR-v0"].get("cases", []))
    # --episodes overrides the config's 3 random starts: the named cases + 1
    assert main([*base, "--agents", "holonomy", "--episodes", "1"]) == 0
    assert "1 cells (1 computed, 0 reused)" in capsys.readouterr().out
    assert [(r["agent"], r["episodes"]) for r in _rows(out)] == [("holonomy", str(named + 1))]
    # the default selection leaves the builtin agents out; --include-builtins adds them
    assert main([*base, "--episodes", "1"]) == 0
    default = {r["agent"]: r["kind"] for r in _rows(out)}
    assert "holonomy" in default and not {"zero", "random"} & set(default) and "builtin" not in default.values()
    n = len(default)
    assert f"{n} cells ({n - 1} computed, 1 reused)" in capsys.readouterr().out
    assert main([*base, "--episodes", "1", "--include-builtins"]) == 0
    rows = _rows(out)
    assert {r["agent"]: r["kind"] for r in rows} == default | {"zero": "builtin", "random": "builtin"}
    assert {r["episodes"] for r in rows} == {str(named + 1)}
    assert f"{n + 2} cells (2 computed, {n} reused)" in capsys.readouterr().out
    # --force recomputes a valid cell; its metrics are the same (same seeded episodes)
    before = {k: v for k, v in next(r for r in rows if r["agent"] == "holonomy").items() if k not in ("wall_time", "cpu_time")}
    assert main([*base, "--episodes", "1", "--agents", "holonomy", "--force"]) == 0
    assert "1 cells (1 computed, 0 reused)" in capsys.readouterr().out
    after = {k: v for k, v in _rows(out)[0].items() if k not in ("wall_time", "cpu_time")}
    assert after == before
    # --episodes 0: the named cases only; a negative count is refused
    assert main([*base, "--episodes", "0", "--agents", "holonomy"]) == 0
    assert _rows(out)[0]["episodes"] == str(named)
    capsys.readouterr()
    assert main([*base, "--episodes", "-1", "--agents", "holonomy"]) == 2
    assert "episodes" in capsys.readouterr().err


def test_zoo_model_through_a_leaderboard_cell(tmp_path):
    """The zoo's Unicycle-v0 SAC (a real SB3 model, verified and loaded by make_agent) in a
    leaderboard cell: its per-episode final errors and efforts equal a plain rollout of the
    same agent from the config's named cases (written here: gym.make, predict, step)."""
    pytest.importorskip("stable_baselines3")
    from baselines.agents import make_agent
    from baselines.leaderboard.runner import run_leaderboard
    from baselines.leaderboard.suites import load_config

    horizon = 60
    config = load_config(small_config(tmp_path, horizon=horizon, episodes=0))
    cells, _ = run_leaderboard(config, tmp_path / "lb", env_ids=["Unicycle-v0"], agent_names=["sac"], suites=["nominal"],
                               progress=False)
    (cell,) = cells
    assert cell.ok and cell.payload["kind"] == "learned" and cell.payload["episodes"]["names"] == ["case I", "case II"]
    env = gym.make("Unicycle-v0", dt=0.05, u_max=(2.0, 4.0), terminate_on_success=False, max_episode_steps=10**6)
    agent = make_agent("sac", env)
    envs = [env, gym.make("Unicycle-v0", dt=0.05, u_max=(2.0, 4.0), terminate_on_success=False, max_episode_steps=10**6)]
    # cases I and II (section 7.8.1), side by side as one batch (the leaderboard's batching)
    obs = np.stack([e.reset(options={"state": s, "goal": [0.0, 0.0, 0.0]})[0]
                    for e, s in zip(envs, ([-1.0, 3.0, math.pi / 3], [1.0, 3.0, math.pi / 3]))])
    effort = np.zeros(2)
    for k in range(horizon):
        u, _ = agent.predict(obs, episode_start=np.full(2, k == 0))
        steps = [e.step(ui) for e, ui in zip(envs, u)]
        obs = np.stack([st[0] for st in steps])
        effort += np.sum(np.clip(u, -env.unwrapped.u_max, env.unwrapped.u_max) ** 2, axis=-1) * 0.05
    final = [st[4]["error"] for st in steps]
    ep = cell.payload["episodes"]
    # float32 policy: the same to its rounding
    assert np.allclose(ep["final_error"], final, rtol=1e-5, atol=1e-9), (ep["final_error"], final)
    assert np.allclose(ep["effort"], effort, rtol=1e-5), (ep["effort"], effort)
    assert cell.row["final_error_median"] == pytest.approx(float(np.median(final)), rel=1e-5)
    assert max(final) < 0.1 < cell.row["initial_error_median"]  # the policy drives both cases near the goal
