"""Training sweeps on Ray Tune: seeds x config variants, each trial one `train` run directory.

Backend of `nonholonomic-envs sweep ENV_ID --algo ALGO --seeds 0-4 [--grid KEY=V1,V2 ...]
[--ray ADDRESS] [--asha]`.

* The grid's variants are the Cartesian product of the `--grid` lists over the config entry
  of `configs/<algo>.yml` (keys: the entry's hyperparameters, any rl-zoo3 key or algorithm
  argument, or `env_kwargs.NAME`). Each variant's effective entry is written to
  `OUT/configs/<variant>.yml` (itself an rl-zoo3 config) and checked up front
  (`train.prepare`), so a bad key fails before anything starts.
* Every (variant, seed) is one Ray Tune trial (1 CPU, `grid_search`) that calls
  `baselines.sb3.train.train` on `OUT/runs/<variant>/s<seed>`: the same run directory
  `nonholonomic-envs train` writes (model, config.yml, evaluations on the fixed set,
  checkpoints, TensorBoard, summary.json). After each evaluation the trial reports to Tune,
  at `timesteps`, the fixed evaluation set's `eval_mean_return` (the training reward, as
  EvalCallback measures it) and `eval_success_rate` (deterministic policy).
* `--asha`: Tune's ASHA scheduler stops the weaker trials early on `eval_mean_return` (a
  success rate is often 0 for every trial at the first rungs and would rank nothing; time
  attribute: training steps; grace period a quarter of the budget, reduction factor 2). A
  stopped trial keeps its run directory up to its last evaluation, without a final model.
* Resume: the Tune experiment lives in `OUT/tune`. Running the same sweep again restores it
  (`Tuner.restore`): finished trials are kept, unfinished and errored ones are started again,
  and a trial whose run directory has a checkpoint continues from it (`train(resume=True)`).
  A different sweep definition in the same OUT is refused.
* At the end (and on `summarize(OUT)`): `OUT/summary.csv`, `OUT/SUMMARY.md` and
  `OUT/summary.json` (per variant: seeds, mean and spread of the final fixed-set success rate
  and of the wall time) and `OUT/learning_curves.png` (fixed-set success rate over training
  steps: every seed and the mean per variant).

On a cluster of several machines every node writes its trials' run directories at the same
absolute path: give OUT on a filesystem all nodes share (as Tune's own storage_path needs).

Side by side: rl-zoo3's own Optuna search runs on the same config files,
`python -m rl_zoo3.train --algo ppo --env Unicycle-v0 --gym-packages nonholonomic_envs
--conf-file configs/ppo.yml -optimize --n-trials N --sampler tpe --pruner median -n STEPS`;
it samples rl-zoo3's search space for the algorithm and ranks trials by mean evaluation reward,
where a sweep trains an explicit grid over seeds and compares fixed-set success rates.
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import yaml

__all__ = ["parse_seeds", "parse_grid", "variants", "variant_label", "SweepSpec", "sweep", "summarize", "run_trial"]

METRIC = "eval_mean_return"
TIME_ATTR = "timesteps"


# ----- the sweep definition ------------------------------------------------------------------
def parse_seeds(text: str) -> list[int]:
    """'0-4' -> [0, 1, 2, 3, 4]; '0,3,7' and '0-2,5' too (no duplicates, order kept)."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", part)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            if b < a:
                raise ValueError(f"--seeds: range {part!r} is empty (end before start)")
            new = list(range(a, b + 1))
        elif part.isdigit():
            new = [int(part)]
        else:
            raise ValueError(f"--seeds must be like 0-4 or 0,3,7 (non-negative integers), got {text!r}")
        seeds += [s for s in new if s not in seeds]
    return seeds


def _split_top_level(text: str) -> list[str]:
    """Split at commas outside brackets and quotes: 'dict(a=[1, 2]),3' -> ['dict(a=[1, 2])', '3']."""
    out, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_grid(items: Iterable[str] | None) -> dict[str, list[Any]]:
    """['learning_rate=1e-3,3e-4', 'env_kwargs.clock=True,False'] -> {key: [values]}."""
    from nonholonomic_envs.cli.common import parse_value

    grid: dict[str, list[Any]] = {}
    for item in items or []:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or not key or not values.strip():
            raise ValueError(f"--grid entries must be KEY=V1,V2,..., got {item!r}")
        if key in grid:
            raise ValueError(f"--grid: key {key!r} given twice")
        vals = [parse_value(v) for v in _split_top_level(values)]
        if any(v == "" for v in vals):
            raise ValueError(f"--grid {item!r}: empty value")
        grid[key] = vals
    return grid


