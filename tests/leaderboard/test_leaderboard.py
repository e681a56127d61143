"""The leaderboard end to end: CLI, CSV schema, report, resume after a kill, corrupt and stale
cells, determinism, agents that fail. Uses the small local agents of test_leaderboard_agents."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import test_leaderboard_agents as lba
import yaml

from baselines.cli import main
from baselines.leaderboard.report import CSV_COLUMNS
from baselines.leaderboard.runner import CellStore, run_leaderboard
from baselines.leaderboard.suites import load_config, resolve

ROOT = Path(__file__).resolve().parents[2]
SUITES = ["nominal", "obs_noise", "input_disturbance", "param_mismatch", "start_perturbed"]


@pytest.fixture(autouse=True)
def test_agents():
    lba.register()
    yield
    lba.unregister()


def small_config(tmp_path: Path, horizon: int = 120, episodes: int = 3, **over) -> Path:
    """The shipped config with a short horizon and few episodes (same suites)."""
    data = yaml.safe_load((ROOT / "configs" / "leaderboard.yaml").read_text())
    data["episodes"] = episodes
    data["envs"]["Unicycle-v0"]["horizon"] = horizon
    for k, v in over.items():
        data[k] = v
    p = tmp_path / "lb.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_small_suite_end_to_end(tmp_path, capsys):
    cfg = small_config(tmp_path)
    out = tmp_path / "lb"
    agents = ["lbt_polar", "lbt_openloop", "lbt_learned", "zero"]
    assert main(["leaderboard", "--envs", "Unicycle-v0", "--config", str(cfg), "--out", str(out), "--agents", *agents, "--no-progress"]) == 0
    assert "20 cells (20 computed, 0 reused)" in capsys.readouterr().out
    rows = read_csv(out / "leaderboard.csv")
    # the schema: the columns at least, one row per env x agent x suite
    with open(out / "leaderboard.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == CSV_COLUMNS
    for col in ("env_id", "agent", "kind", "suite", "episodes", "success_rate", "final_error_median", "final_error_p90",
                "time_to_tol_median", "effort_mean", "path_length_mean", "reversals_mean", "peak_input", "constraint_residual_max"):
        assert col in header
    assert sorted((r["agent"], r["suite"]) for r in rows) == sorted((a, s) for a in agents for s in SUITES)
    kinds = {r["agent"]: r["kind"] for r in rows}
    assert kinds == {"lbt_polar": "classical", "lbt_openloop": "classical", "lbt_learned": "learned", "zero": "builtin"}
    for r in rows:
        assert r["env_id"] == "Unicycle-v0" and r["status"] == "ok" and int(r["episodes"]) == 5  # 2 cases + 3 random
        for col in ("success_rate", "final_error_median", "effort_mean", "constraint_residual_max"):
            float(r[col])
        assert 0.0 <= float(r["success_rate"]) <= 1.0
    by = {(r["agent"], r["suite"]): r for r in rows}
    # the zero agent never moves: its final error is the initial error, effort 0
    assert float(by["zero", "nominal"]["final_error_median"]) == pytest.approx(float(by["zero", "nominal"]["initial_error_median"]))
    assert float(by["zero", "nominal"]["effort_mean"]) == 0.0
    # the open-loop plan is exact nominally and broken by a perturbed start; feedback is not
    assert float(by["lbt_openloop", "nominal"]["final_error_p90"]) < 1e-6
    assert float(by["lbt_openloop", "start_perturbed"]["final_error_median"]) > 0.02
    md = (out / "LEADERBOARD.md").read_text()
    assert "## Unicycle-v0" in md and "case I: (-1, 3, 1.047)" in md and "| learned |" in md and "| classical |" in md
    for s in SUITES:
        assert f"suite `{s}`" in md
    for png in ("plots/Unicycle-v0_error.png", "plots/Unicycle-v0_trajectories.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"]({png})" in md
    # the README excerpt: one overview row per env naming the best agent of each kind (ranked
    # here independently from the CSV), then the detail tables of Unicycle-v0
    ex = (out / "EXCERPT.md").read_text()
    row = next(line for line in ex.splitlines() if line.startswith("| Unicycle-v0 |")).split("|")
    nominal = [r for r in rows if r["suite"] == "nominal"]
    best = min((r for r in nominal if r["kind"] == "classical"), key=lambda r: (-float(r["success_rate"]), float(r["final_error_median"]), r["agent"]))
    assert f"`{best['agent']}` {100 * float(best['success_rate']):.0f} %" in row[4]
    assert "`lbt_learned`" in row[5] and "`zero`" not in row[4] + row[5]
    assert "**Unicycle-v0**, suite `nominal`" in ex and "Robustness on Unicycle-v0" in ex and "](lb/LEADERBOARD.md)" in ex


def test_default_selection_excludes_builtins_and_skips_envs_without_agents(tmp_path):
    cfg = load_config(small_config(tmp_path))
    cells, stats = run_leaderboard(cfg, tmp_path / "lb", env_ids=["Unicycle-v0"], suites=["nominal"], progress=False, episodes=0)
    names = {c.agent for c in cells}
    assert "zero" not in names and "random" not in names
    assert {"lbt_polar", "lbt_openloop", "lbt_learned"} <= names
    cells, _ = run_leaderboard(cfg, tmp_path / "lb", env_ids=["Unicycle-v0"], suites=["nominal"], progress=False, episodes=0, include_builtins=True)
    assert {"zero", "random"} <= {c.agent for c in cells}


def test_in_default_run_false_skips_an_env_unless_named(tmp_path):
    from baselines.leaderboard.runner import plan_cells

    data = yaml.safe_load(small_config(tmp_path).read_text())
    cfg = load_config(data=data)
    assert any(c.env_id == "Unicycle-v0" for c in plan_cells(cfg)[0])
    data["envs"]["Unicycle-v0"]["in_default_run"] = False
    cfg = load_config(data=data)
    cells, notes = plan_cells(cfg)
    assert not any(c.env_id == "Unicycle-v0" for c in cells)
    assert any(n.startswith("Unicycle-v0: in_default_run is false") for n in notes)
    assert {c.env_id for c in plan_cells(cfg, env_ids=["Unicycle-v0"])[0]} == {"Unicycle-v0"}
    data["envs"]["Unicycle-v0"]["in_default_run"] = "no"
    with pytest.raises(ValueError, match="in_default_run must be true or false"):
        load_config(data=data)
    # the shipped config keeps the pymunk twin out of the default run
    shipped = load_config(None)
    assert shipped.env_entry("SpaceRobotPhysics-v0")["in_default_run"] is False
    assert any(c.env_id == "SpaceRobotPhysics-v0" for c in plan_cells(shipped, full=True)[0])


def test_full_run_agents_only_in_the_full_run_or_when_named(tmp_path):
    from baselines.leaderboard.runner import plan_cells

    data = yaml.safe_load(small_config(tmp_path).read_text())
    default = {c.agent for c in plan_cells(load_config(data=data), env_ids=["Unicycle-v0"])[0]}
    assert "lbt_openloop" in default
    data["envs"]["Unicycle-v0"]["full_run_agents"] = ["lbt_openloop"]
    cfg = load_config(data=data)
    cells, notes = plan_cells(cfg, env_ids=["Unicycle-v0"])
    assert {c.agent for c in cells} == default - {"lbt_openloop"}
    assert any("lbt_openloop only in the full run" in n for n in notes)
    assert {c.agent for c in plan_cells(cfg, env_ids=["Unicycle-v0"], full=True)[0]} == default
    assert {c.agent for c in plan_cells(cfg, env_ids=["Unicycle-v0"], agent_names=["lbt_openloop"])[0]} == {"lbt_openloop"}
    data["envs"]["Unicycle-v0"]["full_run_agents"] = "lbt_openloop"
    with pytest.raises(ValueError, match="full_run_agents must be a list of agent names"):
        load_config(data=data)
    assert {c.kind for c in plan_cells(cfg, env_ids=["Unicycle-v0"], kinds=("classical",))[0]} == {"classical"}
    # the shipped config: one trailer in the default run, the open-loop chart agents in the full run
    shipped = load_config(None)
    nt = {c.agent for c in plan_cells(shipped, env_ids=["NTrailer-v0"], suites=["nominal"])[0]}
    assert "parking" in nt and not nt & {"piecewise", "polynomial", "sinusoidal", "samson"}
    assert shipped.env_entry("NTrailer-v0")["env_kwargs"]["n_trailers"] == 1


def _cell_files(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "cells").glob("*.json"))}


def test_resume_after_kill_recomputes_only_missing_cells(tmp_path):
    cfg = small_config(tmp_path, horizon=40, episodes=1)
    out = tmp_path / "lb"
    gate = tmp_path / "two_cells_done"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests"), str(Path(__file__).resolve().parent)]), "LBT_SLEEP": "0",
           "LBT_GATE": str(gate), "LBT_GATE_CELLS": str(out / "cells"), "LBT_GATE_AFTER": "2"}
    cmd = [sys.executable, "-m", "baselines.cli", "leaderboard", "--config", str(cfg), "--out", str(out),
           "--envs", "Unicycle-v0", "--agents", "lbt_slow", "--plugin", "test_leaderboard_agents:register", "--no-progress", "--no-plots"]
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        # the agent creates the gate file once two cells are on disk and then blocks inside its
        # next cell: the kill lands mid-run however slowly either process is scheduled (the
        # timeout only turns a hang into a failure)
        waited = 0.0
        while not gate.exists():
            if proc.poll() is not None:
                pytest.fail(f"the run ended before it could be interrupted: {proc.stderr.read().decode()[-2000:]}")
            if waited > 600:
                pytest.fail("the leaderboard run never reached its third cell")
            time.sleep(0.05)
            waited += 0.05
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    before = _cell_files(out)
    assert 2 <= len(before) < len(SUITES), "the kill lands while a later cell is held"
    for blob in before.values():
        json.loads(blob)  # every file that exists is complete (atomic replace)
    # a temporary file left by a write in progress is not a cell
    (out / "cells" / "Unicycle-v0__lbt_slow__nominal.json.12345.tmp").write_text('{"trunc')
    os.environ["LBT_SLEEP"] = "0"
    try:
        cells, stats = run_leaderboard(load_config(cfg), out, env_ids=["Unicycle-v0"], agent_names=["lbt_slow"], progress=False)
    finally:
        del os.environ["LBT_SLEEP"]
    done = {CellStore(out).path(*k).name for k in stats.reused}
    assert done == set(before)
    assert len(stats.computed) == len(SUITES) - len(before) and not stats.recomputed
    after = _cell_files(out)
    assert all(after[name] == blob for name, blob in before.items())  # untouched
    assert len(after) == len(SUITES) and not list((out / "cells").glob("*.tmp"))


def test_corrupt_and_stale_cells_are_recomputed(tmp_path):
    cfg_path = small_config(tmp_path, horizon=30, episodes=1)
    out = tmp_path / "lb"
    agents = ["lbt_polar", "lbt_openloop"]
    run_leaderboard(load_config(cfg_path), out, env_ids=["Unicycle-v0"], agent_names=agents, progress=False)
    store = CellStore(out)
    # 1. truncated file; 2. a number edited (checksum mismatch); 3. a file of another cell copied over
    p1 = store.path("Unicycle-v0", "lbt_polar", "nominal")
    p1.write_bytes(p1.read_bytes()[: len(p1.read_bytes()) // 2])
    p2 = store.path("Unicycle-v0", "lbt_polar", "obs_noise")
    d = json.loads(p2.read_text())
    d["payload"]["row"]["success_rate"] = 1.0 - d["payload"]["row"]["success_rate"] + 0.5
    p2.write_text(json.dumps(d))
    p3 = store.path("Unicycle-v0", "lbt_openloop", "nominal")
    p3.write_bytes(store.path("Unicycle-v0", "lbt_openloop", "obs_noise").read_bytes())
    cells, stats = run_leaderboard(load_config(cfg_path), out, env_ids=["Unicycle-v0"], agent_names=agents, progress=False)
    assert stats.recomputed == {
        ("Unicycle-v0", "lbt_polar", "nominal"): "corrupt (unreadable)",
        ("Unicycle-v0", "lbt_polar", "obs_noise"): "corrupt (checksum mismatch)",
        ("Unicycle-v0", "lbt_openloop", "nominal"): "wrong key",
    }
    assert len(stats.reused) == 2 * len(SUITES) - 3
    # 4. a changed suite definition makes that suite's cells stale (and only those)
    data = yaml.safe_load(cfg_path.read_text())
    data["suites"]["obs_noise"]["obs_noise"]["linear"] = 0.03
    cfg_path.write_text(yaml.safe_dump(data))
    cells, stats = run_leaderboard(load_config(cfg_path), out, env_ids=["Unicycle-v0"], agent_names=agents, progress=False)
    assert set(stats.recomputed) == {("Unicycle-v0", a, "obs_noise") for a in agents}
    assert set(stats.recomputed.values()) == {"stale (suite definition changed)"}
    # 5. a new agent version makes that agent's cells stale
    lba.PolarAgent.version = "2"
    try:
        cells, stats = run_leaderboard(load_config(cfg_path), out, env_ids=["Unicycle-v0"], agent_names=agents, progress=False)
    finally:
        del lba.PolarAgent.version
    assert set(stats.recomputed) == {("Unicycle-v0", "lbt_polar", s) for s in SUITES}
    assert set(stats.recomputed.values()) == {"stale (agent or simulation code changed)"}
    # 6. changed simulation code (an env, system or task source) makes every cell stale
    import baselines.leaderboard.runner as runner

    real = runner.simulation_version
    runner.simulation_version = lambda: "changed-simulation-code"
    try:
        cells, stats = run_leaderboard(load_config(cfg_path), out, env_ids=["Unicycle-v0"], agent_names=agents, progress=False)
    finally:
        runner.simulation_version = real
    assert set(stats.recomputed) == {("Unicycle-v0", a, s) for a in agents for s in SUITES}
    assert set(stats.recomputed.values()) == {"stale (agent or simulation code changed)"}


def test_same_seed_same_table_other_seed_other_starts(tmp_path):
    cfg = small_config(tmp_path, horizon=40, episodes=4)
    args = ["--config", str(cfg), "--agents", "lbt_polar", "random", "--no-progress", "--no-plots"]
    assert main(["leaderboard", "--envs", "Unicycle-v0", "--out", str(tmp_path / "a"), *args]) == 0
    assert main(["leaderboard", "--envs", "Unicycle-v0", "--out", str(tmp_path / "b"), *args]) == 0
    a, b = read_csv(tmp_path / "a" / "leaderboard.csv"), read_csv(tmp_path / "b" / "leaderboard.csv")
    strip = lambda rows: [{k: v for k, v in r.items() if k not in ("wall_time", "cpu_time")} for r in rows]  # noqa: E731
    assert strip(a) == strip(b) and len(a) == 2 * len(SUITES)
    c1 = resolve(load_config(cfg), "Unicycle-v0", "nominal")
    c2 = resolve(load_config(small_config(tmp_path, horizon=40, episodes=4, seed=1)), "Unicycle-v0", "nominal")
    assert np.array_equal(c1.starts[:2], c2.starts[:2])  # the chapter's cases
    assert not np.array_equal(c1.starts[2:], c2.starts[2:]) and c1.hash != c2.hash


def test_failing_agents_are_recorded_not_fatal(tmp_path, capsys):
    cfg = small_config(tmp_path, horizon=30, episodes=1)
    out = tmp_path / "lb"
    assert main(["leaderboard", "--envs", "Unicycle-v0", "--config", str(cfg), "--out", str(out), "--agents", "lbt_crash", "lbt_nan", "--suite", "nominal",
                 "--no-progress"]) == 0
    rows = {r["agent"]: r for r in read_csv(out / "leaderboard.csv")}
    assert rows["lbt_crash"]["status"] == "error" and "lbt_crash always fails" in capsys.readouterr().err
    assert rows["lbt_nan"]["status"] == "ok"
    cell = json.loads(CellStore(out).path("Unicycle-v0", "lbt_nan", "nominal").read_text())["payload"]
    assert cell["episodes"]["end_reasons"] == {"non-finite action": 1}  # episodes 1 of 0..2
    assert "agent failed" in (out / "LEADERBOARD.md").read_text()


def test_bad_arguments_are_clear_errors(tmp_path, capsys):
    cfg = small_config(tmp_path)
    assert main(["leaderboard", "--envs", "Unicycle-v0", "--config", str(cfg), "--out", str(tmp_path), "--suite", "nope"]) == 2
    assert "unknown suite 'nope'" in capsys.readouterr().err
    assert main(["leaderboard", "--envs", "Unicycle-v0", "--config", str(cfg), "--out", str(tmp_path), "--agents", "nope"]) == 2
    assert "unknown agent 'nope'" in capsys.readouterr().err
    assert main(["leaderboard", "--envs", "Unicycle-v0", "--config", str(cfg), "--out", str(tmp_path), "--envs", "Nope-v0"]) == 2
    assert "unknown env id 'Nope-v0'" in capsys.readouterr().err
    assert main(["leaderboard", "--config", str(tmp_path / "missing.yaml"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["leaderboard", "--plugin", "no_such_module_xyz", "--out", str(tmp_path)]) == 2
    assert "cannot be imported" in capsys.readouterr().err


def test_progress_bar_reports_cells(tmp_path, capsys):
    cfg = small_config(tmp_path, horizon=20, episodes=1)
    assert main(["leaderboard", "--envs", "Unicycle-v0", "--config", str(cfg), "--out", str(tmp_path / "lb"), "--agents", "zero", "--suite", "nominal",
                 "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "cells" in err and "1/1" in err


@pytest.mark.parametrize("env_id, agent, kwargs", [
    ("Unicycle-v0", "lbt_polar", {"dt": 0.05, "u_max": (2.0, 4.0)}),
    ("UnicycleDynamic-v0", "lbt_push", {"dt": 0.05, "tau_max": (4.0, 0.8)}),
])
def test_batched_cell_equals_single_env_episodes(tmp_path, env_id, agent, kwargs):
    """The batched rollout reproduces, episode by episode, the plain gym loop (same agent,
    same starts, terminate_on_success=False): final error and the env's own is_success
    (at order 2 this includes the at-rest test)."""
    import gymnasium as gym

    from baselines.agents import make_agent
    from baselines.leaderboard.runner import agent_constants, cell_metrics, rollout
    from baselines.leaderboard.suites import make_env

    data = yaml.safe_load(small_config(tmp_path, horizon=100, episodes=4).read_text())
    data["envs"].setdefault(env_id, {})["horizon"] = 100
    data["envs"][env_id]["cases"] = [{"name": "at the goal", "state": [0.0, 0.0, 0.0], "goal": [0.0, 0.0, 0.0]}]
    cfg = load_config(data=data)
    spec = resolve(cfg, env_id, "nominal")
    env = make_env(env_id, spec.env_kwargs)
    ro = rollout(env, make_agent(agent, agent_constants(env, spec)), spec)
    row, extra = cell_metrics(env, spec, ro)
    single = gym.make(env_id, terminate_on_success=False, max_episode_steps=10_000, **kwargs)
    seen = set()
    for i in range(spec.episodes):
        a = make_agent(agent, single)
        obs, info = single.reset(options={"state": spec.starts[i], "goal": spec.goals[i]})
        for k in range(spec.horizon):
            u, _ = a.predict(obs, episode_start=np.array([k == 0]))
            obs, r, term, trunc, info = single.step(u)
        assert info["error"] == pytest.approx(extra["episodes"]["final_error"][i], rel=1e-9, abs=1e-12)
        assert info["is_success"] == extra["episodes"]["success_nominal"][i]
        seen.add(info["is_success"])
    single.close()
    assert seen == {True, False} or env_id == "Unicycle-v0"  # both outcomes are exercised at order 2
