"""Expert datasets in Minari's format, recorded from any registered agent.

A dataset is a set of episodes of one agent (classical, learned or builtin) on one env,
stored as a Minari dataset with the ID `nonholonomic/<ENV_ID>/<agent>-v0`
(`minari.load_dataset(...)` reads it). Two ways to say which episodes:

* `suite=NAME` (a perturbation-free suite of `configs/leaderboard.yaml`, e.g. `nominal`):
  exactly the leaderboard's episodes - the suite's env kwargs, named cases, seeded random
  starts and goals, and horizon, never ending on success (`terminate_on_success=False`, as
  the leaderboard forces). The recorded episodes are then the leaderboard's rollouts of the
  same agent (tests/learned/test_datasets.py checks it against `baselines.leaderboard.runner.rollout`).
* otherwise: `episodes` episodes drawn from the env's own reset distribution, episode k seeded
  with `seed + k` (the seeds of `gym.make(ENV_ID).reset(seed=seed + k)`), ending as the env
  says (success, leaving the arena, or `max_episode_steps`).

Recording is batched: all episodes run as one batch through the native vector env
(`nonholonomic_envs.envs.vector`, autoreset disabled, its numpy path, i.e. the same batched
`transition`/`observe` the single env and the leaderboard run) and the agent's batched
`predict`. `minari.DataCollector` over `gym.make` copies, one episode at a time, records the
same episodes (`record_with_collector`, the reference the batched recorder is tested against);
the batched episodes are written with `minari.create_dataset_from_buffers`, the collector's
batch counterpart.

Metadata (Minari's fields): `ref_min_score` = mean return of the `zero` agent on the same
episodes (no control), `ref_max_score` = mean return of the recorded agent, `algorithm_name`
= the agent's name, `code_permalink` = the package version and git commit, `requirements`,
the env spec (with its kwargs), and a description carrying the agent's law (its docstring's
first paragraph, with its citation), the episode seeds or the suite, and the horizon.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import json
import os
import shutil
import subprocess
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

__all__ = ["Episodes", "EpisodePlan", "dataset_id", "plan_episodes", "record", "record_plan", "record_with_collector",
           "write_dataset", "write_collected", "load", "DatasetError", "datasets_path", "episode_arrays", "episode_seeds", "content_digest"]

NAMESPACE = "nonholonomic"


class DatasetError(ValueError):
    """A dataset is missing, corrupt, or does not match what it claims to be."""


def dataset_id(env_id: str, agent: str, version: int = 0) -> str:
    """`nonholonomic/<env_id>/<agent>-v<version>`."""
    if not env_id or "/" in env_id:
        raise ValueError(f"env_id must be a registered ID without '/', got {env_id!r}")
    if not agent or "/" in agent:
        raise ValueError(f"agent must be an agent name without '/', got {agent!r}")
    return f"{NAMESPACE}/{env_id}/{agent}-v{int(version)}"


@dataclass
class Episodes:
    """Recorded episodes: per episode, observations (T_k + 1, ...), actions (T_k, m), rewards,
    terminations and truncations (T_k,); plus what the metadata needs."""

    env_id: str
    agent: str
    env_kwargs: dict[str, Any]
    observations: list[Any]
    actions: list[np.ndarray]
    rewards: list[np.ndarray]
    terminations: list[np.ndarray]
    truncations: list[np.ndarray]
    seeds: list[int | None]
    options: list[dict[str, Any] | None]
    suite: str | None = None
    horizon: int | None = None
    names: list[str] = field(default_factory=list)
    plan: Any = None

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def returns(self) -> np.ndarray:
        return np.array([float(np.sum(r)) for r in self.rewards])

    @property
    def steps(self) -> int:
        return int(sum(len(a) for a in self.actions))


# ----- which episodes -------------------------------------------------------------------------------
@dataclass(frozen=True)
class EpisodePlan:
    """Which episodes: env kwargs, horizon, per-episode seeds, starts/goals (suite mode) and names."""

    env_kwargs: dict[str, Any]
    horizon: int
    seeds: list[int | None]
    starts: np.ndarray | None
    goals: np.ndarray | None
    names: list[str]
    suite: str | None


def plan_episodes(env_id: str, episodes: int | None, suite: str | None, seed: int, env_kwargs: dict[str, Any] | None,
          config: Any = None) -> EpisodePlan:
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401

    if suite is not None:
        from baselines.leaderboard.suites import load_config, resolve

        cfg = config if config is not None and not isinstance(config, (str, Path)) else load_config(config)
        spec = resolve(cfg, env_id, suite, episodes=episodes)
        p = spec.perturbation
        if p.kind != "none":
            raise ValueError(f"suite {suite!r} perturbs the episodes ({p.describe()}); a dataset records unperturbed "
                             f"episodes: use a perturbation-free suite such as 'nominal'")
        if env_kwargs:
            raise ValueError("env_kwargs cannot be combined with suite: the suite fixes them")
        kw = {**spec.env_kwargs, "terminate_on_success": False}
        B = spec.episodes
        return EpisodePlan(kw, spec.horizon, [seed + k for k in range(B)], spec.starts, spec.goals, list(spec.names), suite)
    if episodes is None or isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    env_spec = gym.spec(env_id)
    horizon = env_spec.max_episode_steps or 400
    return EpisodePlan(dict(env_kwargs or {}), int(horizon), [int(seed) + k for k in range(int(episodes))], None, None,
                 [f"seed {int(seed) + k}" for k in range(int(episodes))], None)


def _make_agent(agent: str | Any, env: Any):
    from baselines.agents import make_agent

    return make_agent(agent, env) if isinstance(agent, str) else agent


def _agent_name(agent: str | Any) -> str:
    return agent if isinstance(agent, str) else str(getattr(agent, "name", type(agent).__name__))


# ----- batched recording ------------------------------------------------------------------------------
def record(env_id: str, agent: str | Any, episodes: int | None = None, *, suite: str | None = None, seed: int = 0,
           env_kwargs: dict[str, Any] | None = None, config: Any = None,
           progress: Callable[[int], None] | None = None) -> Episodes:
    """Record the episodes (see the module docstring) as one batch through the native vector env.

    `agent`: a registered agent name or an agent object (batched `predict`). `progress(k)` is
    called after each batched step with the number of steps made.
    """
    return record_plan(env_id, agent, plan_episodes(env_id, episodes, suite, seed, env_kwargs, config), progress)


def record_plan(env_id: str, agent: str | Any, plan: EpisodePlan, progress: Callable[[int], None] | None = None) -> Episodes:
    from gymnasium.vector import AutoresetMode

    from baselines.agents import constants_of
    from nonholonomic_envs.envs.vector import make_vector_env

    B, T = len(plan.seeds), plan.horizon
    venv = make_vector_env(env_id, B, max_episode_steps=T, autoreset_mode=AutoresetMode.DISABLED, **plan.env_kwargs)
    try:
        # the compiled step, row for row the leaderboard's and the single env's
        proto = venv.env
        ag = _make_agent(agent, proto)
        if hasattr(ag, "reset"):
            ag.reset()
        options = None if plan.starts is None else {"state": plan.starts, "goal": plan.goals}
        obs, _ = venv.reset(seed=plan.seeds, options=options)
        goal_mode = isinstance(obs, dict)
        obs_rec: list[list[Any]] = [[_row(obs, i)] for i in range(B)]
        act_rec: list[list[np.ndarray]] = [[] for _ in range(B)]
        rew_rec: list[list[float]] = [[] for _ in range(B)]
        term_rec: list[list[bool]] = [[] for _ in range(B)]
        trunc_rec: list[list[bool]] = [[] for _ in range(B)]
        live = np.ones(B, dtype=bool)
        first = np.ones(B, dtype=bool)
        none = np.zeros(B, dtype=bool)
        m = int(constants_of(proto).m)
        for k in range(T):
            a, _ = ag.predict(obs, episode_start=first if k == 0 else none, deterministic=True)
            a = np.asarray(a, dtype=np.float32).reshape(B, m)
            # an ended episode is not recorded further; it is held still (u = 0 is an equilibrium)
            a = np.where(live[:, None], a, 0.0).astype(np.float32)
            obs, r, term, trunc, _ = venv.step(a)
            for i in np.flatnonzero(live):
                obs_rec[i].append(_row(obs, i))
                act_rec[i].append(a[i].copy())
                rew_rec[i].append(float(r[i]))
                term_rec[i].append(bool(term[i]))
                trunc_rec[i].append(bool(trunc[i]))
            live &= ~(np.asarray(term) | np.asarray(trunc))
            if progress is not None:
                progress(1)
            if not live.any():
                break
    finally:
        venv.close()
    return Episodes(
        env_id=env_id, agent=_agent_name(agent), env_kwargs=plan.env_kwargs,
        observations=[_stack(o, goal_mode) for o in obs_rec],
        actions=[np.asarray(a, dtype=np.float32).reshape(-1, m) for a in act_rec],
        rewards=[np.asarray(r, dtype=np.float64) for r in rew_rec],
        terminations=[np.asarray(t, dtype=bool) for t in term_rec],
        truncations=[np.asarray(t, dtype=bool) for t in trunc_rec],
        seeds=list(plan.seeds),
        options=[None if plan.starts is None else {"state": plan.starts[i].tolist(), "goal": plan.goals[i].tolist()}
                 for i in range(B)],
        suite=plan.suite, horizon=T, names=plan.names, plan=plan,
    )


def _row(obs: Any, i: int) -> Any:
    if isinstance(obs, dict):
        return {k: np.array(v[i]) for k, v in obs.items()}
    return np.array(obs[i])


def _stack(rows: list[Any], goal_mode: bool) -> Any:
    if goal_mode:
        return {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    return np.stack(rows)


# ----- the reference: minari.DataCollector over gym.make, one episode at a time -----------------------
def record_with_collector(env_id: str, agent: str | Any, episodes: int | None = None, *, suite: str | None = None,
                          seed: int = 0, env_kwargs: dict[str, Any] | None = None, config: Any = None):
    """The same episodes through `minari.DataCollector(gym.make(...))`, one at a time (needs
    `minari[create]`); returns the collector (write it with `write_collected`), the plan and
    the episodes' returns."""
    import gymnasium as gym
    from minari import DataCollector

    import nonholonomic_envs  # noqa: F401

    plan = plan_episodes(env_id, episodes, suite, seed, env_kwargs, config)
    env = DataCollector(gym.make(env_id, max_episode_steps=plan.horizon, **plan.env_kwargs))
    ag = _make_agent(agent, env.unwrapped)
    returns = []
    for i, s in enumerate(plan.seeds):
        if hasattr(ag, "reset"):
            ag.reset()
        opts = None if plan.starts is None else {"state": plan.starts[i], "goal": plan.goals[i]}
        obs, _ = env.reset(seed=s, options=opts)
        start, ret = True, 0.0
        while True:
            a, _ = ag.predict(obs, episode_start=np.array([start]), deterministic=True)
            start = False
            obs, r, term, trunc, _ = env.step(np.asarray(a, dtype=np.float32))
            ret += float(r)
            if term or trunc:
                break
        returns.append(ret)
    return env, plan, np.asarray(returns)


