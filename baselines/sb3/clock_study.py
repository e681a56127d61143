"""Do clock features change the error a learned Unicycle-v0 policy reaches?

Brockett's theorem (section 7.8, Proposition 3) rules out smooth static feedback u = alpha(q)
that asymptotically stabilizes the unicycle; an MLP policy of the goal-frame error is such a
smooth static feedback when run deterministically. With `clock=True` the policy sees
[sin(w t), cos(w t)] features and is a smooth *time-varying* feedback u = alpha(q, t), which
Brockett's condition does not forbid.

This script evaluates two PPO policies trained with the same config for the same number of
steps, without and with the clock, on the fixed evaluation set (episode k from
reset(seed=1_000_000 + k)), deterministic (mean action) and stochastic (a seeded draw from
the policy's Gaussian), in two settings:
    reach: the registered env (terminates on success) -> success rate;
    hold:  terminate_on_success=False, 400 steps (20 s) -> the final error |e|_2 where the
           closed loop is after 20 s (does it stay at the goal?).

    python -m baselines.sb3.clock_study NOCLOCK_MODEL.zip NOCLOCK_CONFIG.yml CLOCK_MODEL.zip CLOCK_CONFIG.yml --out FILE.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from baselines.sb3.agent import LearnedAgent
from baselines.sb3.train import evaluate_fixed_set

ENV_ID = "Unicycle-v0"


def evaluate(model: Path, config: Path, n_episodes: int = 100) -> dict:
    agent = LearnedAgent.from_files(model, config, None, env_id=ENV_ID, algo="ppo")
    hp = agent.read_config(config, ENV_ID)
    kw = dict(hp.get("env_kwargs") or {})
    out = {"model": str(model), "env_kwargs": kw}
    for det in (True, False):
        for setting, extra in (("reach", {}), ("hold", {"terminate_on_success": False})):
            agent.reset()
            r = evaluate_fixed_set(lambda o: agent.predict(o, deterministic=det)[0], ENV_ID, kw, n_episodes, **extra)
            fe = np.asarray(r["final_error"])
            out[f"{'deterministic' if det else 'stochastic'}/{setting}"] = {
                "success_rate": r["success_rate"],
                "final_error_p10_p50_p90": np.quantile(fe, [0.1, 0.5, 0.9]).round(4).tolist(),
                "mean_length": r["mean_length"],
            }
    return out


def main(argv: list[str] | None = None) -> int:
    import torch

    torch.set_num_threads(1)
    p = argparse.ArgumentParser(prog="python -m baselines.sb3.clock_study")
    p.add_argument("noclock_model", type=Path)
    p.add_argument("noclock_config", type=Path)
    p.add_argument("clock_model", type=Path)
    p.add_argument("clock_config", type=Path)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args(argv)
    res = {"no_clock": evaluate(a.noclock_model, a.noclock_config, a.episodes),
           "clock": evaluate(a.clock_model, a.clock_config, a.episodes),
           "eval_set": f"Unicycle-v0 reset(seed=1_000_000 + k), k < {a.episodes}"}
    a.out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
