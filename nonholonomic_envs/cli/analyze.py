"""`nonholonomic-envs analyze TARGET`: brackets, growth vector, class, chained form, Brockett.

TARGET is a registered env ID (its system, built with `--kwarg` values as `gym.make` would) or
an analysis example (`omni`, `r3-single`, `r3-pair`, `frobenius`, `dynamic-unicycle`,
`brockett`; see `nonholonomic_envs.analysis.examples`). Without `--at` the ranks are generic
(random points); with `--at q1,q2,...` (entries may be expressions such as pi/2) they are
the ranks at that configuration.
"""

from __future__ import annotations

import argparse
import json
import math

import sympy as sp

from nonholonomic_envs.cli.common import parse_kwargs

__all__ = ["add_parser", "run", "parse_point"]


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("analyze", help="Lie-bracket analysis of a system (growth vector, class, chained form, Brockett)")
    p.add_argument("target", help="registered env ID or analysis example name")
    p.add_argument("--kwarg", action="extend", nargs="+", default=[], metavar="K=V", help="env / system keyword arguments")
    p.add_argument("--at", type=str, default=None, help="analyse at this configuration (comma separated; pi allowed)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--samples", type=int, default=3, help="random points for the generic ranks (default 3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-length", type=int, default=None, help="longest bracket at a point (default adaptive)")
    p.add_argument("--symbolic", action="store_true", default=None, help="print the bracket fields symbolically")
    p.add_argument("--no-integrals", action="store_true", help="skip the sympy integration of holonomic constraints")
    p.add_argument("--plant", action="store_true", help="analyse the env's simulated plant (order=2 / dynamic envs) instead of its kinematic system")
    return p


def parse_point(text: str, n: int) -> list[float]:
    """'0, 0, pi/2' -> [0.0, 0.0, 1.5707...]; ValueError on a wrong count or a non-number."""
    parts = [s for s in text.replace(" ", "").split(",") if s != ""]
    if len(parts) != n:
        raise ValueError(f"--at needs {n} comma-separated coordinates, got {len(parts)}")
    out = []
    for s in parts:
        try:
            v = float(sp.sympify(s, locals={"pi": sp.pi}))
        except (sp.SympifyError, TypeError, ValueError):
            raise ValueError(f"--at coordinate {s!r} is not a number") from None
        if not math.isfinite(v):
            raise ValueError(f"--at coordinate {s!r} is not finite")
        out.append(v)
    return out


def _fmt_bool(b) -> str:
    return "n/a" if b is None else ("yes" if b else "no")


def run(args: argparse.Namespace) -> int:
    from nonholonomic_envs.analysis.report import report, resolve_target

    if args.samples < 1:
        raise ValueError(f"--samples must be >= 1, got {args.samples}")
    system = resolve_target(args.target, parse_kwargs(args.kwarg), plant=args.plant)
    at = None if args.at is None else parse_point(args.at, system.n)
    rep = report(system, at=at, samples=args.samples, seed=args.seed, max_length=args.max_length, symbolic=args.symbolic, with_integrals=not args.no_integrals)
    rep["target"] = args.target
    if args.json:
        print(json.dumps(rep, indent=2, default=str))
        return 0
    where = "generic (random points)" if rep["generic"] else f"at q = {rep['point']}"
    print(f"{args.target}: {rep['system']} {rep['params']}")
    print(f"  q = ({', '.join(rep['state_names'])}), n = {rep['n']}, m = {rep['m']}, drift: {_fmt_bool(rep['has_drift'])}; ranks {where}")
    print("  brackets used (raising the rank, in order):")
    fields = rep.get("bracket_fields", {})
    for b in rep["brackets"]:
        extra = f" = ({', '.join(fields[b])})" if b in fields else ""
        print(f"    {b}{extra}")
    print(f"  growth vector r = {tuple(rep['growth_vector'])}, relative growth vector sigma = {tuple(rep['relative_growth_vector'])}")
    print(
        f"  degree of nonholonomy kappa = {rep['degree_of_nonholonomy']}, dim Delta_C = {rep['accessibility_rank']} "
        f"(accessible: {_fmt_bool(rep['accessible'])})"
    )
    if rep.get("regular") is not None:
        print(f"  filtration regular {'near the point' if not rep['generic'] else 'at the samples'}: {_fmt_bool(rep['regular'])}")
    print(f"  class: {rep['classification']}, integrable constraints p = {rep['integrable_constraints']}")
    if "integrals" in rep:
        hs = rep["integrals"]
        print("  integrals h(q) = c: " + ("(sympy could not integrate)" if hs is None else "; ".join(hs)))
    mt = rep["murray"]
    print(f"  chained form convertible (Murray): {_fmt_bool(rep['chained_form_convertible'])} - {mt.get('reason', '')}")
    if "E_dims" in mt:
        print(f"    dim E_i = {tuple(mt['E_dims'])}, dim F_i = {tuple(mt['F_dims'])}")
    if "sufficient_condition" in rep:
        sc = rep["sufficient_condition"]
        print(f"  sufficient condition (fields as given): {_fmt_bool(sc['satisfied'])} - {sc['reason']}")
        ss = rep["sufficient_condition_special_form"]
        name = ss.get("normalized_coordinate")
        label = f"g1 scaled so that g1_{name} = 1" if name else "special form"
        print(f"  sufficient condition ({label}): {_fmt_bool(ss['satisfied'])} - {ss['reason']}")
    b = rep["brockett"]
    print(f"  Brockett (Theorem 4) at {b.get('point', at)}: {b['verdict']} - {b['reason']}")
    if rep.get("kalman"):
        k = rep["kalman"]
        print(f"  Kalman rank of the linearization: {k['rank']} / {k['n']} ({k['uncontrollable_modes']} uncontrollable mode(s))")
    if rep.get("field_singularities"):
        print("  fields undefined at: " + "; ".join(f"{s} in {v}" for s, v in rep["field_singularities"].items()))
    for note in rep.get("notes", []):
        print(f"  note: {note}")
    return 0
