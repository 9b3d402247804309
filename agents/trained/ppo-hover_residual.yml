env: FinUUV-Hover-v0
scale: 0.3
