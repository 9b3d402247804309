deadzone: 0.08
env: FinUUV-Hover-v0
scale: 0.3
