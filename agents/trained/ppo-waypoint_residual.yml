deadzone: 0.08
env: FinUUV-Waypoint-v0
scale: 0.3
