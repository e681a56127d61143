"""Run in a fresh interpreter by tests/test_reliability.py: print a SHA-256 of a seeded rollout.

usage: python tests/_determinism_probe.py ENV_ID KWARGS_JSON SEED STEPS [AGENT]
"""

import hashlib
import json
import os
import sys

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import nonholonomic_envs  # noqa: E402,F401


def main() -> None:
    env_id, kwargs, seed, steps = sys.argv[1], json.loads(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    agent_name = sys.argv[5] if len(sys.argv) > 5 else "random"
    from baselines.agents import make_agent

    env = gym.make(env_id, **kwargs)
    agent = make_agent(agent_name, env)
    h = hashlib.sha256()
    obs, _ = env.reset(seed=seed)
    start = True
    for _ in range(steps):
        a, _ = agent.predict(np.asarray(obs)[None] if not isinstance(obs, dict) else {k: v[None] for k, v in obs.items()},
                             episode_start=np.array([start]))
        start = False
        obs, r, term, trunc, _ = env.step(a[0])
        flat = np.concatenate([np.ravel(v) for v in (obs.values() if isinstance(obs, dict) else [obs])])
        h.update(np.ascontiguousarray(flat).tobytes())
        h.update(np.float64(r).tobytes())
        h.update(np.ascontiguousarray(env.unwrapped.state, dtype=np.float64).tobytes())
        if term or trunc:
            obs, _ = env.reset()
            start = True
    print(h.hexdigest())


if __name__ == "__main__":
    main()
