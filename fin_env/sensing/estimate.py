"""What the vehicle knows at the end of a fin cycle: the quantities every observation is built from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Estimate"]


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
