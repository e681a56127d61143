"""Leaderboard output: `leaderboard.csv`, `LEADERBOARD.md` and the plots, from finished cells.

Ranking (per env and suite): success rate at the nominal tolerance (higher first), then the
median final error, then the median time to enter and stay within the nominal tolerance
(lower first). Classical and learned agents are ranked in the same table, side by side.
"""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Iterable

from baselines.leaderboard.runner import CellResult
from baselines.leaderboard.suites import CellSpec

__all__ = ["CSV_COLUMNS", "write_csv", "write_markdown", "write_plots", "write_report", "rank", "readme_excerpt", "format_number"]

#: The CSV schema: one row per env x agent x suite (tests check it).
CSV_COLUMNS = (
    "env_id",
    "agent",
    "kind",
    "suite",
    "episodes",
    "success_rate",
    "success_rate_coarse",
    "success_rate_fine",
    "final_error_median",
    "final_error_p90",
    "time_to_tol_median",
    "effort_mean",
    "path_length_mean",
    "reversals_mean",
    "peak_input",
    "constraint_residual_max",
    "saturation_frac",
    "ended_early",
    "initial_error_median",
    "horizon_s",
    "wall_time",
    "cpu_time",
    "status",
    "obs_variant",
    "suite_hash",
    "agent_version",
)


def _atomic_write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
    os.replace(tmp, path)


def format_number(x: Any, digits: int = 3) -> str:
    """Compact numbers for tables: 3 significant digits, inf as '>T' (never reached)."""
    if x is None or x == "":
        return "—"
    x = float(x)
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞"
    if x == 0:
        return "0"
    if abs(x) >= 1e4 or abs(x) < 1e-3:
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


def rank(cells: Iterable[CellResult]) -> list[CellResult]:
    """Cells sorted best first (see the module docstring); failed cells last."""

    def key(c: CellResult):
        if not c.ok:
            return (1, 0.0, math.inf, math.inf, c.agent)
        r = c.row
        return (0, -r["success_rate"], r["final_error_median"], r["time_to_tol_median"], c.agent)

    return sorted(cells, key=key)


def csv_rows(cells: Iterable[CellResult]) -> list[dict[str, Any]]:
    rows = []
    for c in cells:
        r = {k: "" for k in CSV_COLUMNS}
        r.update({k: v for k, v in c.row.items() if k in r})
        r.update(env_id=c.env_id, agent=c.agent, kind=c.payload.get("kind", ""), suite=c.suite, status=c.payload.get("status", ""),
                 obs_variant=c.payload.get("obs_variant", ""), suite_hash=c.suite_hash[:16], agent_version=c.agent_version)
        rows.append(r)
    return rows


