"""The Brockett experiment for imitation: cloned policies against the laws they clone.

Brockett's condition (Proposition 3 of §7.8) rules out a smooth static feedback u = alpha(q)
stabilizing the unicycle (7.26) to a point. `polar` (Aicardi et al. 1995) escapes it by being
discontinuous at the goal, `hybrid` (static far, time-varying near, chapter ref. [70]) by
depending on time. A behaviour-cloned MLP of the observation is smooth and static; given the
clock features (`clock=True`, sin/cos of t) it is smooth but time-varying, which the condition
does not forbid.

For every leaderboard suite, each agent runs on the suite's episodes for twice the suite's
horizon; the leaderboard's metrics (`runner.cell_metrics`) are taken at the horizon T (the
rollout's first T steps are exactly the leaderboard's cell: the suite's random draws are made
in the same order, the longer noise arrays extend the shorter ones) and at 2T. A policy that
converges keeps improving from T to 2T; one that only holds the goal by chattering does not.

    python -m baselines.datasets.brockett [--out docs/experiments/brockett_imitation]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["AGENTS", "study", "plot", "main"]

#: (agent, observation variant): the experts, their clones, and TD3+BC on the polar data
AGENTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("polar", {}),
    ("bc-polar", {}),
    ("td3bc-polar", {}),
    ("hybrid", {"clock": True}),
    ("bc-hybrid", {"clock": True}),
)
METRICS = ("success_rate", "success_rate_coarse", "final_error_median", "final_error_p90", "reversals_mean", "effort_mean")


def study(env_id: str = "Unicycle-v0", suites: list[str] | None = None, episodes: int | None = None,
          factor: int = 2, agents=AGENTS) -> dict[str, Any]:
    from baselines.agents import make_agent
    from baselines.leaderboard.runner import Rollout, agent_constants, cell_metrics, rollout
    from baselines.leaderboard.suites import load_config, make_env, resolve

    cfg = load_config()
    out: dict[str, Any] = {"env_id": env_id, "factor": factor, "rows": [], "curves": {}}
    for suite in suites or cfg.suite_names:
        spec = resolve(cfg, env_id, suite, episodes)
        long = dataclasses.replace(spec, horizon=factor * spec.horizon)
        T = spec.horizon
        for name, variant in agents:
            env = make_env(env_id, {**spec.env_kwargs, **variant})
            try:
                agent = make_agent(name, agent_constants(env, long))
                ro = rollout(env, agent, long)
                head = Rollout(t=ro.t[: T + 1], q=ro.q[:, : T + 1], e=ro.e[:, : T + 1], u=ro.u[:, :T],
                               alive=ro.alive[:, : T + 1], end_reason=ro.end_reason)
                at_t, _ = cell_metrics(env, spec, head)
                at_2t, extra = cell_metrics(env, long, ro)
            finally:
                env.close()
            out["rows"].append({"suite": suite, "agent": name, "variant": variant, "episodes": spec.episodes,
                                "horizon_s": T * spec.dt,
                                "at_T": {k: at_t[k] for k in METRICS}, "at_2T": {k: at_2t[k] for k in METRICS}})
            if suite == "nominal":
                out["curves"][name] = extra["curves"]
    return out


def table(result: dict[str, Any]) -> str:
    T = result["rows"][0]["horizon_s"]
    lines = [f"| suite | agent | success at T = {T:g} s | at 2T | median final error at T | at 2T | "
             f"reversals to T | to 2T |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in result["rows"]:
        a, b = r["at_T"], r["at_2T"]
        lines.append(f"| {r['suite']} | `{r['agent']}`{' (clock)' if r['variant'].get('clock') else ''} | "
                     f"{100 * a['success_rate']:.0f} % | {100 * b['success_rate']:.0f} % | {a['final_error_median']:.3g} | "
                     f"{b['final_error_median']:.3g} | {a['reversals_mean']:.3g} | {b['reversals_mean']:.3g} |")
    return "\n".join(lines)


def plot(result: dict[str, Any], out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, ax = plt.subplots(figsize=(7, 4))
    T = result["rows"][0]["horizon_s"]
    for name, c in result["curves"].items():
        ax.semilogy(c["t"], np.maximum(c["p50"], 1e-12), label=name)
    ax.axvline(T, color="k", lw=0.8, ls=":")
    ax.set_xlabel("t [s] (dotted: the leaderboard's horizon T)")
    ax.set_ylabel("median |error|")
    ax.set_title(f"{result['env_id']}, suite nominal: experts and their clones over 2T")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / "error_vs_time.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    suites = list(dict.fromkeys(r["suite"] for r in result["rows"]))
    names = list(dict.fromkeys(r["agent"] for r in result["rows"]))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    w = 0.8 / len(names)
    for ax, key in zip(axes, ("at_T", "at_2T")):
        for j, name in enumerate(names):
            vals = [next(r[key]["success_rate"] for r in result["rows"] if r["suite"] == s and r["agent"] == name) for s in suites]
            ax.bar(np.arange(len(suites)) + j * w, 100 * np.asarray(vals), w, label=name)
        ax.set_xticks(np.arange(len(suites)) + 0.4 - w / 2, suites, rotation=20, fontsize=8)
        ax.set_title(f"success at the nominal tolerance, {'T' if key == 'at_T' else '2T'}")
    axes[0].set_ylabel("%")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / "success_by_suite.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.datasets.brockett")
    p.add_argument("--out", type=Path, default=Path("docs/experiments/brockett_imitation"))
    p.add_argument("--env", default="Unicycle-v0")
    p.add_argument("--episodes", type=int, default=None)
    args = p.parse_args(argv)
    result = study(args.env, episodes=args.episodes)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "result.json").write_text(json.dumps(result, indent=1) + "\n")
    plot(result, args.out)
    text = table(result)
    (args.out / "table.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
