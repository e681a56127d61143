"""Stable-Baselines3 side of the baselines: training (`train`), env wrappers for training
(`wrappers`), the learned-agent adapter (`agent`) and the verified model zoo (`zoo`)."""
