"""The command line: `list` (table and JSON) and `rollout` (plot and video)."""

import json
import subprocess
import sys

import pytest

from nonholonomic_envs.cli import main
from nonholonomic_envs.envs.registry import ENVS


def test_list_table(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for e in ENVS:
        assert e.id in out


def test_list_json(capsys):
    assert main(["list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    ids = {r["id"] for r in rows}
    assert ids == {e.id for e in ENVS}
    uni = next(r for r in rows if r["id"] == "Unicycle-v0")
    assert (uni["n"], uni["m"], uni["order"]) == (3, 2, 1)


def test_rollout_writes_plot(tmp_path, capsys):
    out = tmp_path / "out.png"
    assert main(["rollout", "Unicycle-v0", "--agent", "random", "--seed", "3", "--steps", "50", "--plot", str(out)]) == 0
    assert out.exists() and out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_rollout_video(tmp_path):
    pytest.importorskip("moviepy")
    out = tmp_path / "out.mp4"
    assert main(["rollout", "Unicycle-v0", "--agent", "zero", "--steps", "10", "--video", str(out)]) == 0
    assert out.exists() and out.stat().st_size > 1000


def test_unknown_agent_is_a_clear_error(capsys):
    assert main(["rollout", "Unicycle-v0", "--agent", "nope", "--steps", "2"]) == 2
    assert "unknown agent" in capsys.readouterr().err


def test_console_script_entry_point():
    out = subprocess.run([sys.executable, "-m", "nonholonomic_envs.cli", "list"], capture_output=True, text=True, check=True)
    assert "Unicycle-v0" in out.stdout
