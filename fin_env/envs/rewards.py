"""Small, bounded reward shapes shared by the tasks."""

from __future__ import annotations

import numpy as np

__all__ = ["bounded_square", "effort"]


def bounded_square(error: float, scale: float, cap: float = 4.0) -> float:
    """min((error/scale)², cap): quadratic near the target, bounded far from it."""
    return min((error / scale) ** 2, cap)


def effort(action: np.ndarray) -> float:
    """Mean squared action (a proxy for fin energy)."""
    return float(np.mean(np.square(action)))
