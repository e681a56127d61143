# SAC hyperparameters in rl-zoo3's format, keyed by env ID (see configs/ppo.yml).
# The *Goal-v0 entries are HER settings (rl-zoo3 has no separate HER algorithm: HER is SAC
# with replay_buffer_class: HerReplayBuffer); `nonholonomic-envs train ... --algo her-sac`
# reads them from this file.

Unicycle-v0:
  # 16 native sub-envs, 4 updates per batched step (one update per 4 transitions).
  # Episodes run to the time limit (the leaderboard's task: inside the tolerance at the
  # horizon) and every step inside the tolerance pays success_bonus (docs/training.md).
  # The earlier zoo models Unicycle-v0/sac and sac-native16 keep their settings in their
  # own config.yml.
  n_envs: 16
  n_timesteps: !!float 8e4
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64])"
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        log_scale: 0.02
        success_bonus: 0.1

ChainedForm-v0:
  # the Unicycle-v0 recipe
  n_envs: 16
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64])"
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        log_scale: 0.02
        success_bonus: 0.1

PPR-v0:
  # the Unicycle-v0 recipe (200-step episodes)
  n_envs: 16
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64])"
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        log_scale: 0.02
        success_bonus: 0.1

UnicycleDynamic-v0:
  # the Unicycle-v0 recipe (second-order plant)
  n_envs: 16
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64])"
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        log_scale: 0.02
        success_bonus: 0.1

CarLike-v0:
  # the Unicycle-v0 recipe (600-step episodes); the zoo model CarLike-v0/sac keeps its
  # earlier settings in its own config.yml
  n_envs: 16
  n_timesteps: !!float 8e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 4000
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64])"
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        log_scale: 0.02
        success_bonus: 0.1

SpaceRobot-v0:
  # the Unicycle-v0 recipe (600-step episodes); the zoo model SpaceRobot-v0/sac keeps its
  # earlier settings in its own config.yml
  n_envs: 16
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
  policy_kwargs: "dict(net_arch=[64, 64])"
  normalize: false
  env_kwargs:
    terminate_on_success: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.ShapedReward:
        log_weight: 0.1
        log_scale: 0.02
        success_bonus: 0.1

UnicycleGoal-v0:
  # HER ('future', 4 sampled goals) with the policy in the goal frame (GoalFrameExtractor:
  # the unicycle is SE(2)-invariant, so every relabelled goal teaches the same map) and the
  # Unicycle-v0 recipe's shaping written as a function of the goals (GoalShapedReward, so HER
  # relabels it too) on the registered sparse reward; 16 native sub-envs, one update per 4
  # transitions. The zoo model UnicycleGoal-v0/her-sac keeps its earlier settings in its own
  # config.yml.
  n_envs: 16
  n_timesteps: !!float 1.5e5
  policy: 'MultiInputPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 8000  # after the first episodes end (16 x 400 steps): HER samples finished episodes
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64], features_extractor_class=GoalFrameExtractor)"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  normalize: false
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
    - baselines.sb3.wrappers.GoalShapedReward:
        log_weight: 0.1
        log_scale: 0.02
        success_bonus: 0.1

CarLikeGoal-v0:
  n_envs: 1
  n_timesteps: !!float 3e5
  policy: 'MultiInputPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  policy_kwargs: "dict(net_arch=[256, 256])"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  normalize: false
  env_kwargs:
    out_of_bounds_penalty: 700.0
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions

SpaceRobotGoal-v0:
  n_envs: 1
  n_timesteps: !!float 3e5
  policy: 'MultiInputPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  policy_kwargs: "dict(net_arch=[256, 256])"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  normalize: false
  env_kwargs:
    out_of_bounds_penalty: 700.0
  env_wrapper:
    - baselines.sb3.wrappers.UnitActions
