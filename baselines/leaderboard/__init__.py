"""The leaderboard: classical vs learned agents on fixed, seeded suites.

`suites` reads `configs/leaderboard.yaml` into hashable cell definitions, `metrics` computes
the per-episode metrics from recorded batches, `runner` evaluates (env, agent, suite) cells
as single batches and stores each atomically (resumable), `report` writes LEADERBOARD.md,
leaderboard.csv and the plots. The command line is `nonholonomic-envs leaderboard`.
"""
