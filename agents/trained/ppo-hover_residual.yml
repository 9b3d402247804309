deadzone: 0.04
env: FinUUV-Hover-v0
scale: 0.3
