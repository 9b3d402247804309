deadzone: 0.04
env: FinUUV-Hover-v0
gate: ppo-hover_gate.npz
scale: 0.3
