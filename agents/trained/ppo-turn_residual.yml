env: FinUUV-Turn-v0
scale: 0.3