def write_csv(cells: Iterable[CellResult], path: Path) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(CSV_COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in csv_rows(cells):
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    _atomic_write_text(path, buf.getvalue())


# ----- markdown ---------------------------------------------------------------------------
def _vec(v: Iterable[float]) -> str:
    return "(" + ", ".join(format_number(x, 4) for x in v) + ")"


def _suite_definition(spec: CellSpec) -> list[str]:
    named = [(nm, s, g) for nm, s, g in zip(spec.names, spec.starts, spec.goals) if not nm.startswith("random ")]
    n_random = spec.episodes - len(named)
    lines = [
        f"- **Episodes**: {spec.episodes} — "
        + (", ".join(f"{nm}: {_vec(s)} → {_vec(g)}" for nm, s, g in named) + "; " if named else "")
        + f"{n_random} random starts/goals from the env's own distributions (seeded, identical for every agent and suite).",
        f"- **Horizon**: {spec.horizon} steps × dt = {spec.dt:g} s = {spec.horizon * spec.dt:g} s, no early termination; "
        f"**input bounds** u_max = {_vec(spec.u_max)} (the same for every agent); env kwargs: "
        + (", ".join(f"`{k}={v}`" for k, v in spec.env_kwargs.items()) or "registered defaults") + ".",
        "- **Tolerances** (|linear error|₂ < pos and max |angle error| < ang, at the horizon): "
        + ", ".join(f"{t.name} pos {t.pos:g} m / ang {t.ang:g} rad" for t in spec.tolerances) + ".",
    ]
    if spec.observation_variants:
        lines.append("- **Observation variants** for agents that need them (observation options only): "
                     + ", ".join("`" + ", ".join(f"{k}={v}" for k, v in v.items()) + "`" for v in spec.observation_variants) + ".")
    return lines


_MAIN_COLS = (
    ("success", "success_rate", "pct"),
    ("coarse", "success_rate_coarse", "pct"),
    ("fine", "success_rate_fine", "pct"),
    ("final err. median", "final_error_median", "num"),
    ("final err. p90", "final_error_p90", "num"),
    ("time to tol. [s]", "time_to_tol_median", "num"),
    ("effort ∫|u|²dt", "effort_mean", "num"),
    ("path [m]", "path_length_mean", "num"),
    ("reversals", "reversals_mean", "num"),
    ("peak |u|", "peak_input", "num"),
    ("constr. resid.", "constraint_residual_max", "num"),
    ("wall [s]", "wall_time", "num"),
)


def _cell_value(c: CellResult, field: str, fmt: str) -> str:
    v = c.row.get(field)
    if v is None:
        return "—"
    if fmt == "pct":
        return f"{100 * v:.0f} %"
    return format_number(v)


def _agent_label(c: CellResult) -> str:
    v = c.payload.get("obs_variant")
    return f"`{c.agent}`" + (f" ({v})" if v else "")


def suite_table(cells: list[CellResult]) -> list[str]:
    out = ["| rank | agent | kind | " + " | ".join(h for h, _, _ in _MAIN_COLS) + " |",
           "|---:|---|---|" + "---:|" * len(_MAIN_COLS)]
    for i, c in enumerate(rank(cells), 1):
        if not c.ok:
            msg = c.payload.get("message", "").splitlines()[0][:80] if c.payload.get("message") else "error"
            out.append(f"| — | {_agent_label(c)} | {c.payload.get('kind', '')} | agent failed: {msg} |" + " |" * (len(_MAIN_COLS) - 1))
            continue
        out.append(f"| {i} | {_agent_label(c)} | {c.payload.get('kind', '')} | " + " | ".join(_cell_value(c, f, fmt) for _, f, fmt in _MAIN_COLS) + " |")
    return out


def robustness_table(by_suite: dict[str, list[CellResult]], suites: list[str]) -> list[str]:
    agents: dict[str, CellResult] = {}
    for s in suites:
        for c in by_suite.get(s, []):
            agents.setdefault(c.agent, c)
    first = by_suite.get(suites[0], [])
    order = [c.agent for c in rank(first)] + sorted(a for a in agents if a not in {c.agent for c in first})
    out = ["| agent | kind | " + " | ".join(suites) + " |", "|---|---|" + "---|" * len(suites)]
    for a in order:
        vals = []
        for s in suites:
            c = next((x for x in by_suite.get(s, []) if x.agent == a), None)
            if c is None:
                vals.append("—")
            elif not c.ok:
                vals.append("failed")
            else:
                vals.append(f"{100 * c.row['success_rate']:.0f} % / {format_number(c.row['final_error_median'])}")
        out.append(f"| `{a}` | {agents[a].payload.get('kind', '')} | " + " | ".join(vals) + " |")
    return out


def write_markdown(cells: list[CellResult], specs: dict[tuple[str, str], CellSpec], path: Path, plots: dict[str, list[str]] | None = None,
                   command: str = "nonholonomic-envs leaderboard") -> str:
    """LEADERBOARD.md: per env, the suite definition, the ranked tables and the plots."""
    envs = list(dict.fromkeys(c.env_id for c in cells))
    suites = list(dict.fromkeys(c.suite for c in cells))
    lines = [
        "# Leaderboard",
        "",
        f"Generated by `{command}` from the suites in `configs/leaderboard.yaml`. Every number below",
        "was computed by that run (or by an earlier run whose cell is still valid: same suite",
        "definition hash, same agent version). Agents see only observations and the env's",
        "documented constants; every agent of an env gets the same starts, goals, input bounds,",
        "horizon, tolerances and perturbation draws.",
        "",
        "Metrics (per episode, then aggregated over the suite's episodes): **success** = fraction",
        "within the tolerance at the horizon (nominal; coarse and fine also shown); **final err.** =",
        "|e|₂ of the goal-frame error at the horizon (∞ if the episode ended early: out of bounds,",
        "singular, numerical fault); **time to tol.** = median time from which the error stays within",
        "the nominal tolerance (∞ when fewer than half the episodes get there); **effort** = mean",
        "∫|u|²dt of the agent's (clipped) input; **path** = mean length of the path of the drawn",
        "reference point; **reversals** = mean number of sign changes of the driving velocity",
        "(cusps; |v| ≤ 10⁻³ u_max counts as stopped); **peak |u|** = max |u|₂; **constr. resid.** =",
        "max |A(q)ᵀ q̇| on the realised motion (finite differences at step midpoints: 0 up to",
        "O(dt²) for a motion that respects the constraints); **wall** = wall time of the cell.",
        "Ranking: success, then median final error, then time to tolerance.",
        "",
        "Suites:",
        "",
    ]
    sdesc = {}
    for c in cells:
        sdesc.setdefault(c.suite, c.payload.get("suite_description", ""))
    for s in suites:
        lines.append(f"- `{s}`: {sdesc[s]}")
    lines.append("")
    for env_id in envs:
        env_cells = [c for c in cells if c.env_id == env_id]
        by_suite = {s: [c for c in env_cells if c.suite == s] for s in suites}
        spec0 = specs.get((env_id, suites[0])) or next(specs[(env_id, s)] for s in suites if (env_id, s) in specs)
        lines += [f"## {env_id}", ""] + _suite_definition(spec0)
        descs = {c.agent: (c.payload.get("kind", ""), c.payload.get("description", "")) for c in env_cells}
        lines.append("- **Agents**: " + "; ".join(f"`{a}` ({k}): {d}" for a, (k, d) in descs.items()) + ".")
        ref = next((c for c in env_cells if c.ok), None)
        if ref is not None:
            lines.append(f"- **No-control reference**: the median initial error is {format_number(ref.row['initial_error_median'])}.")
        lines.append("")
        for s in suites:
            if not by_suite[s]:
                continue
            spec = specs.get((env_id, s))
            pert = by_suite[s][0].payload.get("perturbation", "none")
            lines += [f"### {env_id} — suite `{s}`", ""]
            if pert != "none":
                lines += [f"Perturbation: {pert}.", ""]
            lines += suite_table(by_suite[s]) + [""]
            if spec is not None and spec.episodes != spec0.episodes:
                lines += [f"({spec.episodes} episodes)", ""]
        if len([s for s in suites if by_suite[s]]) > 1:
            lines += [f"### {env_id} — robustness (success at the nominal tolerance / median final error)", ""]
            lines += robustness_table(by_suite, [s for s in suites if by_suite[s]]) + [""]
        for p in (plots or {}).get(env_id, []):
            lines += [f"![{Path(p).stem}]({p})", ""]
    text = "\n".join(lines).rstrip() + "\n"
    _atomic_write_text(path, text)
    return text


#: Envs whose full ranked and robustness tables the README excerpt shows (the others get one
#: overview row each; LEADERBOARD.md always has everything).
EXCERPT_DETAIL_ENVS = ("Unicycle-v0",)


def _best(cells: list[CellResult], kind: str) -> CellResult | None:
    ranked = [c for c in rank(cells) if c.ok and c.payload.get("kind") == kind]
    return ranked[0] if ranked else None


def _best_label(c: CellResult | None) -> str:
    if c is None:
        return "—"
    return f"{_agent_label(c)} {100 * c.row['success_rate']:.0f} % / {format_number(c.row['final_error_median'])}"


def overview_table(cells: list[CellResult], suite: str = "nominal") -> list[str]:
    """One row per env: the best classical and the best learned agent on `suite`, and the
    feedback that keeps most of its success under the robustness suites (mean success rate
    over every other suite, at the nominal tolerance)."""
    out = ["| env | episodes × horizon | agents | best classical | best learned | most robust (mean success, other suites) |",
           "|---|---|---:|---|---|---|"]
    for env_id in dict.fromkeys(c.env_id for c in cells):
        sel = [c for c in cells if c.env_id == env_id and c.suite == suite]
        if not sel:
            continue
        others = [c for c in cells if c.env_id == env_id and c.suite != suite and c.ok and c.payload.get("kind") != "builtin"]
        robust = "—"
        if others:
            mean = {}
            for a in dict.fromkeys(c.agent for c in others):
                rates = [c.row["success_rate"] for c in others if c.agent == a]
                mean[a] = sum(rates) / len(rates)
            a = max(sorted(mean), key=lambda k: mean[k])
            robust = f"`{a}` {100 * mean[a]:.0f} %"
        out.append(f"| {env_id} | {sel[0].row.get('episodes', '?')} × {format_number(sel[0].row.get('horizon_s'))} s | "
                   f"{len({c.agent for c in sel})} | {_best_label(_best(sel, 'classical'))} | {_best_label(_best(sel, 'learned'))} | {robust} |")
    return out


def readme_excerpt(cells: list[CellResult], suite: str = "nominal", plots_prefix: str = "leaderboard/",
                   plot_paths: dict[str, list[str]] | None = None, command: str = "nonholonomic-envs leaderboard",
                   detail_envs: Iterable[str] = EXCERPT_DETAIL_ENVS) -> str:
    """A short summary for the README (EXCERPT.md): an overview row per env (success at the
    nominal tolerance / median final error of the best classical and learned agents), then
    for `detail_envs` the ranked table of `suite` (main columns) and the robustness matrix,
    and links to every env's plots."""
    cols = (("success", "success_rate", "pct"), ("final err. median", "final_error_median", "num"),
            ("time to tol. [s]", "time_to_tol_median", "num"), ("effort", "effort_mean", "num"),
            ("reversals", "reversals_mean", "num"))
    if not cells:
        return ""
    detail_envs = tuple(detail_envs)
    lines = [f"Suite `{suite}`, success at the nominal tolerance / median final error:", ""]
    lines += overview_table(cells, suite)
    lines.append("")
    suites = list(dict.fromkeys([suite, *(c.suite for c in cells)]))
    for env_id in dict.fromkeys(c.env_id for c in cells):
        sel = [c for c in cells if c.env_id == env_id and c.suite == suite]
        if not sel or env_id not in detail_envs:
            continue
        lines += [f"**{env_id}**, suite `{suite}` ({sel[0].row.get('episodes', '?')} episodes, "
                  f"{format_number(sel[0].row.get('horizon_s'))} s):", "",
                  "| rank | agent | kind | " + " | ".join(h for h, _, _ in cols) + " |",
                  "|---:|---|---|" + "---:|" * len(cols)]
        for i, c in enumerate(rank(sel), 1):
            if c.ok:
                lines.append(f"| {i} | {_agent_label(c)} | {c.payload.get('kind', '')} | " + " | ".join(_cell_value(c, f, fmt) for _, f, fmt in cols) + " |")
        by_suite = {s: [c for c in cells if c.env_id == env_id and c.suite == s] for s in suites}
        present = [s for s in suites if by_suite[s]]
        if len(present) > 1:
            lines += ["", f"Robustness on {env_id} (success at the nominal tolerance / median final error):", ""]
            lines += robustness_table(by_suite, present)
        lines.append("")
    links = [f"[{Path(p).stem}]({plots_prefix}{p})" for env_id in dict.fromkeys(c.env_id for c in cells)
             for p in (plot_paths or {}).get(env_id, [])]
    if links:
        lines += ["Plots: " + ", ".join(links) + ".", ""]
    lines += [f"Generated by `{command}`; every env, suite and metric: [{plots_prefix}LEADERBOARD.md]({plots_prefix}LEADERBOARD.md).", ""]
    return "\n".join(lines)


# ----- plots --------------------------------------------------------------------------------
_KIND_STYLE = {"classical": "-", "learned": "--", "builtin": ":"}


def _colors(names: list[str]) -> dict[str, Any]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if len(names) <= 10 else "tab20"]
    return {a: cmap(i % cmap.N) for i, a in enumerate(names)}


