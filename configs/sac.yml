# SAC hyperparameters in rl-zoo3 format, keyed by env ID (see ppo.yml): the same recipe, a residual on the
# membership controller with the residual priced during training, over the same training distribution of
# degradations. No SAC policy is bundled: the PPO recipe is the one measured on the robustness grid (README).

faults: &faults                    # the training distribution of degradations (as in ppo.yml)
  - {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.2, 1.0]}, probability: 0.35}
  - {kind: dead_fin, fin: random, probability: 0.02}
  - {kind: stuck_fin, fin: random, thrust: 0.0, probability: 0.02}
  - {kind: stuck_fin, fin: random, thrust: 0.5, probability: 0.02}
  - {kind: actuator_delay, cycles: 1, probability: 0.12}
  - {kind: actuator_delay, cycles: 2, probability: 0.04}
  - {kind: bias_offset, fin: random, offset_deg: {uniform: [-20.0, 20.0]}, probability: 0.08}
  - {kind: drag_scale, scale: {uniform: [0.8, 2.0]}, probability: 0.1}
  - {kind: mass_error, mass_scale: {uniform: [0.9, 1.1]}, buoyancy_offset_n: {uniform: [-0.1, 0.1]}, probability: 0.08}
  - {kind: water_current, speed_mps: {uniform: [0.0, 0.06]}, direction_deg: {uniform: [0.0, 360.0]}, probability: 0.1}
  - {kind: sensor_noise, scale: {uniform: [0.5, 3.0]}, probability: 0.1}

default: &default
  n_envs: 4
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.01              # a small starting temperature: exploration around the controller's command
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -2.5
  vec_env_wrapper:
    - agents.residual.ResidualVecEnv: {scale: 0.3, penalty: 0.2, deadzone: 0.08}
  env_kwargs:
    degradation: *faults

FinUUV-Straight-v0:
  <<: *default
  env_kwargs:
    reward_weights: {heading: 1.0, speed: 1.0, attitude: 1.0, effort: 0.05, action_rate: 0.5}
    degradation: *faults

FinUUV-Turn-v0:
  <<: *default
  env_kwargs:
    reward_weights: {attitude: 1.0, action_rate: 0.5}
    degradation: *faults

FinUUV-Climb-v0:
  <<: *default
  env_kwargs:
    reward_weights: {action_rate: 0.5}
    degradation: *faults

FinUUV-Hover-v0:
  <<: *default
  env_kwargs:
    reward_weights: {action_rate: 0.5}
    degradation: *faults

FinUUV-Waypoint-v0:
  <<: *default
  env_kwargs:
    reward_weights: {action_rate: 0.5, speed: 1.0}
    degradation: *faults
