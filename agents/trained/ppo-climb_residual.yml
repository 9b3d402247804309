deadzone: 0.08
env: FinUUV-Climb-v0
scale: 0.3
