# The leaderboard's suites, read by baselines/leaderboard/suites.py.
#
# A *suite* is one evaluation condition: `nominal` is the chapter's regulation problem
# (section 7.8); the others are the robustness conditions behind the chapter's conclusion that
# open-loop plans are not robust and feedback must be (section 7.8, "a practical approach ...
# requires ... a feedback control phase to guarantee robust execution").
#
# Every agent on an env is evaluated on the same fixed, seeded starts and goals (the chapter's
# cases plus `episodes` random draws from the env's own start/goal distributions), with the
# same env kwargs (so the same input bounds u_max and the same dt), the same horizon and the
# same tolerances. Episodes never end early (terminate_on_success=False is forced): the final
# error is the error at the horizon. The random draws of the perturbations are common to all
# agents (common random numbers), so differences between agents are not sampling noise.
#
# Numbers may be written as expressions of pi ("pi/3", "-pi"). Changing anything here changes
# the suite hash of the affected cells, which are then recomputed.

seed: 0
# random starts per env, in addition to the named cases (`--episodes N` overrides it)
episodes: 64

suites:
  nominal:
    description: no perturbation
  obs_noise:
    description: >-
      Gaussian sensor noise on the measured configuration q (std `linear` on lengths in m,
      `angle` on angles in rad), drawn independently at every step; the agent's observation is
      formed from the noisy q, the env integrates the true one
    obs_noise: {linear: 0.02, angle: 0.02}
  input_disturbance:
    description: >-
      additive input disturbance u_applied = u + b + w: a constant bias b per episode
      (each component +-`bias` u_max_i, random sign) plus white noise w (std `noise` u_max_i per
      step); the disturbance is external, so u_applied may exceed u_max
    input_disturbance: {bias: 0.03, noise: 0.05}
  param_mismatch:
    description: >-
      the agent's model differs from the env by 10 %: either one field of the system's
      parameters in the agent's EnvConstants.params (e.g. the wheelbase), or, for systems
      without physical parameters, an actuator calibration error u_applied = diag(gain) u
      (e.g. wheel radius +10 % scales v by 1.1, axle track +10 % scales w by 1/1.1)
    # the per-env `mismatch` entry says which; this is the fallback for envs without one
    mismatch: {input_gain: [1.1, 0.9090909090909091]}
  start_perturbed:
    description: >-
      the start is perturbed after planning: the agent's first observation is that of the
      nominal start, the true start differs by Gaussian offsets (std `linear` m, `angle` rad)
    start_perturbation: {linear: 0.1, angle: 0.1}

