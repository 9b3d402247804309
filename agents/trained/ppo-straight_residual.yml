env: FinUUV-Straight-v0
scale: 0.3
