"""`nonholonomic-envs reproduce --out DIR [--fast]`: the chapter's case studies (section 7.8).

Every number is measured by running the registered agents in the registered envs
(`gym.make`, `make_agent`, `env.step`); nothing is copied from the chapter. Writes the
figures and DIR/reproduce.json. Sections:

* unicycle (section 7.8.2 / 7.8.4, Figs. 7.9-7.11, 7.13-7.14): cases I q0 = (-1, 3, pi/3) and
  II q0 = (1, 3, pi/3) to the origin with the open-loop `sinusoidal`, `piecewise`,
  `polynomial` steering and the `samson` (time-varying) and `hybrid` feedback. JSON keys
  unicycle.<case>.<method>.{final_error, path_length, duration, peak_u, success}.
  path_length is the exact arc length of the zero-order-hold flow, sum |v_k| dt.

Sections whose env is not registered in this installation are listed under "skipped".
--fast uses dt = 0.05 and a 20 s feedback horizon (for the test suite); the default run
uses dt = 0.01 and 60 s.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

UNICYCLE_CASES = {"I": (-1.0, 3.0, math.pi / 3), "II": (1.0, 3.0, math.pi / 3)}
UNICYCLE_OPEN_LOOP = ("sinusoidal", "piecewise", "polynomial")
UNICYCLE_FEEDBACK = ("samson", "hybrid")
FIGURE_OF = {"sinusoidal": "7.9", "piecewise": "7.10", "polynomial": "7.11", "samson": "7.13", "hybrid": "7.14"}
TITLE_OF = {
    "sinusoidal": "sinusoidal open-loop control",
    "piecewise": "piecewise-constant open-loop control",
    "polynomial": "polynomial open-loop control",
    "samson": "time-varying feedback (Samson-type)",
    "hybrid": "hybrid feedback",
}


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("reproduce", help="regenerate the chapter's case studies (section 7.8): figures + reproduce.json")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--fast", action="store_true", help="coarser dt and shorter horizons (a quick check)")
    p.add_argument("--only", nargs="*", default=None, help="sections to run (default: all available)")
    return p


# ----- running agents ------------------------------------------------------------------------
def rollout(env_id: str, agent_name: str, q0, steps: int, env_kwargs: dict | None = None, goal=None) -> dict[str, np.ndarray]:
    """Run `agent_name` in a fresh `env_id` from q0 for exactly `steps` steps (no early end)."""
    import nonholonomic_envs  # noqa: F401
    from baselines.agents import make_agent

    kw = {"terminate_on_success": False, **(env_kwargs or {})}
    env = gym.make(env_id, max_episode_steps=steps, **kw)
    try:
        agent = make_agent(agent_name, env)
        options = {"state": list(q0)}
        if goal is not None:
            options["goal"] = list(goal)
        obs, info = env.reset(seed=0, options=options)
        u = env.unwrapped
        qs, ts, errs, acts = [u.state.copy()], [0.0], [info["error"]], []
        start = True
        for _ in range(steps):
            a, _ = agent.predict(obs[None], episode_start=np.array([start]), deterministic=True)
            start = False
            obs, _, term, trunc, info = env.step(a[0])
            acts.append(np.clip(np.asarray(a[0], dtype=float), -u.u_max, u.u_max))
            qs.append(u.state.copy()); ts.append(u.t); errs.append(info["error"])
            if term or trunc:
                break
        return {"q": np.asarray(qs), "t": np.asarray(ts), "error": np.asarray(errs), "u": np.asarray(acts),
                "dt": u.dt, "success": bool(info["is_success"]), "agent": agent}
    finally:
        env.close()


# ----- unicycle ---------------------------------------------------------------------------------
def _draw_unicycle(ax, q, size=0.18, **kw):
    x, y, th = q
    pts = np.array([[size, 0.0], [-0.6 * size, 0.45 * size], [-0.6 * size, -0.45 * size]])
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    p = pts @ R.T + [x, y]
    ax.fill(p[:, 0], p[:, 1], **kw)


def reproduce_unicycle(out: Path, fast: bool) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = 0.05 if fast else 0.01
    horizon_fb = 20.0 if fast else 60.0
    res: dict[str, Any] = {"dt": dt, "feedback_horizon": horizon_fb, "goal": [0.0, 0.0, 0.0],
                           "cases": {k: list(v) for k, v in UNICYCLE_CASES.items()}}
    trajs: dict[tuple[str, str], dict] = {}
    for case, q0 in UNICYCLE_CASES.items():
        res[case] = {}
        for method in UNICYCLE_OPEN_LOOP + UNICYCLE_FEEDBACK:
            if method in UNICYCLE_OPEN_LOOP:
                # the plan is made at the first step: run long enough for any time scaling
                probe = rollout("Unicycle-v0", method, q0, 1, {"dt": dt})
                k_plan = probe["agent"].plans[0].shape[0]
                steps = k_plan + int(round(1.0 / dt))
            else:
                steps = int(round(horizon_fb / dt))
            tr = rollout("Unicycle-v0", method, q0, steps, {"dt": dt})
            trajs[(case, method)] = tr
            path_length = float(np.sum(np.abs(tr["u"][:, 0])) * dt)
            res[case][method] = {
                "final_error": float(tr["error"][-1]),
                "path_length": path_length,
                "duration": float(tr["t"][-1]),
                "peak_u": np.max(np.abs(tr["u"]), axis=0).tolist(),
                "success": tr["success"],
            }
            if method in UNICYCLE_OPEN_LOOP:
                res[case][method]["plan_steps"] = int(tr["agent"].plans[0].shape[0])
                res[case][method]["time_scale"] = float(tr["agent"].scales[0])
            else:
                res[case][method]["error_at_20s"] = float(tr["error"][min(len(tr["error"]) - 1, int(round(20.0 / dt)))])

    out.mkdir(parents=True, exist_ok=True)
    figures = []
    for method in UNICYCLE_OPEN_LOOP + UNICYCLE_FEEDBACK:
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
        for ax, case in zip(axes, UNICYCLE_CASES):
            tr = trajs[(case, method)]
            q = tr["q"]
            ax.plot(q[:, 0], q[:, 1], "-", color="tab:orange", lw=1.5)
            idx = np.linspace(0, len(q) - 1, 13).astype(int)
            for i in idx:
                _draw_unicycle(ax, q[i], color="tab:blue", alpha=0.55)
            _draw_unicycle(ax, q[0], color="tab:blue")
            _draw_unicycle(ax, [0.0, 0.0, 0.0], color="tab:green")
            ax.plot(0, 0, "*", color="tab:green", ms=12)
            r = res[case][method]
            ax.set_title(f"case {case}: q0 = ({q[0, 0]:g}, {q[0, 1]:g}, pi/3)\n"
                         f"final |e| = {r['final_error']:.2g}, path length {r['path_length']:.2f} m", fontsize=9)
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(alpha=0.3)
            ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]")
        fig.suptitle(f"Unicycle, {TITLE_OF[method]} (cf. chapter Fig. {FIGURE_OF[method]}), agent `{method}`, dt = {dt:g} s")
        fig.tight_layout()
        f = out / f"unicycle_{method}.png"
        fig.savefig(f, dpi=100)
        plt.close(fig)
        figures.append(f.name)

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, case in zip(axes, UNICYCLE_CASES):
        for method in UNICYCLE_OPEN_LOOP + UNICYCLE_FEEDBACK:
            tr = trajs[(case, method)]
            ax.semilogy(tr["t"], np.maximum(tr["error"], 1e-12), label=method, lw=1.3)
        ax.set_title(f"case {case}")
        ax.set_xlabel("t [s]"); ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("|e| (goal-frame error norm)")
    axes[1].legend(fontsize=8)
    fig.suptitle(f"Unicycle: error vs time, open loop and feedback (dt = {dt:g} s)")
    fig.tight_layout()
    f = out / "unicycle_error.png"
    fig.savefig(f, dpi=100)
    plt.close(fig)
    figures.append(f.name)
    res["figures"] = figures
    return res


SECTIONS: dict[str, tuple[str, Callable[[Path, bool], dict]]] = {
    "unicycle": ("Unicycle-v0", reproduce_unicycle),
}


def reproduce(out: Path, fast: bool = False, only: list[str] | None = None) -> dict[str, Any]:
    import nonholonomic_envs  # noqa: F401

    names = list(SECTIONS) if not only else only
    unknown = [s for s in names if s not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown section(s) {unknown}; available: {list(SECTIONS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data: dict[str, Any] = {"fast": bool(fast), "skipped": {}}
    for name in names:
        env_id, fn = SECTIONS[name]
        if env_id not in gym.registry:
            data["skipped"][name] = f"{env_id} is not registered in this installation"
            continue
        data[name] = fn(out, fast)
    (out / "reproduce.json").write_text(json.dumps(data, indent=2))
    return data


def _summary(data: dict) -> list[str]:
    lines = []
    uni = data.get("unicycle")
    if uni:
        for case in UNICYCLE_CASES:
            for method, r in uni[case].items():
                lines.append(f"unicycle case {case:<2} {method:<11} final error {r['final_error']:.3g}  path length {r['path_length']:.3f} m")
    for k, v in data.get("skipped", {}).items():
        lines.append(f"skipped {k}: {v}")
    return lines


def run(args: argparse.Namespace) -> int:
    data = reproduce(args.out, fast=args.fast, only=args.only)
    for line in _summary(data):
        print(line)
    print(f"wrote {Path(args.out) / 'reproduce.json'}")
    return 0
