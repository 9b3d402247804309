# SAC hyperparameters in rl-zoo3 format, keyed by env ID (see ppo.yml).
default: &default
  n_envs: 1
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  buffer_size: 100000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 1
  policy_kwargs:
    net_arch: [64, 64]

FinUUV-Straight-v0:
  <<: *default
  env_kwargs:
    degradation:
      - {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.2, 1.0]}, probability: 0.8}

FinUUV-Turn-v0:
  <<: *default
  env_kwargs:
    degradation:
      - {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.2, 1.0]}, probability: 0.8}

FinUUV-Climb-v0:
  <<: *default

FinUUV-Hover-v0:
  <<: *default

FinUUV-Waypoint-v0:
  <<: *default
