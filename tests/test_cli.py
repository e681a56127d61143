"""The command line: `list` (table and JSON) and `rollout` (plot and video)."""

import json
import subprocess
import sys

import numpy as np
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
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image as mpimg

    img = mpimg.imread(out)  # decodes: the figure is 10 x 4.2 in at 110 dpi
    assert img.shape[:2] == (462, 1100) and img.shape[2] in (3, 4)
    rgb = img[..., :3]
    assert rgb.std() > 0.05  # drawn, not a blank canvas
    # the path (tab:orange, #ff7f0e) and the error curve (tab:red, #d62728) are drawn
    for color in ((1.0, 0.498, 0.055), (0.839, 0.153, 0.157)):
        assert np.sum(np.all(np.abs(rgb - color) < 0.03, axis=-1)) > 50, color


def test_rollout_video(tmp_path):
    pytest.importorskip("moviepy")
    out = tmp_path / "out.mp4"
    assert main(["rollout", "Unicycle-v0", "--agent", "zero", "--steps", "10", "--seed", "4", "--video", str(out)]) == 0
    from moviepy import VideoFileClip

    clip = VideoFileClip(str(out))
    try:
        frames = list(clip.iter_frames())
        assert clip.fps == 20  # 1 / dt
    finally:
        clip.close()
    assert len(frames) == 11  # the reset frame and one per step
    assert frames[0].shape == (512, 512, 3)  # the env's render_size
    import gymnasium as gym

    env = gym.make("Unicycle-v0", render_mode="rgb_array")
    env.reset(seed=4)
    first = env.render().astype(float)
    # zero input: the unicycle stays put, every frame shows the start (up to the codec's loss)
    for f in (frames[0], frames[-1]):
        assert np.mean(np.abs(f.astype(float) - first)) < 4.0


def test_unknown_agent_is_a_clear_error(capsys):
    assert main(["rollout", "Unicycle-v0", "--agent", "nope", "--steps", "2"]) == 2
    assert "unknown agent" in capsys.readouterr().err


def test_console_script_entry_point():
    out = subprocess.run([sys.executable, "-m", "nonholonomic_envs.cli", "list"], capture_output=True, text=True, check=True)
    assert "Unicycle-v0" in out.stdout


def test_rollout_state_goal_and_env_kwargs_on_other_envs(capsys):
    """--state/--goal/--env-kwargs reach gym.make and reset on CarLike-v0 and NTrailer-v0:
    with zero input nothing moves, so the final error is the start's error, computed here
    (goal heading 0: the goal frame is the world frame)."""
    assert main(["rollout", "CarLike-v0", "--agent", "zero", "--steps", "4", "--env-kwargs", "dt=0.1", "drive=front",
                 "--state", "1.0,2.0,0.3,0.2", "--goal", "0.5,0.5,0.0,0.0"]) == 0
    out = capsys.readouterr().out
    assert "4 steps, t = 0.40 s" in out  # dt = 0.1 was passed
    assert f"final error {np.linalg.norm([0.5, 1.5, 0.3, 0.2]):.4g}," in out
    assert main(["rollout", "NTrailer-v0", "--agent", "zero", "--steps", "3", "--env-kwargs", "n_trailers=1",
                 "--state", "1.0,2.0,0.3,0.2,0.1", "--goal", "0,0,0,0,0"]) == 0
    out = capsys.readouterr().out
    assert "3 steps, t = 0.15 s" in out and f"final error {np.linalg.norm([1.0, 2.0, 0.3, 0.2, 0.1]):.4g}," in out
    # a state of the default N = 2 trailers (6 numbers) is refused for n_trailers=1; a bad kwarg too
    assert main(["rollout", "NTrailer-v0", "--agent", "zero", "--steps", "3", "--env-kwargs", "n_trailers=1",
                 "--state", "1.0,2.0,0.3,0.2,0.1,0.0"]) == 2
    assert "state must have shape (5,)" in capsys.readouterr().err
    assert main(["rollout", "CarLike-v0", "--agent", "zero", "--steps", "2", "--env-kwargs", "drive=sideways"]) == 2
    assert "drive" in capsys.readouterr().err