# ----- writing and reading ------------------------------------------------------------------------------
@contextlib.contextmanager
def datasets_path(root: str | Path | None) -> Iterator[None]:
    """Point Minari at `root` (its MINARI_DATASETS_PATH) for the duration of the block
    (None: leave Minari's own setting)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    if root is not None:
        Path(root).mkdir(parents=True, exist_ok=True)
        os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    try:
        yield
    finally:
        if root is not None:
            if old is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = old


def _code_permalink() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("nonholonomic-envs")
    except PackageNotFoundError:
        v = "unknown"
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"nonholonomic-envs {v}" + (f" (git {commit})" if commit else "")


def _law(agent: str | Any, env: Any) -> str:
    """The first paragraph of the agent's class docstring: its law and citation."""
    ag = _make_agent(agent, env)
    doc = inspect.getdoc(type(ag)) or ""
    para = doc.split("\n\n")[0].strip()
    return " ".join(para.split())


def _requirements() -> list[str]:
    from importlib.metadata import PackageNotFoundError, version

    out = []
    for pkg in ("gymnasium", "numpy", "nonholonomic-envs"):
        try:
            out.append(f"{pkg}=={version(pkg)}")
        except PackageNotFoundError:
            pass
    return out


def episode_arrays(ep: Any) -> dict[str, Any]:
    """The arrays of one Minari `EpisodeData` (for comparisons)."""
    return {"observations": ep.observations, "actions": ep.actions, "rewards": ep.rewards,
            "terminations": ep.terminations, "truncations": ep.truncations}


