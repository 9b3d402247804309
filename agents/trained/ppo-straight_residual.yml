deadzone: 0.08
env: FinUUV-Straight-v0
scale: 0.3
