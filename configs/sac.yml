# SAC hyperparameters in rl-zoo3 format, keyed by env ID (see ppo.yml): the same recipe, a residual on the
# membership controller with the residual priced during training, over the same training distributions of
# degradations, reward weights and residual settings as ppo.yml's entry for each task (tests/agents/test_train.py
# holds the two files to that). SAC's own settings are the default entry's. No SAC policy is bundled: on Straight's
# 19 grid cells (seed 0) SAC passed 1, PPO 19 (README "The recipe").

faults: &faults                    # the training distribution of degradations (two-fin tasks: no dead fin, which a
                                   # two-fin vehicle cannot survive; a fin stuck at zero thrust comes closest)
  - {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.2, 1.0]}, probability: 0.35}
  - {kind: stuck_fin, fin: random, thrust: 0.0, probability: 0.02}
  - {kind: stuck_fin, fin: random, thrust: 0.5, probability: 0.02}
  - {kind: actuator_delay, cycles: 1, probability: 0.08}
  - {kind: bias_offset, fin: random, offset_deg: {uniform: [-20.0, 20.0]}, probability: 0.08}
  - {kind: drag_scale, scale: {uniform: [0.8, 2.0]}, probability: 0.1}
  - {kind: mass_error, mass_scale: {uniform: [0.9, 1.1]}, buoyancy_offset_n: {uniform: [-0.1, 0.1]}, probability: 0.08}
  - {kind: water_current, speed_mps: {uniform: [0.0, 0.06]}, direction_deg: {uniform: [0.0, 360.0]}, probability: 0.1}
  - {kind: sensor_noise, scale: {uniform: [0.5, 3.0]}, probability: 0.1}

faults_wide: &faults_wide          # the same with longer delays and a dead fin (Turn, Climb, Hover)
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

faults_turn: &faults_turn          # faults_wide with stuck fins three times as often (Turn: the stuck-at-half-thrust
                                   # cell was the one it failed with faults_wide, success 0 against the controller's 0.2)
  - {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.2, 1.0]}, probability: 0.35}
  - {kind: dead_fin, fin: random, probability: 0.02}
  - {kind: stuck_fin, fin: random, thrust: 0.0, probability: 0.04}
  - {kind: stuck_fin, fin: random, thrust: 0.5, probability: 0.08}
  - {kind: actuator_delay, cycles: 1, probability: 0.12}
  - {kind: actuator_delay, cycles: 2, probability: 0.04}
  - {kind: bias_offset, fin: random, offset_deg: {uniform: [-20.0, 20.0]}, probability: 0.08}
  - {kind: drag_scale, scale: {uniform: [0.8, 2.0]}, probability: 0.1}
  - {kind: mass_error, mass_scale: {uniform: [0.9, 1.1]}, buoyancy_offset_n: {uniform: [-0.1, 0.1]}, probability: 0.08}
  - {kind: water_current, speed_mps: {uniform: [0.0, 0.06]}, direction_deg: {uniform: [0.0, 360.0]}, probability: 0.1}
  - {kind: sensor_noise, scale: {uniform: [0.5, 3.0]}, probability: 0.1}

faults_hover: &faults_hover        # faults_wide with dead fins 7.5 times and stuck fins 1.5 times as often, more sensor
                                   # noise (Hover: 12 of 19 cells, 10 strictly better, against 11 and 2 with faults_wide)
  - {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.2, 1.0]}, probability: 0.35}
  - {kind: dead_fin, fin: random, probability: 0.15}
  - {kind: stuck_fin, fin: random, thrust: 0.0, probability: 0.03}
  - {kind: stuck_fin, fin: random, thrust: 0.5, probability: 0.03}
  - {kind: actuator_delay, cycles: 1, probability: 0.12}
  - {kind: actuator_delay, cycles: 2, probability: 0.04}
  - {kind: bias_offset, fin: random, offset_deg: {uniform: [-20.0, 20.0]}, probability: 0.08}
  - {kind: drag_scale, scale: {uniform: [0.8, 2.0]}, probability: 0.1}
  - {kind: mass_error, mass_scale: {uniform: [0.9, 1.1]}, buoyancy_offset_n: {uniform: [-0.1, 0.1]}, probability: 0.08}
  - {kind: water_current, speed_mps: {uniform: [0.0, 0.06]}, direction_deg: {uniform: [0.0, 360.0]}, probability: 0.1}
  - {kind: sensor_noise, scale: {uniform: [0.5, 3.0]}, probability: 0.12}


faults_waypoint: &faults_waypoint  # Waypoint: the fin faults its fault gate fires on (configs/ppo.yml)
  - {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.15, 0.55]}, probability: 0.6}
  - {kind: stuck_fin, fin: random, thrust: 0.0, probability: 0.12}
  - {kind: stuck_fin, fin: random, thrust: 0.5, probability: 0.12}
  - {kind: bias_offset, fin: random, offset_deg: {uniform: [-20.0, 20.0]}, probability: 0.12}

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
    degradation: *faults_turn

FinUUV-Climb-v0:
  <<: *default
  env_kwargs:
    reward_weights: {heading: 5.0, action_rate: 0.5}
    degradation: *faults_wide

FinUUV-Hover-v0:
  <<: *default
  vec_env_wrapper:
    - agents.residual.ResidualVecEnv: {scale: 0.3, penalty: 0.1, deadzone: 0.04}
  env_kwargs:
    reward_weights: {heading: 3.0, action_rate: 0.5}
    degradation: *faults_hover

FinUUV-Waypoint-v0:
  <<: *default
  vec_env_wrapper:
    - agents.residual.ResidualVecEnv: {scale: 0.3, penalty: 0.05, deadzone: 0.04}
  env_wrapper:
    - agents.shaping.TrackingTerms:
        heading_weight: 0.5
        heading_scale_deg: 60.0
        speed_weight: 10.0
        speed_scale_mps: 0.15
  env_kwargs:
    reward_weights: {action_rate: 0.5, speed: 1.0}
    degradation: *faults_waypoint
