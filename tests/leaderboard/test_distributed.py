"""The leaderboard and training sweeps on a real Ray cluster (no mocks).

One local Ray instance per module (`ray.init(num_cpus=2)`, the `session_ray` fixture) serves
the in-process checks; the multi-node checks start a head node (`ray start --head --block`)
and a second node joining it (`ray start --address`) on this machine, on loopback, with their
own temp dir, and stop exactly those processes at the end. Reference results are the serial
runner's (one process, no Ray); wall and CPU times are the only columns allowed to differ.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest
import yaml

ray = pytest.importorskip("ray", reason='Ray is not installed (pip install -e ".[distributed]")')

from baselines.cli import main  # noqa: E402
from baselines.cli.leaderboard import load_plugin  # noqa: E402
from baselines.leaderboard.runner import plan_cells, run_leaderboard  # noqa: E402
from baselines.leaderboard.suites import load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TIMES = ("wall_time", "cpu_time")
SUITES = ["nominal", "obs_noise", "start_perturbed"]


def small_config(tmp_path: Path, horizon: int = 60, episodes: int = 2) -> Path:
    data = yaml.safe_load((ROOT / "configs" / "leaderboard.yaml").read_text())
    data["episodes"] = episodes
    for entry in data["envs"].values():
        entry["horizon"] = horizon
    p = tmp_path / "lb.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


PLUGIN = '''
"""A zero-input agent that sleeps per step and notes (pid, Ray node) of the process running it."""
import os
import time
from pathlib import Path

import numpy as np

from baselines.agents import Agent, register_agent

CALLS = Path(__file__).with_name("calls")
SLEEP = {sleep}


class SlowZero(Agent):
    name = "dist_slow"

    def act(self, obs):
        if not getattr(self, "_noted", False):  # first step of a rollout (never in the driver)
            self._noted = True
            node = ""
            try:
                import ray

                if ray.is_initialized():
                    node = ray.get_runtime_context().get_node_id()
            except ImportError:
                pass
            CALLS.mkdir(exist_ok=True)
            (CALLS / f"{{os.getpid()}}_{{time.time_ns()}}").write_text(node)
        time.sleep(SLEEP)
        return np.zeros((obs.shape[0], self.constants.m))


def register():
    register_agent("dist_slow", SlowZero, lambda c: True, "test: zero input, slowly")
'''


def write_plugin(tmp_path: Path, sleep: float, name: str = "dist_plugin") -> tuple[str, Path]:
    """A plugin module only importable from tmp_path (the workers must find it there)."""
    d = tmp_path / "plugin"
    d.mkdir(exist_ok=True)
    (d / f"{name}.py").write_text(PLUGIN.format(sleep=sleep))
    return f"{name}:register", d


def csv_metrics(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return [{k: v for k, v in r.items() if k not in TIMES} for r in csv.DictReader(fh)]


def cell_payloads(out: Path) -> dict[str, dict]:
    """Each cell file's payload without its timings (plot data and per-episode arrays included)."""
    res = {}
    for p in sorted((out / "cells").glob("*.json")):
        d = json.loads(p.read_text())
        payload = d["payload"]
        payload["row"] = {k: v for k, v in payload["row"].items() if k not in TIMES}
        res[p.name] = {"payload": payload, "suite_hash": d["suite_hash"], "agent_version": d["agent_version"]}
    return res


@pytest.fixture(scope="module")
def session_ray():
    """One local 2-CPU Ray instance for this module's in-process checks."""
    if ray.is_initialized():
        ray.shutdown()
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.fixture()
def test_agents():
    import test_leaderboard_agents as lba

    lba.register()
    yield "test_leaderboard_agents:register"
    lba.unregister()


