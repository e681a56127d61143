"""DAgger: a policy that imitates a classical agent on the states it reaches itself.

Behaviour cloning (`baselines.datasets.offline`) fits the expert's actions on the expert's own
trajectories, so a clone that drifts off them meets states it never saw. DAgger (Ross, Gordon
& Bagnell, "A reduction of imitation learning and structured prediction to no-regret online
learning", AISTATS 2011) rolls the current clone out, asks the expert what it would do at every
state the clone visited, adds those labels to the data and refits:

    D_0 = expert rollouts;  pi_0 = fit(D_0)
    for i = 1..K:  roll out pi_{i-1} (the expert labels each visited observation);
                   D_i = D_{i-1} + labels;  pi_i = fit(D_i), warm-started from pi_{i-1}

with beta_i = 1[i = 0], the variant the paper reports as working best in practice. The
rollouts run as one batch through the native vector env (terminate_on_success=False: the
episodes run to the horizon, so the data cover holding the goal), from seeded draws of the
env's start distribution (seeds 20000 + ..., disjoint from the zoo's fixed evaluation set at
1000000 + k and from the leaderboard's suites). The expert is a registered agent that sees only
the observations, queried on every step of every live row of the clone's trajectory, so a
stateful expert (a planner, a hysteresis mode) answers from the history it observed. Labels
that are not finite (a discontinuous law evaluated on its singular set) are dropped and
counted.

The network and its inference are `offline.OfflineAgent`'s: observation -> standardised with
the first iteration's mean and std -> MLP (ReLU) -> tanh -> u = u_max a. An MLP of the
observation is a smooth static feedback, which Brockett's condition (Proposition 3, section
7.8) rules out as an asymptotic stabilizer of these systems: the clone can at best enter and
hold the tolerance ball; a clone with clock features (`clock=True`) is time-varying.

    python -m baselines.datasets.dagger --env UnicycleDynamic-v0 --expert polar+lift --name dagger-polar-lift
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from baselines.datasets.offline import MODELS_DIR, OfflineAgent, _threads, add_to_manifest, build_policy, fit_mse, save_model
from nonholonomic_envs.cli.common import parse_kwargs
from nonholonomic_envs.envs.observation import encode_angles

__all__ = ["rollouts", "fit", "train_dagger", "main"]

SEED_BASE = 20000


def rollouts(env_id: str, env_kwargs: dict[str, Any], expert: Any, learner: Any | None, episodes: int, seed: int,
             horizon: int) -> dict[str, Any]:
    """One batch of `episodes` episodes driven by `learner` (None: by the expert), each step
    labelled by the expert: observations (k, d), the expert's physical actions (k, m), the
    number of dropped non-finite labels, and the driver's success at the horizon."""
    from gymnasium.vector import AutoresetMode

    from nonholonomic_envs.envs.vector import make_vector_env

    venv = make_vector_env(env_id, episodes, max_episode_steps=horizon, autoreset_mode=AutoresetMode.DISABLED,
                           **{**env_kwargs, "terminate_on_success": False})
    try:
        for ag in (expert, learner):
            if ag is not None and hasattr(ag, "reset"):
                ag.reset()
        obs, info = venv.reset(seed=[seed + k for k in range(episodes)])
        live = np.ones(episodes, dtype=bool)
        none = np.zeros(episodes, dtype=bool)
        first = np.ones(episodes, dtype=bool)
        m = venv.single_action_space.shape[0]
        xs, ys, dropped = [], [], 0
        success = np.asarray(info["is_success"], dtype=bool)
        for k in range(horizon):
            start = first if k == 0 else none
            label, _ = expert.predict(obs, episode_start=start, deterministic=True)
            label = np.asarray(label, dtype=float).reshape(episodes, m)
            drive = label if learner is None else np.asarray(learner.predict(obs, episode_start=start)[0], dtype=float).reshape(episodes, m)
            ok = live & np.all(np.isfinite(label), axis=1)
            dropped += int(np.count_nonzero(live & ~ok))
            xs.append(np.asarray(obs[ok], dtype=np.float32))
            ys.append(label[ok].astype(np.float32))
            # an ended row is held still (u = 0); a non-finite expert action drives nothing
            drive = np.where(live[:, None] & np.all(np.isfinite(drive), axis=1)[:, None], drive, 0.0)
            obs, _, term, trunc, info = venv.step(drive.astype(np.float32))
            success = np.where(live, np.asarray(info["is_success"], dtype=bool), success)
            live &= ~(np.asarray(term) | np.asarray(trunc))
        return {"obs": np.concatenate(xs), "action": np.concatenate(ys), "dropped": dropped,
                "success_rate": float(np.mean(success))}
    finally:
        venv.close()


