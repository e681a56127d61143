"""One agent registry (`baselines.agents`): every name once, each with its variants; every
classical agent of `baselines.classical` resolvable; `make_agent` builds every applicable
(env, agent) pair; `agents --env ID` lists exactly the agents that apply to that env."""

from __future__ import annotations

import ast
import importlib
import inspect
import json
import pkgutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import baselines.classical
from baselines import agents as registry
from baselines.agents import Agent, add_variant, agent_entry, agent_names, agents_for, constants_of, make_agent, register_agent
from baselines.cli import main
from nonholonomic_envs.envs.registry import ENVS

ROOT = Path(__file__).resolve().parents[2]
KINDS = {"classical", "learned", "builtin"}
#: the chapter's agents, written out (the classical package registers them)
CLASSICAL = {"samson", "hybrid", "rtr", "polar", "canudas", "sinusoidal", "piecewise", "polynomial", "exponential", "dfl", "holonomy",
             "holonomy+lift", "hybrid+lift", "polar+lift", "canudas+lift", "iterative", "parking"}


def _agents_json(capsys, *argv) -> dict:
    assert main(["agents", "--json", *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_every_name_once_with_a_kind_and_a_description(capsys):
    data = _agents_json(capsys)
    names = [a["name"] for a in data["agents"]]
    assert len(names) == len(set(names)) and names == agent_names()
    for a in data["agents"]:
        e = agent_entry(a["name"])
        assert a["kind"] == e.kind in KINDS and a["description"] == e.description != "", a
        assert len(e.variants) >= 1
    assert {"zero", "random"} <= set(names) and agent_entry("zero").kind == agent_entry("random").kind == "builtin"


def test_one_registry():
    """The classical package adds its variants to the agents registry; it keeps no table of its own."""
    assert baselines.classical.add_variant is add_variant
    assert not hasattr(baselines.classical, "_variants") and not hasattr(baselines.classical, "_descriptions")
    assert agent_entry("samson").kind == "classical" and len(agent_entry("samson").variants) == 4  # unicycle, chained, car, trailer


def _registered_in_source() -> set[str]:
    """The literal names passed to add_variant in baselines/classical/__init__.py."""
    tree = ast.parse((ROOT / "baselines" / "classical" / "__init__.py").read_text())
    return {n.args[0].value for n in ast.walk(tree)
            if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "add_variant" and isinstance(n.args[0], ast.Constant)}


def _class_names() -> set[str]:
    """The `name` attribute of every agent class defined in baselines.classical."""
    out = set()
    for info in pkgutil.iter_modules(baselines.classical.__path__, "baselines.classical."):
        mod = importlib.import_module(info.name)
        for _, cls in inspect.getmembers(mod, inspect.isclass):
            if issubclass(cls, Agent) and cls.__module__ == mod.__name__ and "name" in vars(cls):
                out.add(cls.name)
    return out


def test_every_classical_name_resolves():
    literal, classes = _registered_in_source(), _class_names()
    assert literal <= CLASSICAL and classes <= CLASSICAL and len(literal) >= 10 and len(classes) >= 8
    for name in CLASSICAL:
        e = agent_entry(name)
        assert e.name == name and e.kind == "classical" and e.description, name
    assert {n for n in agent_names() if agent_entry(n).kind == "classical"} == CLASSICAL


def _obs_batch(obs):
    return {k: v[None] for k, v in obs.items()} if isinstance(obs, dict) else obs[None]


@pytest.mark.parametrize("env_id", [e.id for e in ENVS])
def test_make_agent_for_every_applicable_pair(env_id):
    env = gym.make(env_id)
    try:
        c = constants_of(env)
        applicable = {e.name for e in agents_for(c)}
        for name in agent_names():
            if name not in applicable:
                with pytest.raises(ValueError, match="does not apply"):
                    make_agent(name, env)
                continue
            agent = make_agent(name, env)
            assert isinstance(agent, Agent) or hasattr(agent, "predict"), name
            if agent_entry(name).kind != "learned":
                assert agent.name == name
            obs, _ = env.reset(seed=0)
            a, _ = agent.predict(_obs_batch(obs), episode_start=np.array([True]), deterministic=True)
            assert env.action_space.contains(np.asarray(a[0], dtype=env.action_space.dtype)), (name, a)
    finally:
        env.close()


def test_variants_dispatch_and_keep_the_first_description():
    name = "regtest_variants"
    try:
        add_variant(name, lambda c: c.system == "unicycle", lambda c, **kw: ("unicycle", kw), "first")
        add_variant(name, lambda c: c.system == "car_like", lambda c, **kw: ("car", kw), "ignored")
        e = agent_entry(name)
        assert e.description == "first" and e.kind == "classical" and len(e.variants) == 2
        uni, car, ppr = (constants_of(gym.make(i)) for i in ("Unicycle-v0", "CarLike-v0", "PPR-v0"))
        assert e.applies(uni) and e.applies(car) and not e.applies(ppr)
        assert make_agent(name, uni, k=1) == ("unicycle", {"k": 1}) and make_agent(name, car) == ("car", {})
        with pytest.raises(ValueError, match="does not apply"):
            make_agent(name, ppr)
        with pytest.raises(ValueError, match="is classical"):
            add_variant(name, lambda c: True, lambda c: None, "", kind="learned")
        register_agent(name, lambda c: "replaced", lambda c: True, "again")  # register_agent replaces
        assert len(agent_entry(name).variants) == 1 and make_agent(name, ppr) == "replaced"
    finally:
        registry._REGISTRY.pop(name, None)


@pytest.mark.parametrize("env_id", [e.id for e in ENVS])
def test_agents_env_lists_the_agents_that_apply(env_id, capsys):
    data = _agents_json(capsys, "--env", env_id)
    assert data["envs"] and {r["id"] for r in data["envs"]} == {env_id}
    assert len(data["envs"]) == len(next(e for e in ENVS if e.id == env_id).variants)
    listed = [a["name"] for a in data["agents"]]
    assert listed == sorted({n for r in data["envs"] for n in r["agents"]})
    full = {a["name"]: a for a in _agents_json(capsys)["agents"]}
    assert all(a == full[a["name"]] for a in data["agents"])  # the same rows as the full list


def test_agents_env_ntrailer_drops_the_unicycle_laws(capsys):
    """Checked through make_agent: a listed agent builds for one of the env's variants, an
    unlisted one for none."""
    env_id = "NTrailer-v0"
    listed = {a["name"] for a in _agents_json(capsys, "--env", env_id)["agents"]}
    assert "canudas" not in listed and "rtr" not in listed and {"samson", "parking", "zero"} <= listed
    variants = next(e for e in ENVS if e.id == env_id).variants
    for name in agent_names():
        built = False
        for kw in variants:
            env = gym.make(env_id, **kw)
            try:
                make_agent(name, env)
                built = True
            except ValueError as exc:
                assert "does not apply" in str(exc)
            finally:
                env.close()
        assert built == (name in listed), name
    assert main(["agents", "--env", env_id]) == 0
    table = capsys.readouterr().out.split("\n\n")[0].splitlines()[1:]
    assert {line.split()[0] for line in table} == listed