def _metadata(env_id: str, agent: str, plan: EpisodePlan, returns: np.ndarray, env: Any, author: str) -> dict[str, Any]:
    """Minari's metadata arguments for the dataset of `agent`'s episodes `plan` (returns: theirs)."""
    ref_min = record_plan(env_id, "zero", plan).returns
    which = (f"the episodes of the leaderboard suite '{plan.suite}' (configs/leaderboard.yaml: cases and seeded "
             f"random starts, horizon {plan.horizon} steps, no early termination)" if plan.suite else
             f"{len(plan.seeds)} episodes from the env's own reset distribution, seeds {plan.seeds[0]}..{plan.seeds[-1]} "
             f"(gym.make(...).reset(seed=s)), at most {plan.horizon} steps")
    kw = json.dumps(plan.env_kwargs, sort_keys=True, default=str)
    description = (f"Agent '{agent}' on {env_id} (env kwargs {kw}): {_law(agent, env.unwrapped)} Recorded with "
                   f"`nonholonomic-envs dataset`: {which}. ref_min_score: the zero agent (no control) on the "
                   f"same episodes; ref_max_score: this agent.")
    return dict(eval_env=env.spec, algorithm_name=agent, author=author, code_permalink=_code_permalink(),
                ref_min_score=float(np.mean(ref_min)), ref_max_score=float(np.mean(returns)),
                description=description, requirements=_requirements())


