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
  n_envs: 8
  n_timesteps: !!float 1e6
  n_steps: 256
  batch_size: 512
  learning_rate: lin_3e-4          # linear decay to 0: without it the policy degraded after ~1 M steps
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -1.0
  env_kwargs:
    # action_rate penalises the change of the action between cycles: without it PPO's heading chattered ±3-6 deg
    # around the command (nominal heading RMS 1.8 deg against the controller's 1.4)
    reward_weights: {heading: 1.0, speed: 1.0, attitude: 0.5, effort: 0.05, action_rate: 0.5}
    degradation:
      - {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.2, 1.0]}, probability: 0.5}

FinUUV-Turn-v0:                    # the bundled ppo-turn: `fin-env train --algo ppo --env FinUUV-Turn-v0`
  <<: *default
  n_envs: 8
  n_timesteps: !!float 1e6
  n_steps: 256
  batch_size: 512
  learning_rate: lin_3e-4
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -1.0
  env_kwargs:
    reward_weights: {action_rate: 0.5}
    degradation:
      - {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.2, 1.0]}, probability: 0.8}

FinUUV-Climb-v0:
  <<: *default

FinUUV-Hover-v0:
  <<: *default

FinUUV-Waypoint-v0:
  <<: *default
  n_timesteps: !!float 1e6
