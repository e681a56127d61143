"""Shared helpers of the benchmark scripts: machine description and interleaved timing.

The machine is shared (2 cores, other processes running), so absolute rates drift by 2-3x
within minutes. Every benchmark therefore times its candidate and its Gymnasium reference
in alternating short rounds and reports the *median of the per-round ratios*, which is what
RESULTS.md quotes; the absolute rates printed beside them are medians too.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Callable

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

RESULTS_DIR = Path(__file__).resolve().parent / "results"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict:
    import gymnasium
    import numpy

    info = {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "python": sys.version.split()[0],
        "numpy": numpy.__version__,
        "gymnasium": gymnasium.__version__,
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
        "OPENBLAS_L2_SIZE": os.environ.get("OPENBLAS_L2_SIZE"),
    }
    try:
        import threadpoolctl

        info["blas"] = [
            {k: p.get(k) for k in ("internal_api", "version", "architecture", "num_threads")}
            for p in threadpoolctl.threadpool_info()
        ]
    except ImportError:
        info["blas"] = "threadpoolctl not installed"
    for mod in ("stable_baselines3", "torch"):
        try:
            info[mod] = __import__(mod).__version__
        except ImportError:
            pass
    return info


def rate(fn: Callable[[], int], min_time: float) -> float:
    """Run fn (returns the number of frames it produced) until min_time has passed; frames/s."""
    frames = 0
    t0 = time.perf_counter()
    while True:
        frames += fn()
        dt = time.perf_counter() - t0
        if dt >= min_time:
            return frames / dt


def interleaved(candidate: Callable[[], int], reference: Callable[[], int], rounds: int, min_time: float) -> dict:
    """Alternate candidate/reference rounds; medians of the rates and of the per-round ratios."""
    cand, ref, ratios = [], [], []
    for r in range(rounds):
        # alternate which goes first, so a load change between the two halves averages out
        if r % 2 == 0:
            a = rate(candidate, min_time)
            b = rate(reference, min_time)
        else:
            b = rate(reference, min_time)
            a = rate(candidate, min_time)
        cand.append(a)
        ref.append(b)
        ratios.append(a / b)
    return {
        "candidate_per_s": statistics.median(cand),
        "reference_per_s": statistics.median(ref),
        "ratio": statistics.median(ratios),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
        "rounds": rounds,
    }


def save(name: str, payload: dict) -> Path:
    RESULTS_DIR.mkdir(exist_ok=True)
    path = RESULTS_DIR / f"{name}.json"
    path.write_text(json.dumps(payload, indent=2, default=str) + "\n")
    return path
