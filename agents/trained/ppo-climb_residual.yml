env: FinUUV-Climb-v0
scale: 0.3
