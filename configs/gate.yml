# Fault gates (agents.gate; `fin-env fit-gate --env ID`): per task, the fault kinds on which the residual is switched
# on (positives) and those left to the controller (negatives), each flown `episodes` times by the controller alone.
# Hover's negatives are the kinds where its residual was worse than the controller on the grid (delays, buoyancy,
# currents, sensor noise) and the ones a residual has nothing to correct (nominal, a fin at 0.85-1, drag); its
# positives the fin faults where the residual beats it (a weak fin, a dead or stuck fin, a bias offset).
# Waypoint's positives are a severely weak fin (0.15-0.5) and a stuck one (a two-fin vehicle has no dead fin); a bias
# offset is a negative there: with it a positive (fired on 40 % of fresh episodes) the upper end of the residual's
# speed-RMS interval was 0.008-0.009 m/s over the controller's at 20 deg (limit 0.002). A fin at 0.65-1 is left to the controller (at 0.8 the
# ungated residual's speed error was 0.004 m/s worse, one episode of twenty in another orbit of the waypoint).

FinUUV-Hover-v0:
  episodes: 200
  hidden: 32
  iterations: 1500
  negative_weight: 3.0
  held_out: 60
  positives:
    weak_fin: {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.2, 0.65]}}
    dead_fin: {kind: dead_fin, fin: random}
    stuck_fin_0: {kind: stuck_fin, fin: random, thrust: 0.0}
    stuck_fin_0.3: {kind: stuck_fin, fin: random, thrust: 0.3}
    stuck_fin_0.5: {kind: stuck_fin, fin: random, thrust: 0.5}
    bias_offset: {kind: bias_offset, fin: random, offset_deg: {uniform: [-20.0, 20.0]}}
  negatives:
    nominal: []
    fin_near_nominal: {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.85, 1.0]}}
    delay_1: {kind: actuator_delay, cycles: 1}
    delay_2: {kind: actuator_delay, cycles: 2}
    drag: {kind: drag_scale, scale: {uniform: [0.8, 2.0]}}
    mass: {kind: mass_error, mass_scale: {uniform: [0.99, 1.01]}, buoyancy_offset_n: {uniform: [-0.12, 0.12]}}
    current: {kind: water_current, speed_mps: {uniform: [0.0, 0.06]}, direction_deg: {uniform: [0.0, 360.0]}}
    sensor_noise: {kind: sensor_noise, scale: {uniform: [0.5, 3.0]}}

FinUUV-Waypoint-v0:
  episodes: 200
  hidden: 32
  iterations: 1500
  negative_weight: 3.0
  held_out: 60
  positives:
    weak_fin: {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.15, 0.5]}}
    stuck_fin_0: {kind: stuck_fin, fin: random, thrust: 0.0}
    stuck_fin_0.3: {kind: stuck_fin, fin: random, thrust: 0.3}
    stuck_fin_0.5: {kind: stuck_fin, fin: random, thrust: 0.5}
  negatives:
    nominal: []
    fin_near_nominal: {kind: fin_efficiency, fin: random, efficiency: {uniform: [0.65, 1.0]}}
    bias_offset: {kind: bias_offset, fin: random, offset_deg: {uniform: [-20.0, 20.0]}}
    delay_1: {kind: actuator_delay, cycles: 1}
    delay_2: {kind: actuator_delay, cycles: 2}
    drag: {kind: drag_scale, scale: {uniform: [0.8, 2.0]}}
    mass: {kind: mass_error, mass_scale: {uniform: [0.99, 1.01]}, buoyancy_offset_n: {uniform: [-0.12, 0.12]}}
    current: {kind: water_current, speed_mps: {uniform: [0.0, 0.06]}, direction_deg: {uniform: [0.0, 360.0]}}
    sensor_noise: {kind: sensor_noise, scale: {uniform: [0.5, 3.0]}}
