"""What the vehicle can know: its INS (docs/model.md §2, §3).

- ``sensors``: accelerometer, square-law gyro, depth sensor and compass models (filters, noise, ADC).
- ``suite``: the four sensors sampled from the plant's substep record after each fin cycle.
- ``ekf``: the two-state attitude EKF on filterpy and the gyro-only integrator.
- ``attitude``: the EKF's noise policies and its once-per-cycle (or sensor-rate) schedule.
- ``navigation``: dead reckoning with a fin-model speed estimate and optional position fixes.
- ``experiment``: the scripted Fig. 5 run behind ``fin-env ekf``; ``figures`` draws it.
"""
