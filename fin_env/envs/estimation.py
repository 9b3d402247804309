"""What the vehicle knows at the end of each fin cycle: the ``Estimate`` every observation is built from.

Two sources fill the same fields: ``TruthEstimator`` (the true state, for the ``truth`` observation mode and for
rewards and metrics) and the onboard INS (sensors, attitude EKF, compass, depth, dead reckoning; see
``fin_env.sensing``) for the ``ekf`` and ``raw_sensors`` modes.
"""

from __future__ import annotations

import numpy as np

from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT
from fin_env.dynamics.plant import Plant
from fin_env.dynamics.rigid_body import euler_from_quaternion
from fin_env.sensing.estimate import Estimate

__all__ = ["Estimate", "TruthEstimator", "specific_force"]


def specific_force(record_x: np.ndarray, record_xdot: np.ndarray, gravity: float) -> np.ndarray:
    """Body specific force f_b = ν̇₁ + ω × ν₁ − g·Rᵀe₃ at every recorded substep, shape (n, 3)."""
    q = record_x[:, I_QUAT : I_QUAT + 4]
    v = record_x[:, I_NU : I_NU + 3]
    w = record_x[:, I_NU + 3 : I_NU + 6]
    down = np.column_stack(
        [
            2.0 * (q[:, 1] * q[:, 3] - q[:, 0] * q[:, 2]),
            2.0 * (q[:, 2] * q[:, 3] + q[:, 0] * q[:, 1]),
            1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2),
        ]
    )
    return record_xdot[:, I_NU : I_NU + 3] + np.cross(w, v) - gravity * down


class TruthEstimator:
    """The true state, in the ``Estimate`` form (cycle averages where the INS would average)."""

    def __init__(self, gravity: float) -> None:
        self.gravity = gravity

    def reset(self, plant: Plant) -> Estimate:
        """The estimate at the start of an episode (from the initial state alone)."""
        x = plant.state
        phi, theta, psi = euler_from_quaternion(*x[I_QUAT : I_QUAT + 4])
        accel = specific_force(x[None, :], np.zeros((1, x.size)), self.gravity)[0]
        return Estimate(
            phi,
            theta,
            psi,
            x[I_NU + 3],
            x[I_NU + 4],
            x[I_NU + 5],
            x[I_POS + 2],
            0.0,
            x[I_NU],
            x[I_POS : I_POS + 3].copy(),
            accel,
        )

    def update(self, plant: Plant, with_accel: bool = True) -> Estimate:
        """After ``plant.step_cycle``.

        ``with_accel=False`` skips the specific force (only the truth observation needs it): most of the cost here.
        """
        x, rec = plant.state, plant.record_x
        phi, theta, psi = euler_from_quaternion(*x[I_QUAT : I_QUAT + 4])
        rates = rec[:, I_NU + 3 : I_NU + 6].mean(axis=0)
        depth_rate = (x[I_POS + 2] - rec[0, I_POS + 2]) / plant.cycle_s
        accel = specific_force(rec, plant.record_xdot, self.gravity).mean(axis=0) if with_accel else None
        return Estimate(
            phi,
            theta,
            psi,
            rates[0],
            rates[1],
            rates[2],
            x[I_POS + 2],
            depth_rate,
            rec[:, I_NU].mean(),
            x[I_POS : I_POS + 3].copy(),
            accel,
        )
