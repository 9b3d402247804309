deadzone: 0.04
env: FinUUV-Waypoint-v0
gate: ppo-waypoint_gate.npz
scale: 0.3
