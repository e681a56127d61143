"""Maximum degree of nonholonomy of the N-trailer (7.28): a search for where the filtration drops.

The degree at q is the smallest k with dim Delta_k(q) = n (section 7.4), so the maximum
degree over a set is 1 + the largest k for which dim Delta_k(q) < n somewhere in it, i.e.
where the smallest singular value of the bracket matrix of Delta_k vanishes. A grid misses
such sets (they are curves and points in the shape space), so this script *minimizes*

    s_k(q) = sigma_n(W_k(q)) / sigma_1(W_k(q)),   W_k = [the Lyndon brackets of length <= k at q]

with scipy.optimize (Nelder-Mead) from many random starts, level after level (the starts
of level k + 1 include the minimizers of level k, since the drop set of Delta_{k+1} lies in
that of Delta_k). The filtration depends only on the distribution span{g1, g2}, so g1 of
(7.28) is scaled by cos(phi) (the same Delta_k on |phi| < pi/2, and bounded fields up to the
excluded steering singularity phi = +-pi/2). Coordinates searched: the steering angle
phi = (pi/2 - 0.01) sin(zeta) (inside the model's domain) and the relative angles alpha_i = theta_i - theta_{i-1}; the degree
does not depend on x, y, theta_0 (the model is invariant under planar rigid motions).

At each level's best minimizer the script reports s_k, the point and the growth vector of
`analysis.filtration_at` (the project's rank decision, with its gap). Results are written
to benchmarks/results/ntrailer_degree_search.json and summarized in benchmarks/RESULTS.md.

    python benchmarks/ntrailer_degree_search.py [--trailers 1 2 3] [--starts 24]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np
import sympy as sp
from scipy.optimize import minimize

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import gymnasium as gym  # noqa: E402

import nonholonomic_envs  # noqa: E402,F401
from nonholonomic_envs.analysis.filtration import filtration_at, generators  # noqa: E402
from nonholonomic_envs.analysis.lie import FieldJets, lyndon_words, word_length  # noqa: E402
from nonholonomic_envs.systems.base import SymbolicModel  # noqa: E402

THETA0 = 0.3
#: the search stays in |phi| <= pi/2 - PHI_MARGIN: the model's domain is |phi| < pi/2, and at
#: the excluded steering singularity phi = +-pi/2 the filtration of the extended distribution
#: drops further (the existing erratum), which would attract every minimizer
PHI_MARGIN = 0.01
#: s_k below this at a minimizer (with the level above clearly nonzero there) counts as a drop
DROP = 1e-9


def scaled_generators(N: int, **lengths):
    """The generators (cos(phi) g1, g2) of (7.28) for N trailers (same filtration on |phi| < pi/2)."""
    system = gym.make("NTrailer-v0", n_trailers=N, **lengths).unwrapped.system
    sym = system.symbolic()
    phi = sym.q[2]
    G = sp.Matrix.hstack((sym.G[:, 0] * sp.cos(phi)).applyfunc(sp.simplify), sym.G[:, 1])
    return system, generators(SymbolicModel(q=sym.q, G=G))


def point(z: np.ndarray) -> np.ndarray:
    phi = (0.5 * math.pi - PHI_MARGIN) * math.sin(z[0])
    th = THETA0 + np.concatenate([[0.0], np.cumsum(z[1:])])
    return np.concatenate([[0.0, 0.0, phi], th])


def s_level(gens, z: np.ndarray, k: int, words) -> float:
    fj = FieldJets(gens.fields, gens.q, point(z), k)
    W = np.array([fj.value(w) for w in words if word_length(w) <= k])
    sv = np.linalg.svd(W, compute_uv=False)
    return float(sv[gens.n - 1] / sv[0]) if len(sv) >= gens.n else 0.0


def search(N: int, starts: int, seed: int, max_level: int, max_evals: int = 600, progress=None, **lengths) -> dict:
    system, gens = scaled_generators(N, **lengths)
    n = gens.n
    words = lyndon_words(2, max_level + 1)
    rng = np.random.default_rng(seed)
    levels = []
    seeds = []
    t0 = time.process_time()
    for k in range(n - 1, max_level + 1):
        inits = [np.concatenate([[rng.uniform(-1.3, 1.3)], rng.uniform(-math.pi, math.pi, N)]) for _ in range(starts)] + seeds
        found = []
        for z0 in inits:
            res = minimize(lambda z: s_level(gens, z, k, words), z0, method="Nelder-Mead",
                           options={"xatol": 1e-10, "fatol": 1e-16, "maxfev": max_evals})
            found.append((float(res.fun), res.x))
        found.sort(key=lambda t: t[0])
        best, zb = found[0]
        q = point(zb)
        pf = filtration_at(gens, q, max_level + 1, stop_on_stall=False)
        entry = {
            "level": k, "min_s": best, "median_s": float(np.median([f for f, _ in found])),
            "phi": float(q[2]), "alpha": [float(a) for a in zb[1:]],
            "at_phi_margin": bool(abs(abs(q[2]) - (math.pi / 2 - PHI_MARGIN)) < 1e-6),
            "dims_at_minimizer": pf.dims, "rank_gap": [pf.min_accepted, pf.max_rejected],
            "s_next_level": s_level(gens, zb, k + 1, words) if k + 1 <= max_level + 1 else None,
        }
        levels.append(entry)
        if progress is not None:
            progress({"N": N, "partial": True, "levels": levels})
        print(f"N={N} level {k}: min s = {best:.2e} (median {entry['median_s']:.1e}) at phi = {q[2]:.6f}, alpha = "
              f"{np.round(zb[1:], 6).tolist()}, dims there {pf.dims}", flush=True)
        # the next level starts from the points where this one drops (interior ones)
        seeds = [z for f, z in found if f < DROP][: max(4, starts // 2)]
        if not seeds:
            break
    interior = [e for e in levels if e["min_s"] < DROP and not e["at_phi_margin"]]
    max_degree = (max(e["level"] for e in interior) + 1) if interior else n - 1
    return {
        "N": N, "n": n, "lengths": {k: float(v) for k, v in lengths.items()}, "starts": starts, "seed": seed,
        "generic_degree": n - 1, "max_degree_found": max_degree, "levels": levels,
        "cpu_s": time.process_time() - t0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trailers", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--starts", type=int, default=24)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-evals", type=int, default=600, help="Nelder-Mead evaluations per start")
    ap.add_argument("--max-level", type=int, default=None, help="highest level searched (default F_{N+4})")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results", "ntrailer_degree_search.json"))
    args = ap.parse_args()
    results: list = []

    def save(extra=None):
        with open(args.out, "w") as f:
            json.dump(results + ([extra] if extra else []), f, indent=1)

    for N in args.trailers:
        # levels up to F_{N+4} (the chapter's conjecture) + 1, enough to see a degree above it
        fib = [1, 1]
        while len(fib) < N + 4:
            fib.append(fib[-1] + fib[-2])
        r = search(N, args.starts, args.seed + N, max_level=args.max_level or fib[N + 3], max_evals=args.max_evals, progress=save)
        print(f"N={N}: maximum degree found {r['max_degree_found']} (generic {r['generic_degree']}), {r['cpu_s']:.0f} s CPU", flush=True)
        results.append(r)
        save()


if __name__ == "__main__":
    main()
