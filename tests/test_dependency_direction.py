"""nonholonomic_envs works without baselines: baselines depends on the envs, never the reverse.

A static check (no module under nonholonomic_envs/ imports baselines, by statement or by
name through importlib) and a run in a fresh interpreter where every import of `baselines*`
fails: the package and all its submodules import, every registered env (each documented
variant) is made, reset and stepped, and the env-side commands run; the agent commands
fail with an error naming the baselines package.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "nonholonomic_envs"

_IMPORT_FUNCTIONS = {"import_module", "__import__", "find_spec", "import_string"}


def _is_baselines(name: str | None) -> bool:
    return bool(name) and (name == "baselines" or name.startswith("baselines."))


def _baselines_imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [f"{path}:{node.lineno}: import {a.name}" for a in node.names if _is_baselines(a.name)]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and _is_baselines(node.module):
            found.append(f"{path}:{node.lineno}: from {node.module} import ...")
        elif isinstance(node, ast.Call):
            fn = node.func
            fname = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", None)
            if fname in _IMPORT_FUNCTIONS and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                if _is_baselines(node.args[0].value):
                    found.append(f"{path}:{node.lineno}: {fname}({node.args[0].value!r})")
    return found


def test_no_module_of_nonholonomic_envs_imports_baselines():
    files = sorted(PKG.rglob("*.py"))
    assert len(files) > 30  # the whole package is scanned
    found = [hit for f in files for hit in _baselines_imports(f)]
    assert found == [], "\n".join(found)


def test_the_static_check_sees_every_form_of_import(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import baselines\nimport os, baselines.agents as a\nfrom baselines.cli import main\n"
                 "def g():\n    from baselines import agents\n    importlib.import_module('baselines.cli')\n"
                 "from . import baselines\nimport baselinesx\nx = 'baselines'\n")
    hits = _baselines_imports(f)
    assert sorted(h.split(": ", 1)[1] for h in hits) == sorted([
        "import baselines", "import baselines.agents", "from baselines.cli import ...", "from baselines import ...",
        "import_module('baselines.cli')",
    ])


BLOCKED = r'''
import importlib.abc, io, json, pkgutil, runpy, sys, contextlib

attempts = []


class BlockBaselines(importlib.abc.MetaPathFinder):
    """Every import of baselines or a submodule fails, as if the package were not installed."""

    def find_spec(self, name, path=None, target=None):
        if name == "baselines" or name.startswith("baselines."):
            attempts.append(name)
            raise ModuleNotFoundError(f"No module named {name!r} (blocked)", name=name)
        return None


sys.meta_path.insert(0, BlockBaselines())
for name in [m for m in sys.modules if m == "baselines" or m.startswith("baselines.")]:
    del sys.modules[name]

import gymnasium as gym
import numpy as np

import nonholonomic_envs

modules = []
for info in pkgutil.walk_packages(nonholonomic_envs.__path__, "nonholonomic_envs."):
    if info.name.rsplit(".", 1)[-1] == "__main__":
        continue  # runs the command line; run below through runpy
    importlib.import_module(info.name)
    modules.append(info.name)

from nonholonomic_envs.envs.registry import ENVS

made = []
for e in ENVS:
    for kw in e.variants:
        env = gym.make(e.id, **kw)
        env.action_space.seed(0)
        env.reset(seed=0)
        for _ in range(3):
            _, r, term, trunc, info = env.step(env.action_space.sample())
            assert np.isfinite(r), (e.id, kw)
        env.close()
        made.append([e.id, kw])

from nonholonomic_envs.cli import main

def run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()

results = {}
for argv in (["list"], ["list", "--json"], ["analyze", "Unicycle-v0", "--json"], ["analyze", "brockett"],
             ["rollout", "Unicycle-v0", "--steps", "5"], ["rollout", "CarLike-v0", "--agent", "zero", "--steps", "3"],
             ["rollout", "Unicycle-v0", "--agent", "polar", "--steps", "3"],
             ["agents"], ["agents", "--json"], ["reproduce", "--out", "x", "--fast"], ["leaderboard", "--envs", "Unicycle-v0"],
             ["train", "Unicycle-v0", "--algo", "ppo"], ["sweep", "Unicycle-v0", "--algo", "ppo"],
             ["dataset", "Unicycle-v0", "--agent", "rtr", "--episodes", "1"]):
    results[" ".join(argv)] = run(argv)

sys.argv = ["nonholonomic_envs.cli", "list"]
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        runpy.run_module("nonholonomic_envs.cli", run_name="__main__")
    except SystemExit as exc:
        assert exc.code == 0, exc.code
results["python -m nonholonomic_envs.cli list"] = (0, out.getvalue(), "")

print(json.dumps({"modules": modules, "made": made, "results": results, "attempts": attempts,
                  "loaded": sorted(m for m in sys.modules if m == "baselines" or m.startswith("baselines."))}))
'''


def test_nonholonomic_envs_runs_with_baselines_blocked():
    import json

    from nonholonomic_envs.envs.registry import ENVS

    r = subprocess.run([sys.executable, "-c", BLOCKED], capture_output=True, text=True, timeout=900, cwd=ROOT,
                       env={**__import__("os").environ, "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"})
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    data = json.loads(r.stdout.strip().splitlines()[-1])
    assert data["loaded"] == [] and data["attempts"] == []  # nothing even tried to import baselines
    expected_modules = {
        ".".join(("nonholonomic_envs",) + p.relative_to(PKG).with_suffix("").parts).removesuffix(".__init__")
        for p in PKG.rglob("*.py") if p.name != "__main__.py" and p.parent.joinpath("__init__.py").exists()
    } - {"nonholonomic_envs"}
    assert expected_modules <= set(data["modules"])
    assert len(data["made"]) == sum(len(e.variants) for e in ENVS)

    res = data["results"]
    for cmd in ("list", "list --json", "analyze Unicycle-v0 --json", "analyze brockett", "rollout Unicycle-v0 --steps 5",
                "rollout CarLike-v0 --agent zero --steps 3", "python -m nonholonomic_envs.cli list"):
        rc, out, err = res[cmd]
        assert rc == 0, (cmd, err)
    assert {row["id"] for row in json.loads(res["list --json"][1])} == {e.id for e in ENVS}
    assert "Unicycle-v0" in res["python -m nonholonomic_envs.cli list"][1]
    assert json.loads(res["analyze Unicycle-v0 --json"][1])["growth_vector"] == [2, 3]
    assert "Unicycle-v0 agent=random seed=0: 5 steps" in res["rollout Unicycle-v0 --steps 5"][1]
    # an agent needs the registry: a clear error naming the package, for rollout and every agent command
    rc, _, err = res["rollout Unicycle-v0 --agent polar --steps 3"]
    assert rc == 2 and "unknown agent 'polar'" in err and "baselines" in err
    for cmd in ("agents", "agents --json", "reproduce --out x --fast", "leaderboard --envs Unicycle-v0", "train Unicycle-v0 --algo ppo",
                "sweep Unicycle-v0 --algo ppo", "dataset Unicycle-v0 --agent rtr --episodes 1"):
        rc, out, err = res[cmd]
        name = cmd.split()[0]
        assert rc == 2 and out == "", cmd
        assert f"`{name}` is a command of the baselines package" in err and f"python -m baselines.cli {name}" in err, err
    assert not (ROOT / "x").exists()
