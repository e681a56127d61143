"""The verified model zoo (`baselines/zoo/`) and its learned agents.

Layout: `baselines/zoo/<ENV_ID>/<name>/` holds one trained model - `model.zip`,
`config.yml` (its rl-zoo3 hyperparameters, env kwargs and wrappers), `vecnormalize.pkl` if
it was trained with VecNormalize, `summary.json` (command, seed, timesteps, wall time,
versions), `eval.json` (the fixed-set evaluation through the agent interface) and
`eval_curve.png`. `baselines/zoo/MANIFEST.json` records the SHA-256 of every file and the
list of models.

An SB3 zip and a VecNormalize file contain pickles, and unpickling can run arbitrary code;
so nothing is loaded before its SHA-256 matches the manifest. A file that is missing from
the manifest or whose hash differs is refused with `ZooIntegrityError` naming the file.

Importing this module registers one learned agent per algorithm ("ppo", "sac", "td3",
"her-sac", kind="learned"; plus "ppo-stochastic", "sac-stochastic", "her-sac-stochastic",
which sample from the policy's distribution with a seeded generator): `baselines.make_agent("ppo", env)` loads the zoo model trained
for that env ID *and* its variant (clock features or not, dt, u_max), through the check,
and returns a `LearnedAgent` (physical actions out, batched `predict`).

Command line:
    python -m baselines.sb3.zoo add RUN_DIR --env ENV_ID --name NAME   # copy a run in, evaluate, re-hash
    python -m baselines.sb3.zoo verify                                  # check every hash
    python -m baselines.sb3.zoo table                                   # rewrite the README table
    python -m baselines.sb3.zoo reevaluate [--write]                    # re-run every evaluation, compare
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.agents import EnvConstants, register_agent

__all__ = ["ZOO_DIR", "ZooIntegrityError", "ZooEntry", "sha256_file", "verify_file", "verify_all", "entries",
           "find_entry", "load_agent", "add_run", "write_manifest", "LEARNED_ALGOS", "evaluate_agent",
           "evaluate_entry", "compare_evaluations", "reevaluate", "PER_EPISODE"]

ZOO_DIR = Path(__file__).resolve().parents[1] / "zoo"
MANIFEST_NAME = "MANIFEST.json"
LEARNED_ALGOS = ("ppo", "sac", "td3", "her-sac", "tqc")


class ZooIntegrityError(ValueError):
    """A zoo file is not in the manifest or its SHA-256 does not match it."""


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _manifest(zoo_dir: Path) -> dict[str, Any]:
    p = zoo_dir / MANIFEST_NAME
    if not p.exists():
        return {"files": {}, "models": []}
    return json.loads(p.read_text())


def verify_file(path: Path, zoo_dir: Path = ZOO_DIR) -> Path:
    """Return `path` if its SHA-256 matches the manifest; raise ZooIntegrityError otherwise."""
    path = Path(path)
    zoo_dir = Path(zoo_dir)
    rel = path.resolve().relative_to(zoo_dir.resolve()).as_posix()
    expected = _manifest(zoo_dir)["files"].get(rel)
    if expected is None:
        raise ZooIntegrityError(f"zoo file {rel} is not listed in {zoo_dir / MANIFEST_NAME}; refusing to load an unverified file")
    if not path.exists():
        raise ZooIntegrityError(f"zoo file {rel} is listed in the manifest but missing")
    actual = sha256_file(path)
    if actual != expected:
        raise ZooIntegrityError(
            f"zoo file {rel}: its SHA-256 {actual} does not match the manifest ({expected}); refusing to load it "
            f"(SB3 zips and VecNormalize files contain pickles, which can run arbitrary code)"
        )
    return path


def verify_all(zoo_dir: Path = ZOO_DIR) -> list[str]:
    """Problems found (empty = every file on disk is listed and every hash matches)."""
    zoo_dir = Path(zoo_dir)
    files = _manifest(zoo_dir)["files"]
    problems = []
    for rel in sorted(files):
        try:
            verify_file(zoo_dir / rel, zoo_dir)
        except ZooIntegrityError as exc:
            problems.append(str(exc))
    for p in sorted(zoo_dir.rglob("*")):
        rel = p.relative_to(zoo_dir).as_posix()
        if p.is_file() and rel not in files and rel not in (MANIFEST_NAME, "README.md"):
            problems.append(f"zoo file {rel} is not listed in the manifest")
    return problems


@dataclass(frozen=True)
class ZooEntry:
    env_id: str
    name: str
    algo: str
    dir: str  # relative to the zoo dir
    env_kwargs: dict[str, Any]

    def matches(self, c: EnvConstants, zoo_dir: Path = ZOO_DIR) -> bool:
        """Same env ID and the same variant: clock features, dt, u_max, the same
        dimensions (n, m, order, goal mode: e.g. a SpaceRobot-v0 model does not apply to
        n_bodies=4) and the same system options (`EnvConstants.extra`, e.g. a rear-drive
        CarLike-v0 model does not apply to drive="front")."""
        if self.env_id != c.env_id:
            return False
        kw = self.env_kwargs
        if bool(kw.get("clock", False)) != bool(c.clock):
            return False
        # dt / u_max: compare with the registered defaults when the entry did not set them
        import gymnasium as gym

        import nonholonomic_envs  # noqa: F401

        env = gym.make(self.env_id, **kw)
        try:
            from baselines.agents import constants_of

            mine = constants_of(env)
            if (mine.n, mine.m, mine.order, mine.goal_conditioned) != (c.n, c.m, c.order, c.goal_conditioned):
                return False
            # the same model variant: system and its documented options (e.g. the car's drive)
            if mine.system != c.system or mine.extra != c.extra:
                return False
            u = env.unwrapped
            if np.shape(u.u_max) != np.shape(c.u_max):
                return False
            return bool(np.isclose(u.dt, c.dt) and np.allclose(u.u_max, c.u_max)
                        and (not c.clock or tuple(u.clock_frequencies) == tuple(c.clock_frequencies)))
        finally:
            env.close()


def entries(zoo_dir: Path = ZOO_DIR) -> list[ZooEntry]:
    return [ZooEntry(m["env_id"], m["name"], m["algo"], m["dir"], dict(m.get("env_kwargs") or {}))
            for m in _manifest(Path(zoo_dir))["models"]]


def find_entry(algo: str, c: EnvConstants, zoo_dir: Path = ZOO_DIR) -> ZooEntry | None:
    """The zoo model of `algo` for the env ID and variant of `c`; when several match, the one
    with the highest recorded deterministic success rate on the fixed set (its `eval.json`,
    plain JSON, read before any pickle), ties broken by name."""
    found = [e for e in entries(zoo_dir) if e.algo == algo and e.env_id == c.env_id and e.matches(c, zoo_dir)]
    if len(found) <= 1:
        return found[0] if found else None

    def recorded(e: ZooEntry) -> float:
        try:
            return float(json.loads((Path(zoo_dir) / e.dir / "eval.json").read_text())["success_rate"])
        except (OSError, ValueError, KeyError):
            return -1.0

    return max(sorted(found, key=lambda e: e.name), key=recorded)


def load_agent(entry: ZooEntry, constants: EnvConstants | None = None, zoo_dir: Path = ZOO_DIR):
    """Verify every file of `entry` against the manifest, then load it as a LearnedAgent."""
    from baselines.sb3.agent import LearnedAgent

    zoo_dir = Path(zoo_dir)
    d = zoo_dir / entry.dir
    listed = _manifest(zoo_dir)["files"]
    model = verify_file(d / "model.zip", zoo_dir)
    config = verify_file(d / "config.yml", zoo_dir)
    vn_rel = f"{entry.dir}/vecnormalize.pkl"
    vn = verify_file(d / "vecnormalize.pkl", zoo_dir) if (vn_rel in listed or (d / "vecnormalize.pkl").exists()) else None
    return LearnedAgent.from_files(model, config, vn, env_id=entry.env_id, algo=entry.algo, constants=constants,
                                   name=entry.algo)


def _factory(algo: str, stochastic: bool = False):
    def make(constants: EnvConstants, zoo_dir: Path = ZOO_DIR, seed: int = 0, **_: Any):
        e = find_entry(algo, constants, zoo_dir)
        if e is None:
            raise ValueError(f"no {algo} model in the zoo for {constants.env_id} (clock={constants.clock})")
        agent = load_agent(e, constants, zoo_dir)
        if stochastic:
            agent.stochastic, agent.seed, agent.name = True, seed, f"{algo}-stochastic"
            agent.reset()
        return agent

    return make


def _applies(algo: str):
    def applies(c: EnvConstants) -> bool:
        return find_entry(algo, c) is not None

    return applies


for _algo in LEARNED_ALGOS:
    register_agent(_algo, _factory(_algo), _applies(_algo),
                   f"{_algo.upper()} policy from the verified model zoo (baselines/zoo), deterministic (mean action)",
                   kind="learned")
    if _algo != "td3":  # TD3's policy is deterministic
        register_agent(f"{_algo}-stochastic", _factory(_algo, stochastic=True), _applies(_algo),
                       f"{_algo.upper()} zoo policy, actions drawn from its distribution (seeded generator)", kind="learned")


def named_models(zoo_dir: Path = ZOO_DIR) -> list[ZooEntry]:
    """The models that the per-algorithm agents above do not stand for: every entry whose name
    is neither its algorithm nor the algorithm's clock variant (e.g. `sac-hold`, trained on
    another recipe). Each is an agent of its own, so every zoo model is ranked on the
    leaderboard."""
    return [e for e in entries(zoo_dir) if e.name not in (e.algo, f"{e.algo}-clock")]


def _named_factory(name: str):
    def make(constants: EnvConstants, zoo_dir: Path = ZOO_DIR, **_: Any):
        found = [e for e in named_models(zoo_dir) if e.name == name and e.env_id == constants.env_id and e.matches(constants, zoo_dir)]
        if not found:
            raise ValueError(f"no zoo model named {name!r} for {constants.env_id} with these options")
        agent = load_agent(found[0], constants, zoo_dir)
        agent.name = name
        return agent

    return make


def _named_applies(name: str, models: list[ZooEntry]):
    def applies(c: EnvConstants) -> bool:
        return any(e.name == name and e.env_id == c.env_id and e.matches(c) for e in models)

    return applies


_NAMED = named_models()  # the shipped manifest, read once at registration
for _name in sorted({e.name for e in _NAMED}):
    _algo = next(e.algo for e in _NAMED if e.name == _name)
    register_agent(_name, _named_factory(_name), _named_applies(_name, _NAMED),
                   f"the zoo's {_algo.upper()} model {_name!r} (its own recipe, see baselines/zoo/README.md), deterministic",
                   kind="learned")


# ----- maintenance ---------------------------------------------------------------------------------
def write_manifest(zoo_dir: Path, models: list[dict[str, Any]]) -> dict[str, Any]:
    zoo_dir = Path(zoo_dir)
    files = {}
    for p in sorted(zoo_dir.rglob("*")):
        rel = p.relative_to(zoo_dir).as_posix()
        if p.is_file() and rel not in (MANIFEST_NAME, "README.md"):
            files[rel] = sha256_file(p)
    man = {"about": "SHA-256 of every zoo file; baselines/sb3/zoo.py refuses to load a file whose hash differs",
           "files": files, "models": sorted(models, key=lambda m: (m["env_id"], m["name"]))}
    (zoo_dir / MANIFEST_NAME).write_text(json.dumps(man, indent=1) + "\n")
    return man


PER_EPISODE = ("success", "final_error", "length", "return")


def evaluate_agent(agent, env_id: str, algo: str, env_kwargs: dict[str, Any], n_episodes: int = 100) -> dict[str, Any]:
    """The zoo's evaluation record of a LearnedAgent: the fixed evaluation set of
    `baselines.sb3.train.evaluate_fixed_set`, deterministic (mean action) and, except for
    TD3, stochastic (the agent's generator reset to its seed first), with the outcome of
    every episode (`PER_EPISODE`) of both, so that a re-run that differs names the episodes."""
    import torch

    from baselines.sb3.train import evaluate_fixed_set

    # one torch thread, as the zoo's records were made: a float32 matmul may round differently
    # with another thread count, and a closed loop can carry that into an episode's outcome
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        agent.reset()
        ev = evaluate_fixed_set(lambda o: agent.predict(o)[0], env_id, env_kwargs, n_episodes)
        stoch = None
        if algo != "td3":
            agent.reset()
            st = evaluate_fixed_set(lambda o: agent.predict(o, deterministic=False)[0], env_id, env_kwargs, n_episodes)
            stoch = {k: st[k] for k in ("success_rate", "median_final_error", "mean_length", *PER_EPISODE)} | {"seed": agent.seed}
    finally:
        torch.set_num_threads(threads)
    return ev | {"stochastic": stoch,
        "final_error_quantiles": dict(zip(("p10", "p50", "p90", "max"), np.quantile(ev["final_error"], [0.1, 0.5, 0.9, 1.0]).tolist())),
        "through": "baselines.sb3.agent.LearnedAgent (physical actions) on the bare env",
    }


def evaluate_entry(entry: ZooEntry, zoo_dir: Path = ZOO_DIR, n_episodes: int = 100) -> dict[str, Any]:
    """Re-run the evaluation of a zoo model (its files verified first) on the fixed set."""
    agent = load_agent(entry, zoo_dir=zoo_dir)
    return evaluate_agent(agent, entry.env_id, entry.algo, entry.env_kwargs, n_episodes)


def compare_evaluations(recorded: dict[str, Any], measured: dict[str, Any], rtol: float = 1e-4,
                        atol: float = 1e-6) -> list[str]:
    """Differences between a recorded and a re-measured evaluation, each naming the policy
    mode and the episode (k, its reset seed): success flags and lengths must be equal, final
    errors and returns within rtol/atol; plus the success rates. Empty = reproduced."""
    from baselines.sb3.train import EVAL_SEED

    out: list[str] = []
    modes = [("deterministic", recorded, measured)]
    if recorded.get("stochastic") is not None or measured.get("stochastic") is not None:
        modes.append(("stochastic", recorded.get("stochastic") or {}, measured.get("stochastic") or {}))
    for mode, rec, mea in modes:
        if rec.get("success_rate") != mea.get("success_rate"):
            out.append(f"{mode}: success rate {mea.get('success_rate')} measured, {rec.get('success_rate')} recorded")
        for key in PER_EPISODE:
            a, b = rec.get(key), mea.get(key)
            if a is None or b is None:
                out.append(f"{mode}: per-episode {key!r} {'not recorded' if a is None else 'not measured'}")
                continue
            if len(a) != len(b):
                out.append(f"{mode}: {len(b)} episodes of {key!r} measured, {len(a)} recorded")
                continue
            for k, (x, y) in enumerate(zip(a, b)):
                same = x == y if key in ("success", "length") else bool(np.isclose(y, x, rtol=rtol, atol=atol))
                if not same:
                    out.append(f"{mode}: episode {k} (seed {EVAL_SEED + k}): {key} {y!r} measured, {x!r} recorded")
    return out


def add_run(run_dir: Path, env_id: str, name: str, zoo_dir: Path = ZOO_DIR, n_episodes: int = 100) -> dict[str, Any]:
    """Copy a finished run into the zoo, evaluate it through the agent interface, re-hash."""
    import yaml

    from baselines.sb3.agent import LearnedAgent

    run_dir, zoo_dir = Path(run_dir), Path(zoo_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    if summary["env_id"] != env_id:
        raise ValueError(f"{run_dir} trained {summary['env_id']}, not {env_id}")
    algo = summary["algo"]
    rel = f"{env_id}/{name}"
    dest = zoo_dir / rel
    dest.mkdir(parents=True, exist_ok=True)
    for f in ("model.zip", "config.yml", "vecnormalize.pkl", "summary.json", "eval_curve.png"):
        if (run_dir / f).exists():
            shutil.copy2(run_dir / f, dest / f)
    hp = yaml.safe_load((dest / "config.yml").read_text())[env_id]
    env_kwargs = dict(hp.get("env_kwargs") or {})
    vn = dest / "vecnormalize.pkl"
    agent = LearnedAgent.from_files(dest / "model.zip", dest / "config.yml", vn if vn.exists() else None,
                                    env_id=env_id, algo=algo)
    ev = evaluate_agent(agent, env_id, algo, env_kwargs, n_episodes)
    (dest / "eval.json").write_text(json.dumps(ev, indent=1) + "\n")
    models = [m for m in _manifest(zoo_dir)["models"] if m["dir"] != rel]
    models.append({"env_id": env_id, "name": name, "algo": algo, "dir": rel, "env_kwargs": env_kwargs})
    man = write_manifest(zoo_dir, models)
    write_table(zoo_dir)
    return man


def reevaluate(zoo_dir: Path = ZOO_DIR, write: bool = False) -> dict[str, list[str]]:
    """Re-run every listed model's evaluation; return, per model dir, the differences from its
    recorded `eval.json` (`compare_evaluations`). With `write=True`, the re-measured records
    (per-episode outcomes included) replace the recorded ones and the manifest is re-hashed."""
    zoo_dir = Path(zoo_dir)
    report: dict[str, list[str]] = {}
    for e in entries(zoo_dir):
        recorded = json.loads((zoo_dir / e.dir / "eval.json").read_text())
        measured = evaluate_entry(e, zoo_dir, int(recorded.get("n_episodes", 100)))
        report[e.dir] = compare_evaluations(recorded, measured)
        if write:
            (zoo_dir / e.dir / "eval.json").write_text(json.dumps(measured, indent=1) + "\n")
    if write:
        write_manifest(zoo_dir, _manifest(zoo_dir)["models"])
    return report


def write_table(zoo_dir: Path = ZOO_DIR) -> str:
    """Rewrite the results table of the zoo README (between the TABLE markers)."""
    zoo_dir = Path(zoo_dir)
    rows = [
        "| env | model | algo | env kwargs | seed | timesteps | wall time | success, deterministic | success, stochastic "
        "| median final error (det.) | command |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in _manifest(zoo_dir)["models"]:
        d = zoo_dir / m["dir"]
        s = json.loads((d / "summary.json").read_text())
        ev = json.loads((d / "eval.json").read_text())
        kw = ", ".join(f"{k}={v}" for k, v in m["env_kwargs"].items()) or "-"
        rows.append(
            f"| {m['env_id']} | {m['name']} | {m['algo']} | {kw} | {s['seed']} | {s['timesteps']:,} | "
            f"{s['wall_time_s'] / 60:.1f} min | {100 * ev['success_rate']:.0f} % of {ev['n_episodes']} | "
            f"{'-' if not ev.get('stochastic') else format(100 * ev['stochastic']['success_rate'], '.0f') + ' %'} | "
            f"{ev['median_final_error']:.3g} | `{s['command']}` |"
        )
    table = "\n".join(rows)
    readme = zoo_dir / "README.md"
    text = readme.read_text() if readme.exists() else "# Model zoo\n\n<!-- TABLE -->\n<!-- /TABLE -->\n"
    start, end = text.index("<!-- TABLE -->"), text.index("<!-- /TABLE -->")
    text = text[: start + len("<!-- TABLE -->")] + "\n" + table + "\n" + text[end:]
    readme.write_text(text)
    return table


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.sb3.zoo")
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("add")
    a.add_argument("run_dir", type=Path)
    a.add_argument("--env", required=True)
    a.add_argument("--name", required=True)
    a.add_argument("--episodes", type=int, default=100)
    sub.add_parser("verify")
    sub.add_parser("table")
    r = sub.add_parser("reevaluate", help="re-run every model's fixed-set evaluation and compare with eval.json")
    r.add_argument("--write", action="store_true", help="replace each eval.json by the re-measured record, re-hash")
    args = p.parse_args(argv)
    if args.cmd == "add":
        add_run(args.run_dir, args.env, args.name, n_episodes=args.episodes)
        print((ZOO_DIR / args.env / args.name / "eval.json").read_text())
    elif args.cmd == "verify":
        problems = verify_all()
        print("\n".join(problems) or f"all {len(_manifest(ZOO_DIR)['files'])} zoo files match {MANIFEST_NAME}")
        return 1 if problems else 0
    elif args.cmd == "reevaluate":
        report = reevaluate(write=args.write)
        for d, diffs in report.items():
            print(f"{d}: {'reproduced' if not diffs else str(len(diffs)) + ' differences'}")
            print("".join(f"  {x}\n" for x in diffs[:20]), end="")
        return 1 if any(report.values()) and not args.write else 0
    else:
        print(write_table())
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
