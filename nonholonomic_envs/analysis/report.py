"""One dictionary with the whole analysis of a system (the `nonholonomic-envs analyze` command)."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import sympy as sp

from nonholonomic_envs.analysis.brockett import brockett, kalman_rank
from nonholonomic_envs.analysis.chained import murray_test, special_form, sufficient_test
from nonholonomic_envs.analysis.examples import EXAMPLES, make_example
from nonholonomic_envs.analysis.filtration import analyze, field_singularities, generators, integrals
from nonholonomic_envs.analysis.lie import symbolic_word, word_length
from nonholonomic_envs.systems.base import System

__all__ = ["resolve_target", "report"]


def resolve_target(target: str, kwargs: dict[str, Any] | None = None, plant: bool = False) -> System:
    """A registered env ID (its system, built with the env kwargs) or an example name.

    plant=True takes the env's simulated plant instead of its kinematic system (they differ
    for `order=2` and the dynamic envs: the second-order model (7.43) / the reduced dynamics).
    """
    kwargs = dict(kwargs or {})
    from nonholonomic_envs.envs.registry import ENVS

    ids = [e.id for e in ENVS]
    if target in ids:
        import gymnasium as gym

        env = gym.make(target, **kwargs)
        try:
            u = env.unwrapped
            return getattr(u, "plant", u.system) if plant else u.system
        finally:
            env.close()
    if target in EXAMPLES:
        return make_example(target, **kwargs)
    raise ValueError(f"unknown TARGET {target!r}: expected a registered env ID {ids} or an analysis example {sorted(EXAMPLES)}")


def report(
    system: System,
    at: Sequence[float] | None = None,
    samples: int = 3,
    seed: int = 0,
    max_length: int | None = None,
    symbolic: bool | None = None,
    with_integrals: bool = True,
) -> dict[str, Any]:
    """Growth vector, class, p, integrals, chained-form convertibility, Brockett, Kalman.

    symbolic: include the simplified sympy expression of each bracket used (default: only
    for n <= 4, where it is quick).
    """
    gens = generators(system)
    a = analyze(system, at=at, samples=samples, seed=seed, max_length=max_length)
    out: dict[str, Any] = {"system": type(system).__name__, "params": repr(system.params)}
    out.update(a.to_dict())
    out["state_names"] = list(system.state_names)
    out["generators"] = list(gens.names)
    if symbolic is None:
        symbolic = gens.n <= 4 and max((word_length(w) for w in a.bracket_words), default=1) <= 4
    if symbolic:
        cache: dict = {}
        out["bracket_fields"] = {s: [str(e) for e in symbolic_word(w, gens.fields, gens.q, cache)] for s, w in zip(a.brackets, a.bracket_words)}
    # integrals of the holonomic part (Proposition 2, Frobenius)
    if with_integrals and a.integrable_constraints > 0 and a.generic:
        hs = integrals(system, seed=seed)
        out["integrals"] = None if hs is None else [str(h) for h in hs]
    # chained form
    if gens.m == 2 and not gens.has_drift and gens.n >= 3:
        mt = murray_test(system, at=at, samples=samples, seed=seed)
        out["chained_form_convertible"] = mt.convertible
        out["murray"] = mt.to_dict()
        out["sufficient_condition"] = sufficient_test(system, at=at, samples=samples, seed=seed).to_dict()
        try:
            sf, i = special_form(system)
            st = sufficient_test(sf, at=at, samples=samples, seed=seed).to_dict()
            st["normalized_coordinate"] = system.state_names[i]
            out["sufficient_condition_special_form"] = st
        except ValueError as exc:
            out["sufficient_condition_special_form"] = {"satisfied": None, "reason": str(exc)}
    else:
        out["chained_form_convertible"] = False
        out["murray"] = {
            "convertible": False,
            "reason": "the chained form (7.45) is a driftless two-input form; this system has " + (f"m = {gens.m}" if not gens.has_drift else "a drift"),
        }
    # stabilizability at the point (or the origin)
    x_e = np.zeros(gens.n) if at is None else np.asarray(at, dtype=float)
    try:
        out["brockett"] = brockett(system, x_e).to_dict()
        out["kalman"] = kalman_rank(system, x_e).to_dict()
    except ValueError as exc:
        out["brockett"] = {"satisfied": None, "verdict": "undecided", "reason": str(exc)}
        out["kalman"] = None
    # sympy's solveset on large rational trigonometric entries (the space robot's 1^T B 1) is
    # slow; the singular sets are only computed for small expressions
    if max(sp.count_ops(e) for f in gens.fields for e in f) <= 40:
        out["field_singularities"] = {str(s): [str(v) for v in vals] for s, vals in field_singularities(system)}
    else:
        out.setdefault("notes", []).append("field singularities not computed (large symbolic entries)")
    return out
