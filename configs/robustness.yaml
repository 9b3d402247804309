# Robustness benchmark grid for `fin-env robustness` (read with yaml.safe_load, validated by
# agents.robustness.RobustnessConfig; unknown keys are errors).
#
# Cells are task × degradation × severity; every policy flies the same `episodes` seeded episodes in every cell
# (common random numbers). Episode k of every cell uses seed `seed_base + k`: the same initial heading, commands and
# sensor noise for every policy, degradation and severity, so differences between policies and along a severity
# sweep are paired comparisons.
#
# Seeds: training (`fin-env train --seed S`, configs/ppo.yml, configs/sac.yml) uses seeds below 1 000 000; evaluation
# seeds start at seed_base = 10 000 000 (the validator rejects anything below 1 000 000), so no evaluation episode
# repeats a training episode's initial conditions or noise.

policies: [membership, 'ppo-{task}']   # the controller vs the bundled PPO; `--policies` overrides; {task} expands
                                     # per task (ppo-{task} -> ppo-straight, ppo-turn, ...); `random` is the floor
tasks: [FinUUV-Straight-v0, FinUUV-Turn-v0, FinUUV-Climb-v0, FinUUV-Waypoint-v0, FinUUV-Hover-v0]
episodes: 20                     # per cell and policy (`--episodes` overrides)
seed_base: 10000000              # evaluation seeds: seed_base .. seed_base + episodes - 1

# Each sweep is one degradation item (fin_env.degradation) with one parameter set to each severity in turn,
# listed from mild to severe; `tasks` limits a sweep to some tasks (the two-fin tasks name the fins left/right, the
# four-fin Hover front_left, ...). A task's first sweep's first severity is its nominal reference. Every degradation
# kind runs at two or more severities besides nominal on every task; a dead fin only on the four-fin Hover (a
# two-fin vehicle with a dead fin cannot hold a heading).
degradations:
  - name: left_fin_efficiency
    description: left-fin thrust efficiency (all of its forces scaled by eta)
    item: {kind: fin_efficiency, fin: left}
    parameter: efficiency
    severities: [1.0, 0.8, 0.6, 0.4, 0.2]
    tasks: &two_fin [FinUUV-Straight-v0, FinUUV-Turn-v0, FinUUV-Climb-v0, FinUUV-Waypoint-v0]
  - name: front_left_fin_efficiency
    description: front-left fin thrust efficiency
    item: {kind: fin_efficiency, fin: front_left}
    parameter: efficiency
    severities: [1.0, 0.6, 0.3]
    tasks: &four_fin [FinUUV-Hover-v0]
  - name: stuck_left_fin
    description: left fin frozen at this thrust membership (zero lift and bias), whatever the policy commands
    item: {kind: stuck_fin, fin: left, lift: 0.0, bias: 0.0}
    parameter: thrust
    severities: [0.5, 0.0]
    tasks: *two_fin
  - name: stuck_front_left_fin
    description: front-left fin frozen at this thrust membership (zero lift and bias)
    item: {kind: stuck_fin, fin: front_left, lift: 0.0, bias: 0.0}
    parameter: thrust
    severities: [0.3, 0.0]
    tasks: *four_fin
  - name: dead_fin
    description: this fin produces no force at all
    item: {kind: dead_fin}
    parameter: fin
    severities: [rear_left, front_left]
    tasks: *four_fin
  - name: actuator_delay
    description: the command of cycle k acts in cycle k + cycles
    item: {kind: actuator_delay}
    parameter: cycles
    severities: [1, 2]
  - name: left_bias_offset
    description: the left fin's bias angle off by this many degrees (a mis-mounted fin)
    item: {kind: bias_offset, fin: left}
    parameter: offset_deg
    severities: [10.0, 20.0]
    tasks: *two_fin
  - name: front_left_bias_offset
    description: the front-left fin's bias angle off by this many degrees
    item: {kind: bias_offset, fin: front_left}
    parameter: offset_deg
    severities: [10.0, 20.0]
    tasks: *four_fin
  - name: drag
    description: hull drag scaled (1.85 = the experiment's Styrofoam and wiring)
    item: {kind: drag_scale}
    parameter: scale
    severities: [1.4, 1.85]
  - name: buoyancy
    description: buoyancy off by this many newtons (a mis-trimmed vehicle; positive floats up)
    item: {kind: mass_error}
    parameter: buoyancy_offset_n
    severities: [0.05, 0.1]
  - name: cross_current
    description: constant water current flowing towards 90 deg (east), at this speed (m/s)
    item: {kind: water_current, direction_deg: 90.0}
    parameter: speed_mps
    severities: [0.03, 0.05]
  - name: sensor_noise
    description: every sensor noise standard deviation scaled (quantisation unchanged)
    item: {kind: sensor_noise}
    parameter: scale
    severities: [2.0, 3.0]

bootstrap:
  confidence: 0.95               # confidence level of the intervals in the report
  resamples: 2000                # scipy.stats.bootstrap n_resamples (BCa)
  seed: 0                        # bootstrap generator seed (the report is reproducible)

representative_episode: 0        # episode index whose trajectories are plotted (same seed for every policy)