envs:
  Unicycle-v0:
    # env kwargs fixed for every agent (the input bounds are those of the registered env)
    env_kwargs: {dt: 0.05, u_max: [2.0, 4.0]}
    horizon: 400          # steps: 20 s
    cases:                # section 7.8.1, Figs. 7.9-7.11 and 7.13-7.14
      - {name: case I, state: [-1.0, 3.0, pi/3], goal: [0.0, 0.0, 0.0]}
      - {name: case II, state: [1.0, 3.0, pi/3], goal: [0.0, 0.0, 0.0]}
    tolerances:           # pos: |linear error|_2 (m); ang: max |angle error| (rad)
      coarse: {pos: 0.2, ang: 0.3}
      nominal: {pos: 0.05, ang: 0.1}
      fine: {pos: 0.01, ang: 0.02}
    driving_velocity: {input: 0}    # reversals (cusps) = sign changes of u1 = v
    mismatch: {input_gain: [1.1, 0.9090909090909091]}
    # environments whose observation options differ (never the dynamics or the bounds) for
    # agents that need them, e.g. a learned policy trained with clock features
    observation_variants:
      - {clock: true}

  # ----- envs of the kinematic branch (entries are used once the env is registered) -------
  RollingDisk-v0:
    env_kwargs: {dt: 0.05, u_max: [8.0, 4.0]}
    horizon: 400          # 20 s
    driving_velocity: {input: 0}    # the wheel's spin rate phidot (driving velocity rho phidot)
    mismatch: {params: {rho: 1.1}}  # the agent believes the disk radius 10 % larger
  CarLike-v0:
    # the chained-chart agents are local: the chart of section 7.8.1 holds only for
    # |theta_e| < pi/2, and half of the default starts (headings uniform on the circle) lie
    # outside it. The open-loop plans and samson park 1.5-40 % nominal (samson 1.5 %,
    # piecewise and polynomial 31 %, sinusoidal 40 %) and at most 12 % in any robustness
    # suite; iterative (the chart's agent with feedback) 35-38 %, 0 % under input
    # disturbance, and it is measured inside the default run anyway as parking's finishing
    # stage. Together about 11 s of the default run's CPU: full run only (--full).
    full_run_agents: [piecewise, polynomial, sinusoidal, samson, iterative]
    env_kwargs: {dt: 0.05, u_max: [2.0, 2.0]}
    horizon: 600          # 30 s
    cases:                # a lateral (parallel-parking) offset: the hardest direction
      - {name: parallel parking, state: [0.0, 1.0, 0.0, 0.0], goal: [0.0, 0.0, 0.0, 0.0]}
    driving_velocity: {input: 0}
    mismatch: {params: {l: 1.1}}    # wheelbase
  NTrailer-v0:
    # one trailer in the default run (the car-with-trailer parking problem); `parking` drives
    # it forward along Dubins paths (baselines/classical/trailer_parking.py). The open-loop
    # flat-output chart agents are evaluated with Taylor jets (54 s for the 15 open-loop cells
    # with two trailers, beyond the default run's budget) and do not park the train within
    # the horizon (measured in trailer.py): full run only (--full).
    full_run_agents: [piecewise, polynomial, sinusoidal, samson]
    env_kwargs: {n_trailers: 1, dt: 0.05, u_max: [1.0, 2.0]}
    horizon: 800          # 40 s
    driving_velocity: {input: 0}
    mismatch: {params: {l: 1.1}}    # the car's wheelbase
    observation_variants:     # the clone of `parking` with the elapsed time (docs/datasets.md)
      - {clock: true, clock_frequencies: [0.1]}
  ChainedForm-v0:
    # samson (time-varying feedback) converges too slowly for the 20 s horizon: 0-1.6 % in
    # every suite (coarse tolerance 5-9 %): full run only, to keep the default run's budget
    full_run_agents: [samson]
    env_kwargs: {dt: 0.05, u_max: [2.0, 2.0]}
    horizon: 400          # 20 s
    driving_velocity: {input: 0}    # v1
    mismatch: {input_gain: [1.1, 0.9090909090909091]}  # no physical parameters
    observation_variants:     # the learned policies trained with clock features (Brockett study)
      - {clock: true}
  PPR-v0:
    env_kwargs: {dt: 0.05, u_max: [2.0, 2.0]}
    horizon: 200          # 10 s; the chapter's cycle takes T = 4 s
    cases:                # section 7.8.2, Fig. 7.12: the reconfiguration gamma = pi/3
      - {name: section 7.8.2, state: [1.0, 1.0, pi/3], goal: [2.0, 1.0, 2*pi/3]}
    driving_velocity: {input: 0}
    mismatch: {params: {l: 1.1}}    # length of the third link

  # ----- dynamic level (section 7.6) and the space robot (section 7.5.2) ------------------
  UnicycleDynamic-v0:
    # dfl linearizes the position only (the heading is not controlled, and the law is
    # singular at rest, where every episode starts and ends): 0-3 % in every suite, by
    # construction; full run only, to keep the default run's budget
    full_run_agents: [dfl]
    env_kwargs: {dt: 0.05, tau_max: [4.0, 0.8]}
    horizon: 400          # 20 s
    cases:                # the chapter's unicycle cases, starting at rest
      - {name: case I, state: [-1.0, 3.0, pi/3], goal: [0.0, 0.0, 0.0]}
      - {name: case II, state: [1.0, 3.0, pi/3], goal: [0.0, 0.0, 0.0]}
    driving_velocity: {state: 3}    # v, the first reduced velocity
    # the plant's mass and inertia are not among the agent's constants; a force/torque gain
    # of 1/1.1 is exactly a robot 10 % heavier (m and J) than the agent's model
    mismatch: {input_gain: [0.9090909090909091, 0.9090909090909091]}
  SpaceRobot-v0:
    env_kwargs: {dt: 0.05, u_max: 1.0}
    horizon: 600          # 30 s
    cases:                # section 7.8.4, Figs. 7.15-7.18: (30, -30, 30) deg -> (90, 30, -30) deg
      - {name: section 7.8.4, state: [pi/6, -pi/6, pi/6], goal: [pi/2, pi/6, -pi/6]}
    mismatch: {params: {m: 1.1}}    # every body's mass 10 % larger in the agent's model
    observation_variants:     # the clone of `holonomy` with the elapsed time (docs/datasets.md)
      - {clock: true, clock_frequencies: [0.1]}
  SpaceRobotDynamic-v0:
    # torque level (section 7.7); holonomy+lift tracks the two-phase path with computed
    # torque and needs about 58 s for the chapter's case, hence the 80 s horizon
    env_kwargs: {dt: 0.05, tau_max: 2.0}
    horizon: 1600         # 80 s
    cases:
      - {name: section 7.8.4, state: [pi/6, -pi/6, pi/6], goal: [pi/2, pi/6, -pi/6]}
    mismatch: {params: {m: 1.1}}
  SpaceRobotPhysics-v0:
    # the pymunk twin steps each episode as its own rigid-body simulation (50 substeps per
    # control period): minutes per cell, so only on request (--envs SpaceRobotPhysics-v0)
    in_default_run: false
    env_kwargs: {dt: 0.05, tau_max: 2.0}
    horizon: 1600         # 80 s
    cases:
      - {name: section 7.8.4, state: [pi/6, -pi/6, pi/6], goal: [pi/2, pi/6, -pi/6]}
    mismatch: {params: {m: 1.1}}
  UnicycleGoal-v0:
    # random goals (the env's own goal distribution); the registered dt, bounds and horizon
    observation_variants:     # the HER policy trained with clock features
      - {clock: true}
