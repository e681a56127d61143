Unicycle-v0:
  n_envs: 1
  n_timesteps: 16000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: dict(net_arch=[128, 128])
  normalize: false
  env_wrapper:
  - baselines.sb3.wrappers.UnitActions
  - baselines.sb3.wrappers.ShapedReward:
      step_penalty: 0.05
