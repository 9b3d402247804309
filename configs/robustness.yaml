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
                                     # per task (ppo-{task} -> ppo-straight, ppo-turn); `random` is the floor
tasks: [FinUUV-Straight-v0, FinUUV-Turn-v0]
episodes: 20                     # per cell and policy (`--episodes` overrides)
seed_base: 10000000              # evaluation seeds: seed_base .. seed_base + episodes - 1

# Each sweep is one degradation item (fin_env.degradation) with one parameter set to each severity in turn,
# listed from mild to severe. The first severity of the first sweep is the nominal reference of the report.
degradations:
  - name: left_fin_efficiency
    description: left-fin thrust efficiency (all of its forces scaled by eta)
    item: {kind: fin_efficiency, fin: left}
    parameter: efficiency
    severities: [1.0, 0.8, 0.6, 0.4, 0.2]
  - name: stuck_left_fin
    description: left fin frozen at zero thrust and lift, whatever the policy commands
    item: {kind: stuck_fin, fin: left, lift: 0.0, bias: 0.0}
    parameter: thrust
    severities: [0.0]
  - name: drag
    description: hull drag +85 % (the experiment's Styrofoam and wiring)
    item: {kind: drag_scale}
    parameter: scale
    severities: [1.85]
  - name: cross_current
    description: constant water current flowing towards 90 deg (east)
    item: {kind: water_current, direction_deg: 90.0}
    parameter: speed_mps
    severities: [0.05]

bootstrap:
  confidence: 0.95               # confidence level of the intervals in the report
  resamples: 2000                # scipy.stats.bootstrap n_resamples (BCa)
  seed: 0                        # bootstrap generator seed (the report is reproducible)

representative_episode: 0        # episode index whose trajectories are plotted (same seed for every policy)
