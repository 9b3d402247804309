deadzone: 0.08
env: FinUUV-Turn-v0
scale: 0.3
