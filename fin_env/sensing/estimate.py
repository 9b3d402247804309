"""What the vehicle knows at the end of a fin cycle: the quantities every observation is built from.

Two forms of the same quantities: the ``Estimate`` record, and the flat **navigation row** (``NAV_*`` columns,
``N_NAV`` float64) that the compiled INS kernels write and the envs' kernels read (``fin_env.envs.rows``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "NAV_ACCEL",
    "NAV_DEPTH",
    "NAV_DEPTH_RATE",
    "NAV_HEADING",
    "NAV_P",
    "NAV_PITCH",
    "NAV_POS",
    "NAV_Q",
    "NAV_R",
    "NAV_ROLL",
    "NAV_SPEED",
    "N_NAV",
    "Estimate",
    "estimate_from_row",
    "row_from_estimate",
]

NAV_ROLL, NAV_PITCH, NAV_HEADING = 0, 1, 2  # φ, θ, ψ (rad)
NAV_P, NAV_Q, NAV_R = 3, 4, 5  # body rates over the last cycle (rad/s)
NAV_DEPTH, NAV_DEPTH_RATE = 6, 7  # m, m/s
NAV_SPEED = 8  # forward speed u (m/s)
NAV_POS = 9  # 3 columns: NED position (m)
NAV_ACCEL = 12  # 3 columns: cycle-mean body specific force (m/s²)
N_NAV = 15


@dataclass
class Estimate:
    """Navigation quantities at a cycle boundary (SI units, radians).

    Attributes:
        roll, pitch, heading: φ, θ, ψ (rad); heading in (−π, π].
        roll_rate, pitch_rate, yaw_rate: p, q, r over the last cycle (rad/s).
        depth: d = z (m, down positive); depth_rate: ḋ over the last cycle (m/s).
        speed: forward speed u (m/s).
        position_ned: (3,) position (m).
        accel: (3,) cycle-averaged body specific force (m/s²).
    """

    roll: float = 0.0
    pitch: float = 0.0
    heading: float = 0.0
    roll_rate: float = 0.0
    pitch_rate: float = 0.0
    yaw_rate: float = 0.0
    depth: float = 0.0
    depth_rate: float = 0.0
    speed: float = 0.0
    position_ned: np.ndarray | None = None
    accel: np.ndarray | None = None


def estimate_from_row(row: np.ndarray, with_accel: bool = True) -> Estimate:
    """The ``Estimate`` view of a navigation row (copies).

    The scalars come from one ``tolist`` (the same Python floats as ``float(row[i])``, in a third of the time: the
    reward hooks of the MPC rollouts build two of these per rollout cycle).
    """
    v = row.tolist()
    return Estimate(
        roll=v[NAV_ROLL],
        pitch=v[NAV_PITCH],
        heading=v[NAV_HEADING],
        roll_rate=v[NAV_P],
        pitch_rate=v[NAV_Q],
        yaw_rate=v[NAV_R],
        depth=v[NAV_DEPTH],
        depth_rate=v[NAV_DEPTH_RATE],
        speed=v[NAV_SPEED],
        position_ned=row[NAV_POS : NAV_POS + 3].copy(),
        accel=row[NAV_ACCEL : NAV_ACCEL + 3].copy() if with_accel else None,
    )


def row_from_estimate(estimate: Estimate, out: np.ndarray) -> np.ndarray:
    """Write an ``Estimate`` into a navigation row (missing position/accel → 0); returns ``out``."""
    out[NAV_ROLL], out[NAV_PITCH], out[NAV_HEADING] = estimate.roll, estimate.pitch, estimate.heading
    out[NAV_P], out[NAV_Q], out[NAV_R] = estimate.roll_rate, estimate.pitch_rate, estimate.yaw_rate
    out[NAV_DEPTH], out[NAV_DEPTH_RATE], out[NAV_SPEED] = estimate.depth, estimate.depth_rate, estimate.speed
    out[NAV_POS : NAV_POS + 3] = 0.0 if estimate.position_ned is None else estimate.position_ned
    out[NAV_ACCEL : NAV_ACCEL + 3] = 0.0 if estimate.accel is None else estimate.accel
    return out
