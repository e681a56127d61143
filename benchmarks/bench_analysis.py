"""Benchmark and study of the analysis toolkit (`nonholonomic_envs.analysis`).

    python benchmarks/bench_analysis.py            # timing (target: N-trailer with 3 trailers in < 2 s)
    python benchmarks/bench_analysis.py --study    # + maximum degree of nonholonomy of (7.28), N = 1..3
    python benchmarks/bench_analysis.py --symbolic # + the symbolic-lambdify alternative, for reference

Timing: the growth vector of `NTrailer-v0` with n_trailers=3 at one configuration (n = 7,
brackets up to length 6), through the public `analyze(system, at=q)` (which also computes the
generic ranks at 3 random points and samples the regularity near q at 6 more points, i.e.
10 filtrations) and through one bare `filtration_at` call. Cold = first call in the
process (includes sympy's construction of the model and the jet tables); warm = median of
repeats.

Study: the degree of nonholonomy at a configuration is the smallest i with
dim Delta_i(q) = n (section 7.4; at irregular points it exceeds the generic n - 1). The
chapter conjectures (section 7.5.1) that the maximum over q for (7.28) is F_{N+4}
(Fibonacci, F_1 = F_2 = 1), by analogy with the result F_{N+3} for Sordalen's unicycle with
N trailers [42]. We evaluate it on the grid: steering phi in {0, random}, every relative
angle theta_{i-1} - theta_i in {0, pi/2, random} (the degree depends on which joints are
perpendicular; adding -pi/2 and pi with --full leaves the maxima unchanged for N <= 2),
plus random points. Because the maximum of the unicycle model is attained with the
first body perpendicular to the towing one, and for (7.28) the first "joint" is the steering
angle phi, whose perpendicular position phi = +-pi/2 is the control singularity of the
rear-drive model, we also evaluate the same distribution extended to phi = +-pi/2 by the
input scaling u1 = cos(phi) u1' (front-wheel drive; span{g1, g2} unchanged for |phi| < pi/2).
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import platform
import statistics
import subprocess
import sys
import time

import numpy as np
import sympy as sp

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import gymnasium as gym  # noqa: E402

import nonholonomic_envs  # noqa: E402,F401
from nonholonomic_envs.analysis import analyze  # noqa: E402
from nonholonomic_envs.analysis.filtration import filtration_at, generators  # noqa: E402
from nonholonomic_envs.systems.base import SymbolicModel  # noqa: E402


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = ", load average %.1f" % os.getloadavg()[0] if hasattr(os, "getloadavg") else ""
    return f"{cpu}, {os.cpu_count()} cores (shared{load}), Python {platform.python_version()}, numpy {np.__version__}, sympy {sp.__version__}"


def fib(k: int) -> int:
    a, b = 1, 1
    for _ in range(k - 1):
        a, b = b, a + b
    return a


def ntrailer(N: int):
    return gym.make("NTrailer-v0", n_trailers=N).unwrapped.system


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def timing(repeats: int = 5) -> None:
    """Wall and CPU (process) time: the machine is shared, so CPU time is the steadier number."""
    q = np.array([0.1, -0.2, 0.3, 0.4, 0.1, -0.3, 0.2])
    (system, a), cold_w, cold_c = _timed(lambda: (lambda s: (s, analyze(s, at=q)))(ntrailer(3)))
    warm = [_timed(lambda: analyze(system, at=q))[1:] for _ in range(repeats)]
    gens = generators(system)
    bare = [_timed(lambda: filtration_at(gens, q, system.n - system.m + 1, stop_on_stall=True))[1:] for _ in range(repeats)]
    pf = filtration_at(gens, q, system.n - system.m + 1, stop_on_stall=True)
    med = lambda xs, i: statistics.median(x[i] for x in xs)  # noqa: E731
    print(f"machine: {machine()}")
    print(f"NTrailer-v0 n_trailers=3 at q = {q.tolist()}: r = {a.growth_vector} (filtration_at: {pf.dims})")
    print(f"  analyze(system, at=q), cold (incl. sympy model + jet tables): wall {cold_w:.3f} s, CPU {cold_c:.3f} s")
    print(f"  analyze(system, at=q), warm median of {repeats} (10 filtrations): wall {med(warm, 0):.3f} s, CPU {med(warm, 1):.3f} s")
    print(f"  filtration_at (one point), warm median of {repeats}: wall {med(bare, 0) * 1e3:.1f} ms, CPU {med(bare, 1) * 1e3:.1f} ms")


def symbolic_reference(timeout: float = 300.0) -> None:
    """The same growth vector by symbolic brackets (no simplification) + lambdify, in a child process."""
    code = r"""
