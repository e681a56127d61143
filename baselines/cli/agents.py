"""`nonholonomic-envs agents`: which registered agents apply to which registered envs.

One row per registered env and documented variant (e.g. `clock=True`, `order=2`), since an
agent's `applies` predicate may depend on the variant (a kinematic law does not drive an
`order=2` env). `--env ID` keeps that env's rows and the agents that apply to one of them.
`--json` prints {"agents": [...], "envs": [...]}.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym

from nonholonomic_envs.envs.registry import ENVS


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("agents", help="list the agents and the envs each applies to")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--env", default=None, help="only this env ID")
    return p


def _variant_label(kwargs: dict) -> str:
    return ",".join(f"{k}={v}" for k, v in kwargs.items())


def applicability(env_id: str | None = None) -> dict:
    """{"agents": [{name, kind, description}], "envs": [{id, kwargs, agents}]}; with `env_id`,
    that env's rows and only the agents that apply to one of its variants."""
    from baselines.agents import agent_entry, agent_names, agents_for, constants_of

    if env_id is not None and env_id not in {e.id for e in ENVS}:
        raise ValueError(f"unknown env id {env_id!r}; registered: {[e.id for e in ENVS]}")
    entries = [agent_entry(n) for n in agent_names()]
    rows = []
    for e in ENVS:
        if env_id is not None and e.id != env_id:
            continue
        for kw in e.variants:
            env = gym.make(e.id, **kw)
            try:
                c = constants_of(env)
            finally:
                env.close()
            rows.append({"id": e.id, "kwargs": {k: v for k, v in kw.items()}, "agents": sorted(a.name for a in agents_for(c))})
    if env_id is not None:
        used = {name for r in rows for name in r["agents"]}
        entries = [a for a in entries if a.name in used]
    agents = [{"name": a.name, "kind": a.kind, "description": a.description} for a in entries]
    return {"agents": agents, "envs": rows}


def run(args: argparse.Namespace) -> int:
    data = applicability(args.env)
    if args.json:
        print(json.dumps(data, indent=2, default=str))
        return 0
    w = max([len("agent")] + [len(a["name"]) for a in data["agents"]])
    print(f"{'agent':<{w}}  {'kind':<9}  description")
    for a in data["agents"]:
        print(f"{a['name']:<{w}}  {a['kind']:<9}  {a['description']}")
    print()
    labels = [r["id"] + (f" [{_variant_label(r['kwargs'])}]" if r["kwargs"] else "") for r in data["envs"]]
    w = max(len(s) for s in labels)
    print(f"{'env':<{w}}  agents")
    for label, r in zip(labels, data["envs"]):
        print(f"{label:<{w}}  {', '.join(r['agents'])}")
    return 0