def variants(grid: dict[str, list[Any]]) -> list[dict[str, Any]]:
    """The Cartesian product of the grid (one empty variant for an empty grid)."""
    keys = list(grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]


def variant_label(variant: dict[str, Any]) -> str:
    """A directory-safe name: 'learning_rate=0.001_batch_size=64'; 'base' for no variation."""
    if not variant:
        return "base"
    text = "_".join(f"{k}={v}" for k, v in variant.items())
    return "".join(ch if ch.isalnum() or ch in "._+=-" else "-" for ch in text)


def apply_variant(hp: dict[str, Any], variant: dict[str, Any]) -> dict[str, Any]:
    hp = copy.deepcopy(hp)
    for k, v in variant.items():
        if k.startswith("env_kwargs."):
            hp["env_kwargs"] = {**dict(hp.get("env_kwargs") or {}), k.split(".", 1)[1]: v}
        else:
            hp[k] = v
    return hp


@dataclass
class SweepSpec:
    """Everything that defines a sweep (stored as OUT/sweep.json; a resume must match it)."""

    env_id: str
    algo: str
    seeds: list[int]
    grid: dict[str, list[Any]] = field(default_factory=dict)
    config: str = ""
    timesteps: int | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_freq: int | None = None
    eval_episodes: int = 50
    final_eval_episodes: int = 100
    checkpoint_freq: int | None = None
    vec: str = "native"
    asha: bool = False

    def to_json(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self), default=repr))


def _trials(spec: SweepSpec, out: Path) -> list[dict[str, Any]]:
    from baselines.sb3.train import load_hyperparams, prepare

    base = load_hyperparams(spec.config, spec.env_id)
    if spec.env_kwargs:
        base["env_kwargs"] = {**dict(base.get("env_kwargs") or {}), **spec.env_kwargs}
    if spec.timesteps is not None:
        base["n_timesteps"] = int(spec.timesteps)
    trials = []
    (out / "configs").mkdir(parents=True, exist_ok=True)
    labels: set[str] = set()
    for v in variants(spec.grid):
        hp = apply_variant(base, v)
        try:
            prepare(spec.algo, hp, spec.env_id)
        except ValueError as exc:
            raise ValueError(f"variant {variant_label(v)}: {exc}") from exc
        label = variant_label(v)
        if label in labels:
            raise ValueError(f"two grid variants share the directory name {label!r}")
        labels.add(label)
        hp_file = out / "configs" / f"{label}.yml"
        hp_file.write_text(yaml.safe_dump({spec.env_id: hp}, sort_keys=False))
        for seed in spec.seeds:
            trials.append({
                "label": label, "variant": json.loads(json.dumps(v, default=repr)), "seed": int(seed),
                "env_id": spec.env_id, "algo": spec.algo, "hp_file": str(hp_file),
                "run_dir": str(out / "runs" / label / f"s{seed}"), "n_timesteps": int(float(hp["n_timesteps"])),
                "eval_freq": spec.eval_freq, "eval_episodes": spec.eval_episodes,
                "final_eval_episodes": spec.final_eval_episodes, "checkpoint_freq": spec.checkpoint_freq, "vec": spec.vec,
            })
    return trials


# ----- one trial (runs in a Ray worker) ---------------------------------------------------------
def _final_metrics(summary: dict[str, Any], run_dir: Path) -> dict[str, Any]:
    d = np.load(run_dir / "evaluations.npz")
    last = {METRIC: float(np.mean(d["results"][-1])), "eval_success_rate": float(np.mean(d["successes"][-1]))} if len(d["timesteps"]) else {}
    return {**last, TIME_ATTR: int(summary["timesteps"]), "final_success_rate": summary["final_success_rate"],
            "wall_time_s": summary["wall_time_s"], "finished": True}


