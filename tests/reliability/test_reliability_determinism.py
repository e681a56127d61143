"""Reliability, part 4: the same seed gives bitwise-identical trajectories in two
fresh processes with different hash seeds (PYTHONHASHSEED), for

* every registered env and documented variant (single env, random actions from a seeded
  generator);
* the native vector env of every registry row that declares a `vector_entry_point`;
* every registered classical agent on every env it applies to, and the fixed-set evaluation
  (`evaluate_fixed_set`, as written to the zoo's eval.json) of every learned zoo agent;

and a different seed gives a different trajectory (so the hash does see the seed). One probe
subprocess computes all hashes (tests/reliability/_determinism_probe.py); two run concurrently.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
from _reliability import VARIANTS, agent_signature, variant_id

from nonholonomic_envs.envs.registry import ENVS

PROBE = Path(__file__).with_name("_determinism_probe.py")
ROOT = PROBE.parent.parent
STEPS = 40


def _agent_jobs() -> list[dict]:
    from baselines.agents import agents_for, constants_of

    jobs, seen = [], set()
    for env_id, kw in VARIANTS:
        env = gym.make(env_id, **kw)  # the spec carries the env ID some agents key on
        for e in agents_for(constants_of(env)):
            key = f"{e.name}@{variant_id((env_id, kw))}"
            sig = agent_signature(env, e.name) + ((env_id, tuple(sorted(kw))) if e.kind == "learned" else ())
            if sig in seen:
                continue
            seen.add(sig)
            if e.kind == "learned":  # zoo models: their fixed-set evaluation (one episode each;
                # the sampling agents once, their seeded generator is the same code for all)
                if e.name.endswith("-stochastic") and any(j["agent"].endswith("-stochastic") for j in jobs if j["kind"] == "zoo"):
                    continue
                jobs.append({"key": f"zoo:{key}", "kind": "zoo", "id": env_id, "kwargs": kw, "agent": e.name, "episodes": 1})
                continue
            if e.kind == "builtin" and (e.name != "random" or env_id != VARIANTS[0][0]):
                continue  # the built-in agents once (they are env-independent)
            jobs.append({"key": f"agent:{key}", "kind": "agent", "id": env_id, "kwargs": kw, "agent": e.name, "seed": 5, "steps": STEPS})
    return jobs


def _has_vector(env_id: str) -> bool:
    """The registered spec has a vector entry point (the native batched env)."""
    return gym.spec(env_id).vector_entry_point is not None


def jobs() -> list[dict]:
    out = [{"key": f"env:{variant_id(v)}:11", "kind": "env", "id": v[0], "kwargs": v[1], "seed": 11, "steps": STEPS} for v in VARIANTS]
    out += [{"key": f"env:{e.id}:12", "kind": "env", "id": e.id, "kwargs": {}, "seed": 12, "steps": STEPS} for e in ENVS]
    for e in ENVS:
        if not _has_vector(e.id):
            continue
        for seed in (11, 12):
            out.append({"key": f"vec:{e.id}:{seed}", "kind": "vec", "id": e.id, "kwargs": {}, "num_envs": 3, "seed": seed, "steps": STEPS})
    return out + _agent_jobs()


def _spawn(job_file: Path, hashseed: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONHASHSEED=hashseed, SDL_VIDEODRIVER="dummy", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    # the code under test (this checkout), not whatever copy is installed
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return subprocess.Popen([sys.executable, str(PROBE), str(job_file)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=str(ROOT))


@pytest.fixture(scope="module")
def hashes(tmp_path_factory):
    job_list = jobs()
    job_file = tmp_path_factory.mktemp("determinism") / "jobs.json"
    job_file.write_text(json.dumps(job_list))
    procs = [_spawn(job_file, s) for s in ("1", "2")]
    outs = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=900)
        assert p.returncode == 0, stderr[-4000:]
        outs.append(json.loads(stdout.strip().splitlines()[-1]))
    return job_list, outs


def test_every_job_hashed(hashes):
    job_list, (a, b) = hashes
    keys = {j["key"] for j in job_list}
    assert set(a) == keys and set(b) == keys


def test_same_seed_bitwise_identical_across_processes(hashes):
    job_list, (a, b) = hashes
    differ = sorted(k for k in a if a[k] != b[k])
    assert not differ, f"different trajectories for the same seed in two processes: {differ}"


def test_different_seeds_give_different_trajectories(hashes):
    _, (a, _) = hashes
    for e in ENVS:
        assert a[f"env:{e.id}:11"] != a[f"env:{e.id}:12"], e.id
        if _has_vector(e.id):
            assert a[f"vec:{e.id}:11"] != a[f"vec:{e.id}:12"], e.id