def fit(net: Any, x: np.ndarray, y: np.ndarray, *, steps: int, batch_size: int, lr: float, seed: int) -> list[list[float]]:
    """`offline.fit_mse` of (x standardised, y unit actions) with minibatches drawn from `seed`."""
    import torch

    torch.manual_seed(seed)
    return fit_mse(net, torch.as_tensor(x), torch.as_tensor(y), steps=steps, batch_size=batch_size, lr=lr,
                   rng=np.random.default_rng(seed), curve_every=1000)


def train_dagger(env_id: str, expert_name: str, name: str, *, env_kwargs: dict[str, Any] | None = None, iterations: int = 5,
                 episodes: int = 200, steps: int = 10000, batch_size: int = 512, lr: float = 1e-3,
                 hidden: tuple[int, ...] = (256, 256), seed: int = 0, horizon: int | None = None,
                 zoom: Sequence[float] = (), models_dir: Path = MODELS_DIR, log: Any = print) -> dict[str, Any]:
    """Run DAgger (module docstring), save the model `name` of `env_id` under `models_dir`,
    evaluate it on the zoo's fixed set and re-hash the manifest; returns its record.

    `zoom`: scales s of the zoomed error features (`offline.build_policy`): the policy also
    sees tanh((o_k - o0_k) / s) of the observation's encoded error entries o_k.

    `iterations=0` is behaviour cloning of the expert's own rollouts. `horizon`: the episode
    length of the rollouts and of the fixed-set evaluation (default: the registered limit;
    longer where the expert needs it, e.g. the leaderboard's 80 s for SpaceRobotDynamic-v0)."""
    import gymnasium as gym
    import torch

    import nonholonomic_envs  # noqa: F401
    from baselines.agents import constants_of, make_agent
    from baselines.sb3.train import evaluate_fixed_set

    kw = dict(env_kwargs or {})
    if iterations < 0 or episodes < 1 or steps < 1:
        raise ValueError(f"iterations must be >= 0, episodes and steps >= 1, got {iterations}, {episodes}, {steps}")
    spec = gym.spec(env_id)
    horizon = int(spec.max_episode_steps) if horizon is None else int(horizon)
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    if any(not (float(z) > 0.0) for z in zoom):
        raise ValueError(f"zoom scales must be > 0, got {list(zoom)}")
    proto = gym.make(env_id, **kw)
    try:
        c = constants_of(proto)
        expert = make_agent(expert_name, proto)
        mask = tuple(proto.unwrapped.task.angle_mask)
    finally:
        proto.close()
    # the encoded error at zero (cos 0 = 1, sin 0 = 0): the origin of the zoomed features
    origin = encode_angles(np.zeros(len(mask)), mask).astype(np.float32).tolist()
    u_max = np.asarray(c.u_max, dtype=np.float32)
    t0 = time.perf_counter()
    with _threads(1):
        d = rollouts(env_id, kw, expert, None, episodes, SEED_BASE + seed * 1000, horizon)
        mean, std = d["obs"].mean(0), d["obs"].std(0) + 1e-6
        xs, ys = [(d["obs"] - mean) / std], [np.clip(d["action"] / u_max, -1.0, 1.0)]
        torch.manual_seed(seed)
        zoom_spec = {"origin": origin, "scales": [float(z) for z in zoom]} if zoom else None
        net = build_policy(xs[0].shape[1], len(u_max), hidden, {**zoom_spec, "mean": mean, "std": std} if zoom_spec else None)
        history = [{"iteration": 0, "driver": "expert", "driver_success": d["success_rate"], "labels": int(len(d["obs"])),
                    "dropped": d["dropped"]}]
        for it in range(iterations + 1):
            x, y = np.concatenate(xs), np.concatenate(ys)
            curve = fit(net, x, y, steps=steps, batch_size=batch_size, lr=lr, seed=seed + it)
            history[-1].update(fit_steps=steps, data=int(len(x)), final_loss=curve[-1][1], wall_time_s=round(time.perf_counter() - t0, 1))
            log(json.dumps(history[-1]))
            if it == iterations:
                break
            learner = OfflineAgent(c, net, mean, std, name=name)
            d = rollouts(env_id, kw, expert, learner, episodes, SEED_BASE + seed * 1000 + (it + 1) * episodes, horizon)
            net.train()
            xs.append((d["obs"] - mean) / std)
            ys.append(np.clip(d["action"] / u_max, -1.0, 1.0))
            history.append({"iteration": it + 1, "driver": "learner", "driver_success": d["success_rate"],
                            "labels": int(len(d["obs"])), "dropped": d["dropped"]})
    wall = time.perf_counter() - t0
    agent = OfflineAgent(c, net, mean, std, name=name)
    extra = "".join(f" --env-kwargs {k}={v}" if i == 0 else f" {k}={v}" for i, (k, v) in enumerate(kw.items()))
    algo = "dagger" if iterations > 0 else "bc"  # no iteration: behaviour cloning of the expert's rollouts
    rec = {"env_id": env_id, "env_kwargs": kw, "algo": algo, "expert": expert_name, "obs_dim": int(len(mean)), "m": int(c.m),
           "hidden": list(hidden), **({"zoom": zoom_spec} if zoom_spec else {}),
           "train": {"algo": algo, "iterations": iterations, "episodes_per_iteration": episodes, "horizon": horizon,
                     "fit_steps_per_iteration": steps, "batch_size": batch_size, "lr": lr, "seed": seed,
                     "wall_time_s": round(wall, 1), "history": history, "obs_mean": mean.tolist(), "obs_std": std.tolist()},
           "eval_horizon": horizon,
           "command": f"python -m baselines.datasets.dagger --env {env_id} --expert {expert_name} --name {name}"
                      f" --iterations {iterations} --episodes {episodes} --steps {steps} --seed {seed}"
                      + (f" --horizon {horizon}" if horizon != spec.max_episode_steps else "")
                      + (f" --hidden {' '.join(map(str, hidden))}" if tuple(hidden) != (256, 256) else "")
                      + (f" --zoom {' '.join(map(str, zoom))}" if zoom else "") + extra}
    rec["eval"] = evaluate_fixed_set(lambda o: agent.predict(o)[0], env_id, kw, 100, max_episode_steps=horizon)
    rel = f"{env_id}/{name}"
    save_model(net, rec, Path(models_dir) / rel)
    add_to_manifest(Path(models_dir), {"env_id": env_id, "name": name, "algo": algo, "dir": rel, "env_kwargs": kw})
    return rec


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.datasets.dagger", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", required=True)
    p.add_argument("--expert", required=True, help="a registered agent that applies to the env")
    p.add_argument("--name", required=True)
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="K=V")
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--steps", type=int, default=10000, help="gradient steps per fit")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hidden", type=int, nargs="+", default=[256, 256], help="hidden layer widths")
    p.add_argument("--horizon", type=int, default=None, help="episode length (default: the registered limit)")
    p.add_argument("--zoom", type=float, nargs="*", default=[], metavar="S",
                   help="scales of zoomed error features tanh((o - o0) / s) beside the standardised observation")
    p.add_argument("--models-dir", type=Path, default=MODELS_DIR)
    args = p.parse_args(argv)
    rec = train_dagger(args.env, args.expert, args.name, env_kwargs=parse_kwargs(args.env_kwargs), iterations=args.iterations,
                       episodes=args.episodes, steps=args.steps, seed=args.seed, horizon=args.horizon, hidden=tuple(args.hidden),
                       zoom=tuple(args.zoom), models_dir=args.models_dir)
    ev = rec["eval"]
    print(f"{args.name}: {rec['train']['wall_time_s']} s; fixed set {100 * ev['success_rate']:.0f} % success, "
          f"median final error {ev['median_final_error']:.3g}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
