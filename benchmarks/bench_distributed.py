"""Benchmark: the default leaderboard run serially and with `--ray`, in the same run, and a
scaling estimate for more CPUs from the measured per-cell times.

    python benchmarks/bench_distributed.py [--envs ID ...] [--agents NAME ...] [--suite NAME ...]
                                           [--episodes N] [--config FILE] [--plugin MODULE ...]
                                           [--ray ADDRESS] [--order serial-first|ray-first]

Runs `nonholonomic-envs leaderboard --force --no-plots` (every cell recomputed, nothing reused)
twice, each in a fresh process into its own temporary directory: serially, and with `--ray`
(a new local Ray instance with this machine's CPUs, started inside the timed run; or
`--ray ADDRESS` to use a running cluster). Reports
* both wall times (of the whole process: Ray start, worker imports, planning and the report
  included) and their ratio serial / ray;
* that both runs give the same leaderboard.csv in every column but the timings;
* the per-cell wall times each cell recorded (`wall_time` in leaderboard.csv) and their sums;
* a scaling *estimate* for P CPUs: the cells are independent, so the evaluation part of a run
  is a list schedule of the measured serial per-cell times on P workers (longest cell first;
  never shorter than the longest cell, the critical path), plus the fixed part of the
  measured `--ray` run (its wall time minus the same schedule of its own cell times on the
  CPUs it had), assumed not to grow with P. It is an estimate: it ignores per-node worker
  start-up growing with the node count, the driver's per-cell overhead and contention.
Results go to benchmarks/results/distributed.json. Without options: the default run (the
shipped config, classical and learned agents).
"""

from __future__ import annotations

import argparse
import csv
import heapq
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.common import machine_info, save  # noqa: E402

TIMES = ("wall_time", "cpu_time")
CPUS = (1, 2, 4, 8, 16, 32, 64, 128)


def list_schedule(times: list[float], workers: int) -> float:
    """Makespan of the cells on `workers` identical workers, longest cell first (LPT)."""
    loads = [0.0] * max(1, workers)
    heapq.heapify(loads)
    for t in sorted(times, reverse=True):
        heapq.heappush(loads, heapq.heappop(loads) + t)
    return max(loads)