def test_distributed_cells_equal_serial_and_are_reused(tmp_path, session_ray, test_agents, capsys):
    """Ray tasks give the serial run's cells (every metric, plot data, versions), written by
    the driver; a serial rerun reuses all of them; the progress bar counts running cells."""
    from baselines.leaderboard.report import write_report

    cfg = load_config(small_config(tmp_path))
    kw = dict(env_ids=["Unicycle-v0"], agent_names=["lbt_polar", "lbt_openloop", "lbt_learned", "zero"], suites=SUITES)
    serial_cells, _ = run_leaderboard(cfg, tmp_path / "serial", progress=False, **kw)
    cells, stats = run_leaderboard(cfg, tmp_path / "ray", progress=True, ray_address=None, plugins=[test_agents], **kw)
    assert len(stats.computed) == 12 and not stats.reused
    assert [(c.env_id, c.agent, c.suite) for c in cells] == [(c.env_id, c.agent, c.suite) for c in serial_cells]
    assert cell_payloads(tmp_path / "ray") == cell_payloads(tmp_path / "serial")
    for out, cs in ((tmp_path / "serial", serial_cells), (tmp_path / "ray", cells)):
        write_report(cs, stats.specs, out, plots=False, command="x")
    assert csv_metrics(tmp_path / "ray" / "leaderboard.csv") == csv_metrics(tmp_path / "serial" / "leaderboard.csv")
    err = capsys.readouterr().err
    assert "cells" in err and "running" in err
    # the serial runner reuses every cell the distributed one wrote
    _, again = run_leaderboard(cfg, tmp_path / "ray", progress=False, **kw)
    assert len(again.reused) == 12 and not again.computed and not again.recomputed


def test_cli_ray_composes_with_selection_and_plugins(tmp_path, session_ray):
    """`leaderboard --ray` with --envs/--agents/--suite/--plugin: a plugin only importable from
    the driver's sys.path is imported by the workers too; same CSV as the serial CLI."""
    spec, d = write_plugin(tmp_path, sleep=0.0)
    sys.path.insert(0, str(d))
    try:
        cfg = small_config(tmp_path, horizon=30, episodes=1)
        args = ["leaderboard", "--config", str(cfg), "--envs", "Unicycle-v0", "CarLike-v0", "--agents", "dist_slow", "polar",
                "--suite", "nominal", "param_mismatch", "--plugin", spec, "--no-plots", "--no-progress"]
        assert main(args + ["--out", str(tmp_path / "s")]) == 0
        assert main(args + ["--out", str(tmp_path / "r"), "--ray"]) == 0
    finally:
        sys.path.remove(str(d))
        from baselines import agents

        agents._REGISTRY.pop("dist_slow", None)
    rows = csv_metrics(tmp_path / "r" / "leaderboard.csv")
    assert rows == csv_metrics(tmp_path / "s" / "leaderboard.csv")
    assert {r["env_id"] for r in rows if r["agent"] == "dist_slow"} == {"Unicycle-v0", "CarLike-v0"}
    assert {r["suite"] for r in rows} == {"nominal", "param_mismatch"} and {r["agent"] for r in rows} == {"polar", "dist_slow"}
    n_slow = sum(r["agent"] == "dist_slow" for r in rows)
    assert len(list((d / "calls").iterdir())) == 2 * n_slow  # the plugin agent ran serially and in the workers


@pytest.mark.slow
def test_learned_zoo_agents_equal_serial(tmp_path, session_ray):
    """The zoo's torch policies in Ray workers (one thread each there) give the serial cells."""
    pytest.importorskip("stable_baselines3")
    cfg = load_config(small_config(tmp_path, horizon=60, episodes=2))
    kw = dict(env_ids=["Unicycle-v0"], agent_names=["sac", "ppo-stochastic"], suites=["nominal", "obs_noise"])
    run_leaderboard(cfg, tmp_path / "serial", progress=False, **kw)
    _, stats = run_leaderboard(cfg, tmp_path / "ray", progress=False, ray_address=None, **kw)
    assert len(stats.computed) == 4
    assert cell_payloads(tmp_path / "ray") == cell_payloads(tmp_path / "serial")