@contextlib.contextmanager
def _writing(did: str, root: str | Path | None) -> Iterator[None]:
    from minari.storage import get_dataset_path

    with datasets_path(root):
        # a dataset is rewritten whole (a half-written one from an interrupted run included)
        old = get_dataset_path(did)
        if old.exists():
            shutil.rmtree(old)
        with warnings.catch_warnings():
            # the project has no contact address; the permalink names the code
            warnings.filterwarnings("ignore", message="`author_email` is set to None")
            yield


def write_dataset(rec: Episodes, *, root: str | Path | None = None, name: str | None = None, version: int = 0,
                  author: str = "nonholonomic-envs") -> Any:
    """Write `rec` as the Minari dataset `nonholonomic/<env>/<agent>-v<version>` under `root`
    (default: Minari's own datasets path), with `minari.create_dataset_from_buffers`; `name`
    replaces the agent's name in the ID (e.g. `hybrid-clock` for a variant). Returns the
    `MinariDataset`."""
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    import nonholonomic_envs  # noqa: F401

    if len(rec) == 0:
        raise ValueError("no episodes to write")
    did = dataset_id(rec.env_id, name or rec.agent, version)
    env = gym.make(rec.env_id, max_episode_steps=rec.horizon, **rec.env_kwargs)
    try:
        meta = _metadata(rec.env_id, rec.agent, rec.plan, rec.returns, env, author)
        buffers = [EpisodeBuffer(id=i, seed=rec.seeds[i], options=rec.options[i], observations=rec.observations[i],
                                 actions=rec.actions[i], rewards=list(rec.rewards[i]),
                                 terminations=list(rec.terminations[i]), truncations=list(rec.truncations[i]),
                                 infos={}) for i in range(len(rec))]
        with _writing(did, root):
            return minari.create_dataset_from_buffers(dataset_id=did, buffer=buffers, env=env, **meta)
    finally:
        env.close()


