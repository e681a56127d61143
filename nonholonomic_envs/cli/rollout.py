"""`nonholonomic-envs rollout ENV_ID --agent NAME`: run one episode, plot it, optionally film it.

The command needs no agent registry: `run(args, make_agent)` takes the function that builds
agent NAME for the env (`baselines.cli.rollout` passes `baselines.agents.make_agent`). Without
one, as in `python -m nonholonomic_envs.cli`, `--agent` takes the two inputs that need no
agent, `zero` and `random` (the same inputs as the baselines agents of those names).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from nonholonomic_envs.cli.common import parse_kwargs


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("rollout", help="run an agent for one episode; plot and/or film it")
    p.add_argument("env_id")
    p.add_argument("--agent", default="random", help="agent name (see `nonholonomic-envs agents`)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=None, help="number of steps (default: the registered limit)")
    p.add_argument("--plot", type=Path, default=None, help="write a PNG with the path and the error vs time")
    p.add_argument("--video", type=Path, default=None, help="write an MP4 (needs the `video` extra)")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="K=V", help="keyword arguments for gym.make")
    p.add_argument("--state", type=str, default=None, help="start configuration, comma separated")
    p.add_argument("--goal", type=str, default=None, help="goal configuration, comma separated")
    return p


def run_episode(env, agent, *, seed: int, steps: int | None, options: dict | None = None, frames: list | None = None) -> dict:
    """Roll `agent` in `env` for up to `steps` steps; return the recorded trajectory."""
    obs, info = env.reset(seed=seed, options=options)
    u = env.unwrapped
    limit = steps if steps is not None else (env.spec.max_episode_steps if env.spec and env.spec.max_episode_steps else 400)
    qs, ts, errs, acts, trail = [u.state.copy()], [u.t], [info["error"]], [], [u.active_drawer.trail_point(u.system, u.q)]
    succ = [info["is_success"]]
    if frames is not None:
        frames.append(env.render())
    start = True
    for _ in range(limit):
        a, _ = agent.predict(obs[None], episode_start=np.array([start]), deterministic=True)
        start = False
        obs, r, term, trunc, info = env.step(a[0])
        qs.append(u.state.copy()); ts.append(u.t); errs.append(info["error"]); acts.append(np.asarray(a[0], dtype=float))
        succ.append(info["is_success"])
        trail.append(u.active_drawer.trail_point(u.system, u.q))
        if frames is not None:
            frames.append(env.render())
        if term or trunc:
            break
    return {
        "q": np.asarray(qs), "t": np.asarray(ts), "error": np.asarray(errs), "u": np.asarray(acts),
        "trail": np.asarray(trail), "goal": u.goal.copy(), "goal_point": u.active_drawer.trail_point(u.system, u.goal),
        "is_success": np.asarray(succ),
    }


def plot_episode(traj: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4.2))
    p = traj["trail"]
    ax1.plot(p[:, 0], p[:, 1], "-", color="tab:orange", lw=1.6, label="path")
    ax1.plot(p[0, 0], p[0, 1], "o", color="tab:blue", label="start")
    ax1.plot(traj["goal_point"][0], traj["goal_point"][1], "*", color="tab:green", ms=14, label="goal")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_xlabel("x [m]"); ax1.set_ylabel("y [m]"); ax1.grid(alpha=0.3); ax1.legend(loc="best", fontsize=8)
    ax1.set_title("Cartesian path")
    ax2.semilogy(traj["t"], np.maximum(traj["error"], 1e-12), color="tab:red")
    ax2.set_xlabel("t [s]"); ax2.set_ylabel("|e| (goal-frame error norm)"); ax2.grid(alpha=0.3, which="both")
    ax2.set_title("error vs time")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _floats(text: str | None):
    return None if text is None else [float(v) for v in text.split(",")]


class PlainInputs:
    """`zero` (u = 0) or `random` (uniform in [-u_max, u_max] from a generator seeded 0) with
    an agent's batched `predict`: the inputs of a rollout without an agent registry."""

    NAMES = ("zero", "random")

    def __init__(self, name: str, env: Any) -> None:
        if name not in self.NAMES:
            raise ValueError(
                f"unknown agent {name!r} without the baselines package: rollout has only {', '.join(self.NAMES)} here; the registered "
                f"agents (`nonholonomic-envs agents`) need baselines: run `nonholonomic-envs rollout ... --agent {name}` or "
                "`python -m baselines.cli rollout ...`"
            )
        u = env.unwrapped
        self.name = name
        self.u_max = np.asarray(u.u_max, dtype=float).copy()
        self.m = int(u.system.m)
        self.rng = np.random.default_rng(0)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        b = len(observation)
        if self.name == "zero":
            u = np.zeros((b, self.m))
        else:
            u = self.rng.uniform(-self.u_max, self.u_max, size=(b, self.m))
        return np.clip(u, -self.u_max, self.u_max).astype(np.float32), state


def run(args: argparse.Namespace, make_agent: Callable[[str, Any], Any] | None = None) -> int:
    kwargs = parse_kwargs(args.env_kwargs)
    env = gym.make(args.env_id, render_mode="rgb_array" if args.video else None, **kwargs)
    agent = (make_agent or PlainInputs)(args.agent, env)
    options = {}
    if args.state:
        options["state"] = _floats(args.state)
    if args.goal:
        options["goal"] = _floats(args.goal)
    frames: list | None = [] if args.video else None
    traj = run_episode(env, agent, seed=args.seed, steps=args.steps, options=options or None, frames=frames)
    env.close()
    final = traj["error"][-1]
    print(f"{args.env_id} agent={args.agent} seed={args.seed}: {len(traj['t']) - 1} steps, t = {traj['t'][-1]:.2f} s, "
          f"final error {final:.4g}, success {bool(traj['is_success'][-1])}")
    if args.plot:
        plot_episode(traj, args.plot, f"{args.env_id} - agent {args.agent} - seed {args.seed}")
        print(f"wrote {args.plot}")
    if args.video:
        write_video(frames, args.video, fps=int(round(1.0 / env.unwrapped.dt)))
        print(f"wrote {args.video}")
    return 0


def write_video(frames: list, path: Path, fps: int) -> None:
    try:
        from moviepy import ImageSequenceClip  # moviepy >= 2
    except ImportError:  # pragma: no cover - moviepy 1.x layout
        try:
            from moviepy.editor import ImageSequenceClip
        except ImportError as exc:
            raise ValueError("--video needs moviepy: pip install 'nonholonomic-envs[video]'") from exc
    path.parent.mkdir(parents=True, exist_ok=True)
    clip = ImageSequenceClip([np.asarray(f) for f in frames], fps=fps)
    # the writer emits int(duration * fps) frames, and len(frames) / fps * fps can round
    # below len(frames) (11 frames at 20 fps gave 10): half a frame more keeps every frame
    pad = (len(frames) + 0.5) / fps
    clip = clip.with_duration(pad) if hasattr(clip, "with_duration") else clip.set_duration(pad)
    clip.write_videofile(str(path), codec="libx264", audio=False, logger=None)