@pytest.mark.slow
def test_killed_worker_loses_no_cell_and_counts_none_twice(tmp_path, session_ray):
    """SIGKILL of the worker process evaluating a cell: Ray retries the task, every cell is
    written once, and the results equal the serial run's."""
    spec, d = write_plugin(tmp_path, sleep=0.05)
    sys.path.insert(0, str(d))
    try:
        load_plugin(spec)
        cfg = load_config(small_config(tmp_path, horizon=40, episodes=1))
        kw = dict(env_ids=["Unicycle-v0", "RollingDisk-v0"], agent_names=["dist_slow"], suites=SUITES)
        planned, _ = plan_cells(cfg, **{k: kw[k] for k in ("env_ids", "agent_names", "suites")})
        calls = d / "calls"
        killed: list[int] = []

        def killer():
            deadline = time.time() + 300
            while time.time() < deadline and not killed:
                for f in sorted(calls.glob("*")) if calls.exists() else []:
                    pid = int(f.name.split("_")[0])
                    if pid != os.getpid():
                        os.kill(pid, signal.SIGKILL)
                        killed.append(pid)
                        return
                time.sleep(0.02)

        th = threading.Thread(target=killer)
        th.start()
        cells, stats = run_leaderboard(cfg, tmp_path / "ray", progress=False, ray_address=None, plugins=[spec], **kw)
        th.join()
        assert killed, "no worker was killed"
        assert len({f.name.split("_")[0] for f in calls.iterdir()}) >= 2  # the killed cell ran again elsewhere
        assert len(list(calls.iterdir())) == len(planned) + 1  # one rollout per cell, plus the killed one
        keys = [(c.env_id, c.agent, c.suite) for c in cells]
        assert len(keys) == len(set(keys)) == len(planned) and sorted(stats.computed) == sorted(keys)
        assert len(list((tmp_path / "ray" / "cells").glob("*.json"))) == len(planned)
        run_leaderboard(cfg, tmp_path / "serial", progress=False, **kw)
        assert cell_payloads(tmp_path / "ray") == cell_payloads(tmp_path / "serial")
    finally:
        sys.path.remove(str(d))
        from baselines import agents

        agents._REGISTRY.pop("dist_slow", None)


# ----- a two-node cluster on this machine ------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """Stop one `ray start --block` we started (SIGTERM: it stops its own node processes)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=90)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=30)