def run(cmd: list[str], env: dict[str, str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr[-4000:]}")
    return wall, r.stdout.strip().splitlines()[-1]


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", nargs="+", default=None)
    ap.add_argument("--agents", nargs="+", default=None)
    ap.add_argument("--suite", nargs="+", default=None)
    ap.add_argument("--episodes", type=int, default=None)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--plugin", nargs="+", default=[])
    ap.add_argument("--ray", default="", metavar="ADDRESS", help="a running cluster (default: a new local instance per run)")
    ap.add_argument("--order", choices=("serial-first", "ray-first"), default="serial-first")
    ap.add_argument("--name", default="distributed", help="results file name (benchmarks/results/NAME.json)")
    args = ap.parse_args()

    sel: list[str] = []
    for flag, value in (("--envs", args.envs), ("--agents", args.agents), ("--suite", args.suite), ("--plugin", args.plugin or None)):
        if value:
            sel += [flag, *value]
    if args.episodes is not None:
        sel += ["--episodes", str(args.episodes)]
    if args.config is not None:
        sel += ["--config", str(args.config)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}
    base = [sys.executable, "-m", "baselines.cli", "leaderboard", "--force", "--no-plots", "--no-progress", *sel]
    ray_flag = ["--ray"] + ([args.ray] if args.ray else [])
    info = machine_info()
    with tempfile.TemporaryDirectory(prefix="bench_distributed_") as tmp:
        out = {"serial": Path(tmp) / "serial", "ray": Path(tmp) / "ray"}
        cmds = {"serial": base + ["--out", str(out["serial"])], "ray": base + ["--out", str(out["ray"])] + ray_flag}
        order = ["serial", "ray"] if args.order == "serial-first" else ["ray", "serial"]
        walls, lines = {}, {}
        for kind in order:
            print(f"{kind}: {' '.join(cmds[kind][1:])}", flush=True)
            walls[kind], lines[kind] = run(cmds[kind], env)
            print(f"  {walls[kind]:.1f} s: {lines[kind]}", flush=True)
        rows = {k: read_csv(out[k] / "leaderboard.csv") for k in out}
        strip = lambda rs: [{c: v for c, v in r.items() if c not in TIMES} for r in rs]  # noqa: E731
        identical = strip(rows["serial"]) == strip(rows["ray"])
        cell = {k: [float(r["wall_time"]) for r in rows[k]] for k in rows}
        if args.ray:
            probe = subprocess.run([sys.executable, "-c", "import ray,sys; ray.init(address=sys.argv[1], logging_level='ERROR'); "
                                    "print(int(ray.cluster_resources().get('CPU', 1)))", args.ray],
                                   env=env, capture_output=True, text=True)
            ray_cpus = int(probe.stdout.strip().splitlines()[-1])
        else:
            ray_cpus = os.cpu_count() or 1
    serial_cells = cell["serial"]
    fixed_ray = walls["ray"] - list_schedule(cell["ray"], ray_cpus)
    estimate = {}
    for p in CPUS:
        evaluation = list_schedule(serial_cells, p)
        estimate[p] = {"evaluation_s": evaluation, "wall_s": fixed_ray + evaluation, "speedup_vs_serial": walls["serial"] / (fixed_ray + evaluation)}
    longest = max(serial_cells)
    which = rows["serial"][serial_cells.index(longest)]
    payload = {
        "command_serial": " ".join(cmds["serial"][1:]).replace(str(out["serial"]), "TMP/serial"),
        "command_ray": " ".join(cmds["ray"][1:]).replace(str(out["ray"]), "TMP/ray"),
        "order": order, "cells": len(serial_cells), "ray_cpus": ray_cpus,
        "wall_serial_s": walls["serial"], "wall_ray_s": walls["ray"], "ratio_serial_over_ray": walls["serial"] / walls["ray"],
        "cli_summary": lines, "csv_identical_except_timings": identical,
        "cell_wall_sum_serial_s": sum(serial_cells), "cell_wall_sum_ray_s": sum(cell["ray"]),
        "cell_wall_max_serial_s": longest, "longest_cell": f"{which['env_id']} {which['agent']} {which['suite']}",
        "fixed_part_ray_s": fixed_ray, "fixed_part_serial_s": walls["serial"] - sum(serial_cells),
        "estimate_by_cpus": estimate,
        "estimate_limit_s": fixed_ray + longest,
        "machine": info,
    }
    path = save(args.name, payload)
    print(f"\n{len(serial_cells)} cells; serial {walls['serial']:.1f} s, --ray ({ray_cpus} CPUs) {walls['ray']:.1f} s: "
          f"ratio serial/ray = {payload['ratio_serial_over_ray']:.2f}; CSVs identical except timings: {identical}")
    print(f"per-cell wall times: sum {sum(serial_cells):.1f} s serial, {sum(cell['ray']):.1f} s in the Ray workers; "
          f"longest cell {longest:.2f} s ({payload['longest_cell']}); fixed part of the --ray run {fixed_ray:.1f} s")
    print("scaling estimate (fixed part + longest-first schedule of the serial cell times; an estimate, not a measurement):")
    print("  CPUs   evaluation [s]   wall [s]   speed-up vs serial")
    for p, e in estimate.items():
        print(f"  {p:4d}   {e['evaluation_s']:14.1f}   {e['wall_s']:8.1f}   {e['speedup_vs_serial']:8.2f}")
    print(f"  limit (critical path = longest cell): {payload['estimate_limit_s']:.1f} s")
    print(f"wrote {path}")
    if not identical:
        raise SystemExit("the serial and the --ray leaderboard.csv differ")


if __name__ == "__main__":
    main()