def plot_errors(env_id: str, cells: list[CellResult], suites: list[str], path: Path, tol: float | None = None) -> None:
    """Median |e| vs time (log scale) per agent, one panel per suite, 10-90 % band on nominal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.ticker import LogLocator, NullLocator

    suites = [s for s in suites if any(c.suite == s and c.ok for c in cells)]
    agents = list(dict.fromkeys(c.agent for c in rank([c for c in cells if c.suite == suites[0]])))
    agents += [a for a in dict.fromkeys(c.agent for c in cells) if a not in agents]
    col = _colors(agents)
    ncol = min(3, len(suites))
    nrow = math.ceil(len(suites) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 3.9 * nrow), squeeze=False, sharey=True)
    for ax, s in zip(axes.ravel(), suites):
        for a in agents:
            c = next((x for x in cells if x.suite == s and x.agent == a and x.ok), None)
            if c is None:
                continue
            cv = c.payload["curves"]
            t = np.asarray(cv["t"])
            ls = _KIND_STYLE.get(c.payload.get("kind"), "-")
            ax.semilogy(t, np.maximum(cv["p50"], 1e-12), ls, color=col[a], lw=1.6, label=f"{a} ({c.payload.get('kind')})")
            if s == suites[0]:
                ax.fill_between(t, np.maximum(cv["p10"], 1e-12), np.maximum(cv["p90"], 1e-12), color=col[a], alpha=0.12, lw=0)
        if tol is not None:
            ax.axhline(tol, color="k", lw=0.8, ls=":")
        ax.set_title(f"suite {s}", fontsize=10)
        ax.set_xlabel("t [s]")
        # major decades only: log minor ticks on many panels dominate the drawing time
        ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=8))
        ax.yaxis.set_minor_locator(NullLocator())
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("|e| median (band: 10-90 %)")
    for ax in axes.ravel()[len(suites):]:
        ax.axis("off")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(6, max(1, len(labels))), fontsize=8, frameon=False)
    fig.suptitle(f"{env_id}: goal-frame error vs time (solid classical, dashed learned, dotted builtin)", fontsize=11)
    # fixed margins (tight_layout costs seconds per figure)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.9 - 0.02 * (nrow - 1), bottom=0.12 + 0.03 * (len(labels) // 6) + 0.02 * (nrow - 1),
                        wspace=0.08, hspace=0.35)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_trajectories(env_id: str, cells: list[CellResult], path: Path, suites: tuple[str, str] = ("nominal", "start_perturbed")) -> None:
    """One panel per agent: paths of the named cases and a few random episodes (nominal suite,
    solid) and the same episodes under the perturbed-start suite (dashed) if it was run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    main = [c for c in cells if c.suite == suites[0] and c.ok] or [c for c in cells if c.ok]
    if not main:
        return
    main = rank(main)
    ncol = min(4, len(main))
    nrow = math.ceil(len(main) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.0 * ncol, 3.8 * nrow), squeeze=False)
    first = main[0].payload["trajectories"]
    col = _colors([tr["name"] for tr in first])
    for ax, c in zip(axes.ravel(), main):
        pert = next((x for x in cells if x.suite == suites[1] and x.agent == c.agent and x.ok), None)
        for tr in c.payload["trajectories"]:
            p = np.asarray(tr["points"])
            ax.plot(p[:, 0], p[:, 1], "-", color=col.get(tr["name"]), lw=1.3, label=tr["name"])
            ax.plot(p[0, 0], p[0, 1], "o", color=col.get(tr["name"]), ms=4)
            ax.plot(tr["goal"][0], tr["goal"][1], "*", color="k", ms=8)
        if pert is not None:
            for tr in pert.payload["trajectories"]:
                p = np.asarray(tr["points"])
                ax.plot(p[:, 0], p[:, 1], "--", color=col.get(tr["name"]), lw=0.9, alpha=0.8)
        ok = sum(tr["success"] for tr in c.payload["trajectories"])
        ax.set_title(f"{c.agent} ({c.payload.get('kind')}): {ok}/{len(c.payload['trajectories'])} shown succeed", fontsize=9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    for ax in axes.ravel()[len(main):]:
        ax.axis("off")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(6, len(labels)), fontsize=8, frameon=False)
    extra = f"; dashed: suite {suites[1]}" if any(c.suite == suites[1] for c in cells) else ""
    fig.suptitle(f"{env_id}: paths (solid: suite {suites[0]}{extra}; o start, * goal)", fontsize=11)
    fig.subplots_adjust(left=0.06, right=0.98, top=0.86 if nrow == 1 else 0.92, bottom=0.2 if nrow == 1 else 0.1, wspace=0.3, hspace=0.35)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_plots(cells: list[CellResult], specs: dict[tuple[str, str], CellSpec], out: Path) -> dict[str, list[str]]:
    """Per env: `plots/<env>_error.png` and `plots/<env>_trajectories.png`; returns the paths
    relative to `out`, per env."""
    suites = list(dict.fromkeys(c.suite for c in cells))
    result: dict[str, list[str]] = {}
    for env_id in dict.fromkeys(c.env_id for c in cells):
        env_cells = [c for c in cells if c.env_id == env_id]
        if not any(c.ok for c in env_cells):
            continue
        spec = next((specs[(env_id, s)] for s in suites if (env_id, s) in specs), None)
        tol = spec.tolerance("nominal").pos if spec is not None else None
        name = env_id.replace("/", "_")
        e_path = out / "plots" / f"{name}_error.png"
        t_path = out / "plots" / f"{name}_trajectories.png"
        plot_errors(env_id, env_cells, suites, e_path, tol)
        plot_trajectories(env_id, env_cells, t_path)
        result[env_id] = [str(p.relative_to(out)) for p in (e_path, t_path) if p.exists()]
    return result


def write_report(cells: list[CellResult], specs: dict[tuple[str, str], CellSpec], out: str | Path, plots: bool = True,
                 command: str = "nonholonomic-envs leaderboard") -> dict[str, Path]:
    """Write leaderboard.csv, LEADERBOARD.md and (optionally) the plots into `out`."""
    out = Path(out)
    write_csv(cells, out / "leaderboard.csv")
    plot_paths = write_plots(cells, specs, out) if plots else {}
    write_markdown(cells, specs, out / "LEADERBOARD.md", plot_paths, command)
    _atomic_write_text(out / "EXCERPT.md", readme_excerpt(cells, plots_prefix=f"{out.name}/", plot_paths=plot_paths, command=command))
    return {"csv": out / "leaderboard.csv", "markdown": out / "LEADERBOARD.md", "excerpt": out / "EXCERPT.md"}