import time, numpy as np, sympy as sp, gymnasium as gym, nonholonomic_envs
from nonholonomic_envs.analysis.lie import lyndon_words, symbolic_word, word_length
s = gym.make("NTrailer-v0", n_trailers=3).unwrapped.system
sym = s.symbolic(); q = np.array([0.1, -0.2, 0.3, 0.4, 0.1, -0.3, 0.2])
t = time.perf_counter(); cache = {}; fields = [sym.G[:, 0], sym.G[:, 1]]
vals = [np.array(sp.lambdify([sym.q], symbolic_word(w, fields, sym.q, cache, simplify=False))(q), dtype=float).ravel() for w in lyndon_words(2, 6)]
print(np.linalg.matrix_rank(np.array(vals)), f"{time.perf_counter() - t:.2f}")
"""
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, cwd=os.path.join(os.path.dirname(__file__), ".."))
        rank, secs = r.stdout.split()
        print(f"  reference: symbolic brackets (sympy, unsimplified) + lambdify, same 23 Lyndon words: rank {rank}, {secs} s")
    except subprocess.TimeoutExpired:
        print(f"  reference: symbolic brackets + lambdify did not finish within {timeout:.0f} s")


def _configs(N: int, full: bool, rng: np.random.Generator):
    rel_values = [0.0, math.pi / 2, -math.pi / 2, math.pi, None] if full else [0.0, math.pi / 2, None]
    for phi in (0.0, None):
        for rel in itertools.product(rel_values, repeat=N):
            d = [rng.uniform(-3.0, 3.0) if v is None else v for v in rel]
            th = [0.3]
            for di in d:
                th.append(th[-1] - di)
            ph = rng.uniform(-1.4, 1.4) if phi is None else phi
            label = ("phi=0" if phi is not None else "phi=rand") + " rel=(" + ",".join("rand" if v is None else f"{v / (math.pi / 2):g}pi/2" for v in rel) + ")"
            yield label, np.array([0.1, -0.2, ph] + th)


def _degree(gens, q, L) -> tuple[int | None, list[int], float, float]:
    pf = filtration_at(gens, q, L, stop_on_stall=False)
    return (len(pf.dims) if pf.rank == gens.n else None), pf.dims, pf.min_accepted, pf.max_rejected


def study(Ns=(1, 2, 3), full: bool = False, random_points: int = 20) -> None:
    print("\nMaximum degree of nonholonomy of the N-trailer (7.28), observed on the grid:")
    for N in Ns:
        t0 = time.perf_counter()
        system = ntrailer(N)
        n = system.n
        gens = generators(system)
        rng = np.random.default_rng(N)
        L = fib(N + 4) + 1  # room to see a degree above the conjecture
        best = (0, "", [])
        gap = [math.inf, 0.0]
        count = 0
        for label, q in itertools.chain(_configs(N, full, rng), ((f"random {i}", None) for i in range(random_points))):
            if q is None:
                q = np.concatenate([rng.uniform(-1, 1, 2), [rng.uniform(-1.4, 1.4)], rng.uniform(-math.pi, math.pi, N + 1)])
            deg, dims, acc, rej = _degree(gens, q, L)
            count += 1
            gap = [min(gap[0], acc), max(gap[1], rej)]
            if deg is None:
                print(f"  N={N} {label}: rank {dims[-1]} < {n} up to length {L}")
                continue
            if deg > best[0]:
                best = (deg, label, dims)
        # the same distribution extended to phi = +-pi/2 (u1 = cos(phi) u1')
        sym = system.symbolic()
        ph = sym.q[2]
        G2 = sp.Matrix.hstack((sym.G[:, 0] * sp.cos(ph)).applyfunc(sp.simplify), sym.G[:, 1])
        gens2 = generators(SymbolicModel(q=sym.q, G=G2))
        best2 = (0, "", [])
        for label, q in _configs(N, full, rng):
            q[2] = math.pi / 2
            deg, dims, acc, rej = _degree(gens2, q, L)
            gap = [min(gap[0], acc), max(gap[1], rej)]
            if deg is not None and deg > best2[0]:
                best2 = (deg, label.replace("phi=0", "phi=pi/2").replace("phi=rand", "phi=pi/2"), dims)
        secs = time.perf_counter() - t0
        print(
            f"  N={N} (n={n}): generic degree {n - 1}; max over {count} configurations of (7.28) (|phi| < pi/2): "
            f"{best[0]} at {best[1]} (dims {best[2]}); conjecture F_{N + 4} = {fib(N + 4)}; "
            f"at the excluded phi = pi/2 (front-drive scaling): {best2[0]} at {best2[1]} (dims {best2[2]}); "
            f"rank decisions: min accepted residual {gap[0]:.1e}, max rejected {gap[1]:.1e}; {secs:.0f} s"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--study", action="store_true")
    ap.add_argument("--full", action="store_true", help="relative angles also -pi/2 and pi in the study")
    ap.add_argument("--symbolic", action="store_true")
    ap.add_argument("--max-trailers", type=int, default=3)
    args = ap.parse_args()
    timing()
    if args.symbolic:
        symbolic_reference()
    if args.study:
        study(tuple(range(1, args.max_trailers + 1)), full=args.full)


if __name__ == "__main__":
    main()