def run_trial(config: dict[str, Any], trials: Sequence[dict[str, Any]] = ()) -> None:
    """Tune function trainable: one `train` run, trial `trials[config["trial"]]` (or `config`
    itself when no list is bound); reports after each fixed-set evaluation."""
    from ray import tune
    from stable_baselines3.common.callbacks import BaseCallback

    import nonholonomic_envs  # noqa: F401  (registers the envs in this worker)
    from baselines.sb3.train import _latest_checkpoint, train

    t = trials[int(config["trial"])] if trials else config
    run_dir = Path(t["run_dir"])
    done = run_dir / "summary.json"
    if done.exists():  # finished before the sweep was interrupted: report it, do not retrain
        tune.report(_final_metrics(json.loads(done.read_text()), run_dir))
        return

    class Report(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= int(t["n_timesteps"]):
                return True  # the last evaluation: reported with the final one, after the run is saved
            ev = self.parent
            succ = getattr(ev, "evaluations_successes", None)
            rate = float(np.mean(succ[-1])) if succ else float("nan")
            tune.report({METRIC: float(ev.last_mean_reward), "eval_success_rate": rate, TIME_ATTR: int(self.num_timesteps),
                         "finished": False})
            return True

    resume = _latest_checkpoint(run_dir / "checkpoints") is not None
    cmd = f"nonholonomic-envs sweep trial {t['label']} seed {t['seed']}"
    res = train(t["env_id"], t["algo"], config=t["hp_file"], seed=int(t["seed"]), out=run_dir, resume=resume,
                eval_freq=t["eval_freq"], n_eval_episodes=int(t["eval_episodes"]),
                n_final_eval_episodes=int(t["final_eval_episodes"]), checkpoint_freq=t["checkpoint_freq"],
                progress_bar=False, command=cmd, vec=t["vec"], after_eval=Report())
    tune.report(_final_metrics(res.summary, run_dir))


# ----- the driver -------------------------------------------------------------------------------
@dataclass
class SweepResult:
    out: Path
    summary: dict[str, Any]
    errors: list[str]


def _check_definition(out: Path, spec: SweepSpec) -> None:
    """Refuse to resume a different sweep in the same directory."""
    f = out / "sweep.json"
    if f.exists():
        old = json.loads(f.read_text())
        if old != spec.to_json():
            diff = sorted(k for k in set(old) | set(spec.to_json()) if old.get(k) != spec.to_json().get(k))
            raise ValueError(f"{out} holds a different sweep (differs in {diff}); choose another --out")


def sweep(
    env_id: str,
    algo: str,
    seeds: Sequence[int],
    grid: dict[str, list[Any]] | None = None,
    *,
    out: str | Path | None = None,
    address: str | None = None,
    asha: bool = False,
    config: str | Path | None = None,
    timesteps: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    eval_freq: int | None = None,
    eval_episodes: int = 50,
    final_eval_episodes: int = 100,
    checkpoint_freq: int | None = None,
    vec: str = "native",
    cpus_per_trial: float = 1.0,
    verbose: int = 1,
    num_cpus: int | None = None,
) -> SweepResult:
    """Run (or resume) the sweep; see the module docstring. address: None = a new local Ray
    instance (num_cpus, default all), else the cluster to join; an existing connection is used."""
    from baselines.leaderboard.distributed import connect, require_ray
    from baselines.sb3.train import ALGOS, VEC_KINDS, config_path

    ray = require_ray()
    from ray import tune

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    if vec not in VEC_KINDS:
        raise ValueError(f"vec must be one of {list(VEC_KINDS)}, got {vec!r}")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must name at least one seed")
    if cpus_per_trial <= 0:
        raise ValueError(f"cpus_per_trial must be > 0, got {cpus_per_trial}")
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401

    if env_id not in gym.registry:
        raise ValueError(f"unknown env id {env_id!r}; see `nonholonomic-envs list`")
    cfg = Path(config) if config is not None else config_path(algo)
    spec = SweepSpec(env_id, algo, seeds, dict(grid or {}), str(Path(cfg).resolve()), timesteps, dict(env_kwargs or {}),
                     eval_freq, int(eval_episodes), int(final_eval_episodes), checkpoint_freq, vec, bool(asha))
    out = Path(out) if out is not None else Path("runs") / "sweeps" / algo / env_id
    out = out.resolve()
    _check_definition(out, spec)
    trials = _trials(spec, out)  # checks every variant before anything is recorded
    (out / "sweep.json").write_text(json.dumps(spec.to_json(), indent=1))
    budget = max(t["n_timesteps"] for t in trials)

    owned = connect(address, num_cpus)
    try:
        # the trial definitions go to the workers once (object store); the search space is
        # their index, which keeps Tune's tables and directory names short
        trainable = tune.with_resources(tune.with_parameters(run_trial, trials=trials), {"cpu": cpus_per_trial})
        name = lambda tr: f"{trials[tr.config['trial']]['label']}_s{trials[tr.config['trial']]['seed']}"  # noqa: E731
        exp = out / "tune"
        if tune.Tuner.can_restore(str(exp)):
            tuner = tune.Tuner.restore(str(exp), trainable=trainable, resume_unfinished=True, resume_errored=True)
        else:
            scheduler = None
            if asha:
                from ray.tune.schedulers import ASHAScheduler

                # max_t past the budget: the scheduler never stops a trial that reached it (its
                # final evaluation and summary come after the last training step)
                scheduler = ASHAScheduler(time_attr=TIME_ATTR, max_t=budget + 1, grace_period=max(budget // 4, 1), reduction_factor=2)
            tuner = tune.Tuner(
                trainable,
                param_space={"trial": tune.grid_search(list(range(len(trials))))},
                tune_config=tune.TuneConfig(metric=METRIC, mode="max", scheduler=scheduler,
                                            trial_dirname_creator=lambda tr: f"{name(tr)}_{tr.trial_id}", trial_name_creator=name),
                run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=verbose,
                                          failure_config=tune.FailureConfig(max_failures=2)),
            )
        results = tuner.fit()
        errors = [f"{r.path}: {type(r.error).__name__}: {str(r.error).splitlines()[0] if str(r.error) else ''}"
                  for r in results if r.error is not None]
    finally:
        if owned:
            ray.shutdown()
    summary = summarize(out)
    return SweepResult(out, summary, errors)


# ----- the summary ------------------------------------------------------------------------------
def _spread(x: list[float]) -> dict[str, float | None]:
    if not x:
        return {"mean": None, "std": None, "min": None, "max": None}
    a = np.asarray(x, dtype=float)
    return {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else 0.0, "min": float(a.min()), "max": float(a.max())}


def _curve(run_dir: Path) -> tuple[list[int], list[float]]:
    f = run_dir / "evaluations.npz"
    if not f.exists():
        return [], []
    d = np.load(f)
    if "successes" not in d or not len(d["successes"]):
        return [], []
    return [int(t) for t in d["timesteps"]], [float(s) for s in np.mean(d["successes"], axis=1)]


def summarize(out: str | Path) -> dict[str, Any]:
    """Summary table and learning-curve plot of the sweep in `out` (from its run directories)."""
    out = Path(out)
    spec = json.loads((out / "sweep.json").read_text())
    rows = []
    per_variant = []
    for v in variants(spec["grid"]):
        label = variant_label(v)
        runs = []
        for seed in spec["seeds"]:
            rd = out / "runs" / label / f"s{seed}"
            sf = rd / "summary.json"
            steps, rate = _curve(rd)
            if sf.exists():
                s = json.loads(sf.read_text())
                runs.append({"seed": seed, "status": "finished", "final_success_rate": s["final_success_rate"],
                             "final_success_rate_stochastic": s.get("final_success_rate_stochastic"),
                             "wall_time_s": s["wall_time_s"], "timesteps": s["timesteps"], "curve": [steps, rate]})
            else:
                runs.append({"seed": seed, "status": f"stopped at {steps[-1]} steps" if steps else "not run",
                             "final_success_rate": None, "wall_time_s": None, "timesteps": steps[-1] if steps else 0,
                             "curve": [steps, rate]})
        fin = [r for r in runs if r["status"] == "finished"]
        succ = _spread([r["final_success_rate"] for r in fin])
        wall = _spread([r["wall_time_s"] for r in fin])
        row = {"variant": label, **{k: json.dumps(val) if not isinstance(val, (int, float, str)) else val for k, val in v.items()},
               "seeds": len(runs), "finished": len(fin),
               **{f"success_{k}": val for k, val in succ.items()}, **{f"wall_time_s_{k}": val for k, val in wall.items()}}
        rows.append(row)
        per_variant.append({"variant": label, "params": v, "runs": runs, "success": succ, "wall_time_s": wall})
    summary = {"env_id": spec["env_id"], "algo": spec["algo"], "seeds": spec["seeds"], "grid": spec["grid"],
               "success": "final success rate on the fixed evaluation set (deterministic policy, "
                          f"{spec['final_eval_episodes']} episodes)", "variants": per_variant}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    cols = ["variant", *spec["grid"].keys(), "seeds", "finished", "success_mean", "success_std", "success_min", "success_max",
            "wall_time_s_mean", "wall_time_s_std", "wall_time_s_min", "wall_time_s_max"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    (out / "summary.csv").write_text(buf.getvalue())
    (out / "SUMMARY.md").write_text(_markdown(spec, rows, per_variant))
    _plot(out / "learning_curves.png", spec, per_variant)
    return summary


def _fmt(x: Any, pct: bool = False) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return f"{100 * x:.1f}" if pct else f"{x:.1f}"


def _markdown(spec: dict[str, Any], rows: list[dict[str, Any]], per_variant: list[dict[str, Any]]) -> str:
    lines = [f"# Sweep: {spec['algo']} on {spec['env_id']}", "",
             f"Seeds {spec['seeds']}; grid {spec['grid'] or '(none: the config entry as is)'}; config `{spec['config']}`"
             + (f"; {spec['timesteps']} steps" if spec.get("timesteps") else "") + (" ; ASHA early stopping" if spec.get("asha") else "") + ".",
             f"Success: final success rate on the fixed evaluation set (deterministic policy, {spec['final_eval_episodes']} episodes), "
             "mean ± standard deviation over the finished seeds [min–max]; wall time of each training run.", "",
             "| variant | finished / seeds | success [%] | wall time [s] | per seed (success %) |", "|---|---:|---:|---:|---|"]
    for r, pv in zip(rows, per_variant):
        per_seed = ", ".join(f"s{x['seed']}: {_fmt(x['final_success_rate'], True)}" if x["status"] == "finished" else f"s{x['seed']}: {x['status']}"
                             for x in pv["runs"])
        lines.append(f"| `{r['variant']}` | {r['finished']} / {r['seeds']} | {_fmt(r['success_mean'], True)} ± {_fmt(r['success_std'], True)} "
                     f"[{_fmt(r['success_min'], True)}–{_fmt(r['success_max'], True)}] | "
                     f"{_fmt(r['wall_time_s_mean'])} ± {_fmt(r['wall_time_s_std'])} | {per_seed} |")
    lines += ["", "Learning curves (fixed-set success rate over training steps, every seed and their mean at each step): `learning_curves.png`.", ""]
    return "\n".join(lines)


def _plot(png: Path, spec: dict[str, Any], per_variant: list[dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, pv in enumerate(per_variant):
        color = colors[i % len(colors)]
        curves = [r["curve"] for r in pv["runs"] if r["curve"][0]]
        for steps, rate in curves:
            ax.plot(steps, 100 * np.asarray(rate), color=color, alpha=0.3, lw=0.8)
        if curves:
            # mean at each evaluation step over the seeds that reached it (ASHA stops some early)
            steps_all = sorted(set().union(*(set(s) for s, _ in curves)))
            m = [np.mean([r[s.index(c)] for s, r in curves if c in s]) for c in steps_all]
            ax.plot(steps_all, 100 * np.asarray(m), "o-", color=color, ms=3, lw=1.8, label=f"{pv['variant']} (mean of {len(curves)} seeds)")
    ax.set_xlabel("training steps")
    ax.set_ylabel("success on the fixed set [%]")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.set_title(f"{spec['algo']} on {spec['env_id']}: seeds {spec['seeds']}")
    if any(r["curve"][0] for pv in per_variant for r in pv["runs"]):
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