def write_collected(collector: Any, plan: EpisodePlan, returns: np.ndarray, env_id: str, agent: str, *,
                    root: str | Path | None = None, name: str | None = None, version: int = 0,
                    author: str = "nonholonomic-envs") -> Any:
    """Write what `record_with_collector` collected, with the same metadata as `write_dataset`."""
    did = dataset_id(env_id, name or agent, version)
    meta = _metadata(env_id, agent, plan, returns, collector.env, author)  # the wrapped env: its spec
    with _writing(did, root):
        return collector.create_dataset(did, **meta)


def load(dataset: str, *, root: str | Path | None = None, env_id: str | None = None) -> Any:
    """`minari.load_dataset(dataset)` under `root`, checked: it exists, every episode reads, the
    stored env spec is the registered env it names (or `env_id`), and the observation/action
    spaces are that env's. Raises `DatasetError` naming the dataset otherwise."""
    import gymnasium as gym
    import minari

    import nonholonomic_envs  # noqa: F401

    with datasets_path(root):
        try:
            ds = minari.load_dataset(dataset)
        except FileNotFoundError as exc:
            raise DatasetError(f"dataset {dataset!r} not found under {os.environ.get('MINARI_DATASETS_PATH')}: {exc}") from exc
        except Exception as exc:  # h5py / json errors of a damaged file
            raise DatasetError(f"dataset {dataset!r} cannot be read (corrupt or truncated): {type(exc).__name__}: {exc}") from exc
        try:
            spec = ds.spec.env_spec
            parts = dataset.split("/")
            named = parts[1] if len(parts) >= 3 and parts[0] == NAMESPACE else None
            want = env_id or named
            if spec is None or (want is not None and spec.id != want):
                raise DatasetError(f"dataset {dataset!r} was recorded on {None if spec is None else spec.id!r}, "
                                   f"not {want!r}")
            env = gym.make(spec.id, **{k: v for k, v in (spec.kwargs or {}).items()})
            try:
                if ds.spec.observation_space != env.observation_space or ds.spec.action_space != env.action_space:
                    raise DatasetError(f"dataset {dataset!r}: its observation/action spaces differ from {spec.id}'s "
                                       f"(recorded {ds.spec.observation_space} / {ds.spec.action_space}, env "
                                       f"{env.observation_space} / {env.action_space})")
            finally:
                env.close()
            n = 0
            for ep in ds.iterate_episodes():
                if len(ep.actions) != len(ep.rewards) or len(ep.actions) + 1 != _obs_len(ep.observations):
                    raise DatasetError(f"dataset {dataset!r}: episode {ep.id} has inconsistent lengths")
                n += 1
            if n != ds.total_episodes:
                raise DatasetError(f"dataset {dataset!r}: {n} episodes readable, metadata says {ds.total_episodes}")
        except DatasetError:
            raise
        except Exception as exc:
            raise DatasetError(f"dataset {dataset!r} cannot be read (corrupt or truncated): {type(exc).__name__}: {exc}") from exc
    return ds


def _obs_len(obs: Any) -> int:
    if isinstance(obs, dict):
        return len(next(iter(obs.values())))
    return len(obs)


def episode_seeds(ds: Any) -> list[int | None]:
    """The reset seed of every episode (Minari keeps it in the episode metadata)."""
    return [None if m.get("seed") is None else int(m["seed"]) for m in ds.storage.get_episode_metadata(ds.episode_indices)]


def content_digest(ds: Any) -> str:
    """SHA-256 of a dataset's episodes (every array's bytes, dtype and shape) and its metadata
    fields that do not depend on when or where it was written."""
    h = hashlib.sha256()
    for ep in ds.iterate_episodes():
        for k, v in episode_arrays(ep).items():
            for a in (v.values() if isinstance(v, dict) else [v]):
                a = np.ascontiguousarray(a)
                h.update(f"{k}{a.dtype}{a.shape}".encode())
                h.update(a.tobytes())
    meta = {k: ds.storage.metadata.get(k) for k in ("dataset_id", "algorithm_name", "ref_min_score", "ref_max_score",
                                                     "total_episodes", "total_steps", "env_spec")}
    h.update(json.dumps(meta, sort_keys=True, default=str).encode())
    return h.hexdigest()
