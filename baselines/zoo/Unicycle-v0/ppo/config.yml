Unicycle-v0:
  n_envs: 8
  n_timesteps: 280000
  policy: MlpPolicy
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  ent_coef: 0.0
  policy_kwargs: dict(net_arch=[64, 64], log_std_init=-0.5)
  normalize: false
  env_wrapper:
  - baselines.sb3.wrappers.UnitActions
  - baselines.sb3.wrappers.ShapedReward:
      step_penalty: 0.05
