"""Ray stays optional: the default install never imports it, and `--ray` / `sweep` say how to
install it when it is missing or name the address that cannot be reached."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from baselines.cli import main

ROOT = Path(__file__).resolve().parents[2]

NO_RAY = r'''
import sys, tempfile, yaml
from pathlib import Path
import nonholonomic_envs, baselines, baselines.agents, baselines.leaderboard.runner, baselines.leaderboard.report
import baselines.classical, baselines.sb3.train, baselines.sb3.sweep, baselines.leaderboard.distributed
from baselines.cli import main
tmp = Path(tempfile.mkdtemp())
data = yaml.safe_load((Path(sys.argv[1]) / "configs" / "leaderboard.yaml").read_text())
data["episodes"] = 0
data["envs"]["Unicycle-v0"]["horizon"] = 5
(tmp / "lb.yaml").write_text(yaml.safe_dump(data))
for argv in (["list"], ["agents", "--env", "Unicycle-v0"], ["analyze", "CarLike-v0"],
             ["rollout", "Unicycle-v0", "--agent", "polar", "--steps", "3"],
             ["leaderboard", "--config", str(tmp / "lb.yaml"), "--envs", "Unicycle-v0", "--agents", "polar", "zero",
              "--suite", "nominal", "--out", str(tmp / "lb"), "--no-plots", "--no-progress"]):
    assert main(argv) == 0, argv
    assert "ray" not in sys.modules, argv
print("no ray")
'''


def test_default_install_never_imports_ray():
    r = subprocess.run([sys.executable, "-c", NO_RAY, str(ROOT)], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0 and r.stdout.strip().endswith("no ray"), r.stdout[-2000:] + r.stderr[-3000:]


def _args(tmp_path: Path) -> list[str]:
    data = yaml.safe_load((ROOT / "configs" / "leaderboard.yaml").read_text())
    data["episodes"] = 0
    data["envs"]["Unicycle-v0"]["horizon"] = 5
    cfg = tmp_path / "lb.yaml"
    cfg.write_text(yaml.safe_dump(data))
    return ["leaderboard", "--config", str(cfg), "--envs", "Unicycle-v0", "--agents", "zero", "--suite", "nominal",
            "--no-plots", "--no-progress", "--out", str(tmp_path / "o")]


def test_missing_ray_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError, as when it is not installed
    assert main(_args(tmp_path) + ["--ray"]) == 2
    assert 'pip install -e ".[distributed]"' in capsys.readouterr().err
    assert main(["sweep", "Unicycle-v0", "--algo", "ppo", "--seeds", "0", "--out", str(tmp_path / "sw")]) == 2
    assert 'pip install -e ".[distributed]"' in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and not (tmp_path / "sw").exists()  # refused before any work


def test_unreachable_or_malformed_address_is_a_clear_error(tmp_path, capsys):
    pytest.importorskip("ray", reason='Ray is not installed (pip install -e ".[distributed]")')
    import ray

    if ray.is_initialized():  # an existing connection would be used instead of the address
        ray.shutdown()
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert main(_args(tmp_path) + ["--ray", f"127.0.0.1:{port}"]) == 2
    err = capsys.readouterr().err
    assert f"cannot reach a Ray cluster at '127.0.0.1:{port}'" in err and "ray start --head" in err
    assert main(_args(tmp_path) + ["--ray", "nonsense"]) == 2
    assert "HOST:PORT" in capsys.readouterr().err
