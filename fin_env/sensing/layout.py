"""Column layout of the per-cycle sensor aggregates shared by the fused sensor kernel, the batched EKF and the envs.

One row of ``N_AGGREGATES`` float64 per vehicle and fin cycle, written by the compiled sensor kernel
(``fin_env.sensing.suite``) and read by the attitude EKF (single and batched), the dead reckoning and the
observation builders. These are exactly the ``CycleSamples`` aggregates::

    A_ACCEL_MEAN      3  cycle mean of the accelerometer samples, body x, y, z (m/s²)
    A_RATE_MEAN       2  cycle mean of the gyro samples [p̂, q̂] (rad/s)
    A_RATE_HALF0      2  mean of the gyro samples of the first half of the cycle (rad/s)
    A_RATE_HALF1      2  mean over the second half (rad/s)
    A_YAW_RATE_CYCLE  1  compass-derivative yaw rate over the cycle (rad/s)
    A_HEADING_LAST    1  last compass heading sample of the cycle, in [−π, π) (rad)
    A_HEADING_MEAN    1  circular mean of the cycle's heading samples (rad)
    A_DEPTH_LAST      1  last depth sample of the cycle (m)
    A_DEPTH_MEAN      1  mean of the cycle's depth samples (m)
"""

from __future__ import annotations

__all__ = [
    "A_ACCEL_MEAN",
    "A_DEPTH_LAST",
    "A_DEPTH_MEAN",
    "A_HEADING_LAST",
    "A_HEADING_MEAN",
    "A_RATE_HALF0",
    "A_RATE_HALF1",
    "A_RATE_MEAN",
    "A_YAW_RATE_CYCLE",
    "N_AGGREGATES",
]

A_ACCEL_MEAN = 0
A_RATE_MEAN = 3
A_RATE_HALF0 = 5
A_RATE_HALF1 = 7
A_YAW_RATE_CYCLE = 9
A_HEADING_LAST = 10
A_HEADING_MEAN = 11
A_DEPTH_LAST = 12
A_DEPTH_MEAN = 13
N_AGGREGATES = 14