@pytest.fixture(scope="module")
def two_nodes(tmp_path_factory):
    """A head node and a second node joined to it, 1 CPU each, on loopback (no token auth there)."""
    tmp = tmp_path_factory.mktemp("raycluster")
    # Ray's socket paths live under the temp dir and must stay below 108 bytes (AF_UNIX)
    short = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))
    port = _free_port()
    env = {**os.environ, "RAY_AUTH_MODE": "disabled", "RAY_USAGE_STATS_ENABLED": "0",
           "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests"), str(Path(__file__).resolve().parent), os.environ.get("PYTHONPATH", "")])}
    common = ["--block", "--num-cpus=1", "--node-ip-address=127.0.0.1", "--disable-usage-stats"]
    ray_bin = [sys.executable, "-c", "import sys; from ray.scripts.scripts import main; sys.exit(main())"]
    procs = []
    log = open(tmp / "ray.log", "w")
    try:
        procs.append(subprocess.Popen(ray_bin + ["start", "--head", f"--port={port}", f"--temp-dir={short}",
                                                 "--include-dashboard=false", *common], env=env, stdout=log, stderr=subprocess.STDOUT))
        address = f"127.0.0.1:{port}"
        deadline = time.time() + 180
        while time.time() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.5)
        procs.append(subprocess.Popen(ray_bin + ["start", f"--address={address}", *common], env=env, stdout=log,
                                      stderr=subprocess.STDOUT))
        probe = ("import ray, time, sys\nray.init(address=sys.argv[1], logging_level='ERROR')\n"
                 "t = time.time() + 180\n"
                 "while time.time() < t and sum(n['Alive'] for n in ray.nodes()) < 2: time.sleep(0.5)\n"
                 "print(sum(n['Alive'] for n in ray.nodes()), ray.cluster_resources().get('CPU'))\n")
        pr = subprocess.Popen([sys.executable, "-c", probe, address], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while pr.poll() is None:  # a node that fails to start ends the wait at once
            if any(p.poll() is not None for p in procs):
                pr.kill()
                break
            time.sleep(0.5)
        stdout, stderr = pr.communicate(timeout=60)
        log.flush()
        assert stdout.split() == ["2", "2.0"], stdout + stderr[-2000:] + (tmp / "ray.log").read_text()[-3000:]
        yield address, env
    finally:
        for p in reversed(procs):
            _stop(p)
        log.close()
        shutil.rmtree(short, ignore_errors=True)


def _cli(args: list[str], env: dict, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "baselines.cli", *args], env=env, cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_two_node_cluster_equals_serial_and_resumes_after_driver_kill(tmp_path, two_nodes):
    """`leaderboard --ray HOST:PORT` on a head + a joined node: cells run on both nodes; the
    driver killed (SIGKILL) mid-run leaves complete cells only; the rerun reuses them and
    computes the rest; the CSV equals the serial run's."""
    address, env = two_nodes
    spec, d = write_plugin(tmp_path, sleep=0.03)
    env = {**env, "PYTHONPATH": os.pathsep.join([str(d), env["PYTHONPATH"]])}
    cfg = small_config(tmp_path, horizon=40, episodes=1)
    args = ["leaderboard", "--config", str(cfg), "--envs", "Unicycle-v0", "RollingDisk-v0", "--agents", "dist_slow",
            "--suite", *SUITES, "--plugin", spec, "--no-plots", "--no-progress"]
    out = tmp_path / "ray"
    proc = _cli(args + ["--out", str(out), "--ray", address], env, tmp_path)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and len(list((out / "cells").glob("*.json"))) < 2:
            if proc.poll() is not None:
                pytest.fail(f"the run ended before it could be interrupted: {proc.stderr.read()[-3000:]}")
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    before = {p.name: p.read_bytes() for p in (out / "cells").glob("*.json")}
    assert 2 <= len(before) < 6, "the kill must land mid-run"
    for blob in before.values():
        json.loads(blob)
    r = _cli(args + ["--out", str(out), "--ray", address], env, tmp_path)
    stdout, stderr = r.communicate(timeout=600)
    assert r.returncode == 0, stderr[-3000:]
    assert f"6 cells ({6 - len(before)} computed, {len(before)} reused)" in stdout
    assert all((out / "cells" / n).read_bytes() == b for n, b in before.items())
    s = _cli(args + ["--out", str(tmp_path / "serial")], env, tmp_path)
    assert s.wait(timeout=600) == 0, s.stderr.read()[-3000:]
    assert csv_metrics(out / "leaderboard.csv") == csv_metrics(tmp_path / "serial" / "leaderboard.csv")
    nodes = {f.read_text() for f in (d / "calls").iterdir()} - {""}
    assert len(nodes) == 2, f"cells ran on {len(nodes)} node(s)"


# ----- sweeps ----------------------------------------------------------------------------------
TINY_PPO = {"n_envs": 2, "n_timesteps": 256, "policy": "MlpPolicy", "n_steps": 64, "batch_size": 64, "n_epochs": 1,
            "policy_kwargs": "dict(net_arch=[16, 16])", "env_kwargs": {"max_episode_steps": 40}}


@pytest.mark.slow
def test_two_seed_sweep_writes_train_run_dirs_and_summary(tmp_path, session_ray):
    pytest.importorskip("stable_baselines3")
    import numpy as np

    from baselines.sb3.sweep import sweep

    cfg = tmp_path / "ppo.yml"
    cfg.write_text(yaml.safe_dump({"Unicycle-v0": TINY_PPO}))
    res = sweep("Unicycle-v0", "ppo", [0, 1], {"learning_rate": [1e-3]}, out=tmp_path / "sw", config=cfg, eval_freq=128,
                eval_episodes=10, final_eval_episodes=10, checkpoint_freq=128, verbose=0)
    assert not res.errors
    runs = [tmp_path / "sw" / "runs" / "learning_rate=0.001" / f"s{s}" for s in (0, 1)]
    for rd in runs:  # what `train` writes
        for f in ("model.zip", "config.yml", "summary.json", "evaluations.npz", "final_eval.json", "eval_curve.png"):
            assert (rd / f).exists(), rd / f
    sums = [json.loads((rd / "summary.json").read_text()) for rd in runs]
    assert [s["seed"] for s in sums] == [0, 1] and all(s["timesteps"] >= 256 for s in sums)
    v = res.summary["variants"][0]
    rates = [s["final_success_rate"] for s in sums]
    walls = [s["wall_time_s"] for s in sums]
    assert v["success"]["mean"] == pytest.approx(np.mean(rates)) and v["success"]["std"] == pytest.approx(np.std(rates, ddof=1))
    assert v["wall_time_s"]["mean"] == pytest.approx(np.mean(walls))
    rows = list(csv.DictReader(open(tmp_path / "sw" / "summary.csv")))
    assert len(rows) == 1 and rows[0]["finished"] == "2" and float(rows[0]["learning_rate"]) == 1e-3
    assert (tmp_path / "sw" / "learning_curves.png").stat().st_size > 0 and "| `learning_rate=0.001` | 2 / 2" in (tmp_path / "sw" / "SUMMARY.md").read_text()
    # the trial's config is the config entry with the grid value, a valid rl-zoo3 entry
    saved = yaml.safe_load((runs[0] / "config.yml").read_text())["Unicycle-v0"]
    assert saved["learning_rate"] == 1e-3 and saved["n_steps"] == 64
    # the same sweep again: restored, nothing retrained
    mtimes = [(rd / "model.zip").stat().st_mtime_ns for rd in runs]
    res2 = sweep("Unicycle-v0", "ppo", [0, 1], {"learning_rate": [1e-3]}, out=tmp_path / "sw", config=cfg, eval_freq=128,
                 eval_episodes=10, final_eval_episodes=10, checkpoint_freq=128, verbose=0)
    assert not res2.errors and [(rd / "model.zip").stat().st_mtime_ns for rd in runs] == mtimes
    with pytest.raises(ValueError, match="different sweep"):
        sweep("Unicycle-v0", "ppo", [0, 1, 2], {"learning_rate": [1e-3]}, out=tmp_path / "sw", config=cfg, verbose=0)


@pytest.mark.slow
def test_interrupted_sweep_resumes(tmp_path):
    """SIGINT to the sweep driver after its first trial finished; the same command again
    restores the Tune experiment, keeps the finished trial and completes the others."""
    pytest.importorskip("stable_baselines3")
    cfg = tmp_path / "ppo.yml"
    cfg.write_text(yaml.safe_dump({"Unicycle-v0": {**TINY_PPO, "n_timesteps": 512}}))
    out = tmp_path / "sw"
    args = ["sweep", "Unicycle-v0", "--algo", "ppo", "--seeds", "0-2", "--config", str(cfg), "--out", str(out),
            "--eval-freq", "128", "--eval-episodes", "10", "--final-eval-episodes", "10", "--checkpoint-freq", "128", "--quiet"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    p = _cli(args, env, tmp_path)
    try:
        deadline = time.time() + 600
        while time.time() < deadline and not list(out.glob("runs/base/s*/summary.json")):
            if p.poll() is not None:
                pytest.fail(f"the sweep ended before it could be interrupted: {p.stderr.read()[-3000:]}")
            time.sleep(0.2)
        p.send_signal(signal.SIGINT)
        p.wait(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    finished = {f.parent.name: f.stat().st_mtime_ns for f in out.glob("runs/base/s*/model.zip") if (f.parent / "summary.json").exists()}
    assert 1 <= len(finished) < 3, "the interruption must land mid-sweep"
    r = _cli(args, env, tmp_path)
    stdout, stderr = r.communicate(timeout=1200)
    assert r.returncode == 0, stderr[-3000:]
    assert all((out / "runs" / "base" / n / "model.zip").stat().st_mtime_ns == t for n, t in finished.items())
    assert len(list(out.glob("runs/base/s*/summary.json"))) == 3
    assert '"finished": 3' in stdout
