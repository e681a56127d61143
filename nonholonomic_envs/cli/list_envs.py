"""`nonholonomic-envs list`: the registered env IDs with n, m, order and a description.

n, m: configuration and input dimensions; order: the default model order (1 kinematic,
2 second-order/dynamic); orders: the orders the env accepts through its `order` kwarg.
"""

from __future__ import annotations

import argparse
import json

from nonholonomic_envs.envs.registry import ENVS, describe


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("list", help="list the registered envs")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    return p


def run(args: argparse.Namespace) -> int:
    rows = [describe(e.id) for e in ENVS]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    w = max(len(r["id"]) for r in rows)
    print(f"{'ID':<{w}}  {'n':>3} {'m':>3} {'order':>5} {'orders':>6}  description")
    for r in rows:
        orders = ",".join(str(o) for o in r.get("orders", [r["order"]]))
        print(f"{r['id']:<{w}}  {r['n']:>3} {r['m']:>3} {r['order']:>5} {orders:>6}  {r['description']}")
    return 0
