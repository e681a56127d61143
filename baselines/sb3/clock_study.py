"""The Brockett study: do static and time-varying (clock) learned policies converge, or chatter?

Brockett's theorem (section 7.8, Proposition 3) rules out a smooth static feedback u = alpha(q)
that makes the goal an asymptotically stable equilibrium of a driftless nonholonomic system
(the unicycle, the chained form). A deterministic MLP policy of the goal-frame error is such
a smooth static feedback. With `clock=True` it also sees [sin(w t), cos(w t)] and is a smooth
*time-varying* feedback u = alpha(q, t), which the theorem does not forbid (Samson's and
Pomet's laws of section 7.8.3 are of this kind).

For each group of models (static, clock; several seeds each) every deterministic policy runs
the zoo's fixed evaluation set (episode k from reset(seed=1_000_000 + k)) with
`terminate_on_success=False` for twice the env's horizon H, and the study records per episode:

* the error |e|_2 at H and at 2 H, and its minimum and maximum over [H, 2 H] (infinite after
  an episode ended early, out of bounds);
* whether it is inside the env's tolerance (its own success test) at H and at 2 H, and the
  share of [H, 2 H] spent inside;
* the motion reversals (sign changes of the driving input u1 outside a deadband of 1e-3
  u_max, `baselines.leaderboard.metrics.motion_reversals`), over [0, H] and over [H, 2 H];
* the mean |u / u_max|_2 over [H, 2 H]: zero for a policy that has come to rest.

A policy that converges has a smaller error at 2 H than at H and stops reversing; one that
chatters keeps its error at about the same level and keeps reversing in the second horizon.

    python -m baselines.sb3.clock_study ENV_ID --static DIR [DIR ...] --clock DIR [DIR ...] --out OUT_DIR

Each DIR is a zoo model directory (model.zip, config.yml, optional vecnormalize.pkl). Writes
OUT_DIR/<ENV_ID>.json and OUT_DIR/<ENV_ID>.png (median error vs time per policy, and the
reversals per episode over the second horizon).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.leaderboard.metrics import motion_reversals
from baselines.sb3.agent import LearnedAgent
from baselines.sb3.train import _stack, eval_seeds

__all__ = ["rollout", "summarize", "study"]


def _load(model_dir: Path, env_id: str) -> tuple[LearnedAgent, dict[str, Any]]:
    summary = json.loads((model_dir / "summary.json").read_text())
    vn = model_dir / "vecnormalize.pkl"
    agent = LearnedAgent.from_files(model_dir / "model.zip", model_dir / "config.yml", vn if vn.exists() else None, env_id=env_id,
                                    algo=summary["algo"])
    hp = agent.read_config(model_dir / "config.yml", env_id)
    return agent, dict(hp.get("env_kwargs") or {})


def rollout(agent: LearnedAgent, env_id: str, env_kwargs: dict[str, Any], n_episodes: int, steps: int) -> dict[str, np.ndarray]:
    """The deterministic policy on the fixed set for `steps` steps, never ending on success:
    error (n, steps + 1), inside the tolerance (n, steps + 1), inputs (n, steps, m), alive (n, steps + 1)."""
    import nonholonomic_envs  # noqa: F401

    kw = {**env_kwargs, "terminate_on_success": False}
    envs = [gym.make(env_id, max_episode_steps=steps, **kw) for _ in range(n_episodes)]
    obs, infos = zip(*(e.reset(seed=s) for e, s in zip(envs, eval_seeds(n_episodes))))
    obs = list(obs)
    m = envs[0].action_space.shape[0]
    err = np.full((n_episodes, steps + 1), np.nan)
    inside = np.zeros((n_episodes, steps + 1), dtype=bool)
    alive = np.zeros((n_episodes, steps + 1), dtype=bool)
    u = np.zeros((n_episodes, steps, m))
    for i, e in enumerate(envs):
        err[i, 0] = float(np.linalg.norm(e.unwrapped.task.error(e.unwrapped.q, e.unwrapped.goal)))
        inside[i, 0] = bool(infos[i].get("is_success", False))
    alive[:, 0] = True
    agent.reset()
    for k in range(steps):
        idx = np.flatnonzero(alive[:, k])
        if idx.size == 0:
            break
        actions = np.asarray(agent.predict(_stack([obs[i] for i in idx]), deterministic=True)[0], dtype=float)
        for j, i in enumerate(idx):
            o, _, term, trunc, info = envs[i].step(actions[j])
            obs[i] = o
            u[i, k] = envs[i].unwrapped.clip_action(actions[j])
            err[i, k + 1] = float(info["error"])
            inside[i, k + 1] = bool(info["is_success"])
            alive[i, k + 1] = not term  # an episode ends early only out of bounds or on a fault
    for e in envs:
        e.close()
    u_max = np.asarray(envs[0].unwrapped.u_max, dtype=float)
    return {"error": err, "inside": inside, "u": u, "alive": alive, "u_max": u_max}


def summarize(r: dict[str, np.ndarray], horizon: int) -> dict[str, Any]:
    """Per-episode figures at H and 2 H (module docstring) and their medians / rates."""
    H = horizon
    inside, u, alive, u_max = r["inside"], r["u"], r["alive"], r["u_max"]
    # an episode that ended early (out of bounds, a fault) has no error afterwards: infinite,
    # so it counts as far from the goal in every median
    err = np.where(alive, r["error"], np.inf)
    v = u[..., 0]
    dead = 1e-3 * u_max[0]
    rev_first = motion_reversals(v[:, :H], dead)
    rev_second = motion_reversals(v[:, H:], dead)
    ok = alive[:, -1]
    second = err[:, H:]
    activity = np.mean(np.linalg.norm(u[:, H:] / u_max, axis=-1), axis=-1)
    per = {
        "error_at_H": err[:, H], "error_at_2H": err[:, -1], "min_error_H_2H": np.min(second, axis=-1),
        "max_error_H_2H": np.max(second, axis=-1), "inside_at_H": inside[:, H], "inside_at_2H": inside[:, -1],
        "share_inside_H_2H": np.mean(inside[:, H:], axis=-1), "reversals_0_H": rev_first, "reversals_H_2H": rev_second,
        "input_activity_H_2H": activity, "alive_at_2H": ok,
    }
    with np.errstate(invalid="ignore"):  # inf / inf for an episode that ended before H: NaN, left out
        ratio = per["error_at_2H"] / np.maximum(per["error_at_H"], 1e-12)
    return {
        "episodes": int(len(err)), "ended_early": int((~ok).sum()),
        "success_at_H": float(np.mean(per["inside_at_H"])), "success_at_2H": float(np.mean(per["inside_at_2H"])),
        "median_error_at_H": float(np.median(per["error_at_H"])), "median_error_at_2H": float(np.median(per["error_at_2H"])),
        "median_error_ratio_2H_over_H": float(np.nanmedian(ratio)) if np.isfinite(ratio).any() else float("nan"),
        "share_error_decreased_2x": float(np.mean(ratio < 0.5)),
        "median_share_inside_H_2H": float(np.median(per["share_inside_H_2H"])),
        "mean_reversals_0_H": float(np.mean(rev_first)), "mean_reversals_H_2H": float(np.mean(rev_second)),
        "share_reversing_H_2H": float(np.mean(rev_second > 0)),
        "median_input_activity_H_2H": float(np.median(activity)),
        "per_episode": {k: _json_list(val) for k, val in per.items()},
        "median_error_curve": _json_list(np.median(err, axis=0)),
    }


def _json_list(values: np.ndarray) -> list:
    """A list for JSON: non-finite floats (an episode that ended early) as null."""
    v = np.asarray(values)
    if v.dtype.kind != "f":
        return v.tolist()
    return [float(x) if np.isfinite(x) else None for x in v]


def study(env_id: str, groups: dict[str, list[Path]], n_episodes: int = 100) -> dict[str, Any]:
    spec = gym.spec(env_id)
    H = int(spec.max_episode_steps)
    out: dict[str, Any] = {"env_id": env_id, "horizon": H, "steps": 2 * H, "eval_set": f"reset(seed=1_000_000 + k), k < {n_episodes}",
                           "policy": "deterministic (mean action)", "groups": {}}
    for group, dirs in groups.items():
        rows = []
        for d in dirs:
            agent, kw = _load(d, env_id)
            s = summarize(rollout(agent, env_id, kw, n_episodes, 2 * H), H)
            summary = json.loads((d / "summary.json").read_text())
            s.update({"model": d.name, "seed": summary.get("seed"), "timesteps": summary.get("timesteps"), "env_kwargs": kw})
            rows.append(s)
            print(f"{env_id} {group} {d.name}: success H {s['success_at_H']:.2f} 2H {s['success_at_2H']:.2f}, median error "
                  f"{s['median_error_at_H']:.4f} -> {s['median_error_at_2H']:.4f}, reversals {s['mean_reversals_0_H']:.1f} / "
                  f"{s['mean_reversals_H_2H']:.1f}, activity {s['median_input_activity_H_2H']:.3f}", flush=True)
        keys = ("success_at_H", "success_at_2H", "median_error_at_H", "median_error_at_2H", "median_error_ratio_2H_over_H",
                "mean_reversals_H_2H", "median_input_activity_H_2H")
        agg = {k: {"mean": float(np.mean([r[k] for r in rows])), "std": float(np.std([r[k] for r in rows], ddof=1)) if len(rows) > 1 else 0.0}
               for k in keys}
        out["groups"][group] = {"models": rows, "over_seeds": agg}
    return out


def plot(res: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    H = res["horizon"]
    dt = float(gym.make(res["env_id"]).unwrapped.dt)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.2))
    colors = {"static": "tab:blue", "clock": "tab:orange"}
    for group, g in res["groups"].items():
        for j, r in enumerate(g["models"]):
            curve = np.array([np.nan if c is None else c for c in r["median_error_curve"]], dtype=float)
            t = np.arange(len(curve)) * dt
            a1.semilogy(t, np.maximum(curve, 1e-6), color=colors.get(group), lw=1.2, alpha=0.9,
                        label=group if j == 0 else None)
            rev = np.sort(r["per_episode"]["reversals_H_2H"])
            a2.plot(rev, np.linspace(0, 1, len(rev)), color=colors.get(group), lw=1.2, label=group if j == 0 else None)
    a1.axvline(H * dt, color="k", lw=0.8, ls=":")
    a1.set(xlabel="t [s]", ylabel="median |e|_2 over the fixed set", title=f"{res['env_id']}: error to 2 H (dotted: H)")
    a1.legend()
    a2.set(xlabel="motion reversals in [H, 2 H]", ylabel="fraction of episodes", title="reversals in the second horizon (CDF)")
    a2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    import torch

    torch.set_num_threads(1)
    p = argparse.ArgumentParser(prog="python -m baselines.sb3.clock_study", description=__doc__.split("\n\n")[0])
    p.add_argument("env_id")
    p.add_argument("--static", type=Path, nargs="+", required=True, help="zoo model directories of static policies")
    p.add_argument("--clock", type=Path, nargs="+", required=True, help="zoo model directories of clock policies")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", type=Path, required=True, help="directory for <ENV_ID>.json and <ENV_ID>.png")
    a = p.parse_args(argv)
    res = study(a.env_id, {"static": a.static, "clock": a.clock}, a.episodes)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / f"{a.env_id}.json").write_text(json.dumps(res, indent=1) + "\n")
    plot(res, a.out / f"{a.env_id}.png")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
