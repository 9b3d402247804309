# PPO hyperparameters in rl-zoo3 format, keyed by env ID (read by `fin-env train` with yaml.safe_load and validated;
# also usable as `python -m rl_zoo3.train --algo ppo --env ID --gym-packages fin_env --conf-file configs/ppo.yml`).
# Training randomises actuator degradation so the policy meets weak fins; evaluation (fin-env robustness) uses seeds
# disjoint from the training seeds (< 1 000 000).
default: &default
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0

FinUUV-Straight-v0:                # the bundled ppo-straight: `fin-env train --algo ppo --env FinUUV-Straight-v0`
  <<: *default
  n_timesteps: !!float 4e5
  env_kwargs:
    degradation:
      - {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.2, 1.0]}, probability: 0.5}

FinUUV-Turn-v0:                    # the bundled ppo-turn: `fin-env train --algo ppo --env FinUUV-Turn-v0`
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
  n_timesteps: !!float 1e6
