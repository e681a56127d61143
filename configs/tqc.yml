# TQC (sb3-contrib) hyperparameters in rl-zoo3's format, keyed by env ID (see configs/ppo.yml).
# Used by
#   python -m baselines.cli train ENV_ID --algo tqc
#   python -m rl_zoo3.train --algo tqc --env ENV_ID --gym-packages nonholonomic_envs --conf-file configs/tqc.yml
# Many parallel sub-envs of the native vector env and fewer gradient steps than env steps
# (train_freq 1 = one batched env step of all n_envs sub-envs, then gradient_steps updates):
# with n_envs 32 and gradient_steps 4, one update per 8 transitions. The training-only
# shaping terms are documented in docs/training.md.

Unicycle-v0:
  n_envs: 32
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64], n_critics=2, n_quantiles=25)"
  normalize: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        step_penalty: 0.05
        log_weight: 0.05
