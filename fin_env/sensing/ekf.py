"""The paper's two-state attitude EKF on filterpy, and the gyro-only integrator it is compared with (§2, §3.5).

State x = [φ, θ], input u = [p, q, r] (p, q from the gyro, r from the compass derivative), measurement z = body
specific force [a_x, a_y, a_z] (docs/model.md §2.1-§2.4, NED/body axes, θ positive nose-up)::

    f(x, u) = [ p + q·sinφ·tanθ + r·cosφ·tanθ ,  q·cosφ − r·sinφ ]
    h(x)    = [ g·sinθ ,  −g·cosθ·sinφ ,  −g·cosθ·cosφ ]
    x_{k+1} = x_k + Δt·f(x_k, u_k) + w_k,      z_k = h(x_k) + v_k

``AttitudeEKF`` subclasses filterpy's ``ExtendedKalmanFilter`` (≥ 2.0): ``predict_x`` is overridden with the
nonlinear Euler step, and ``propagate`` sets ``F`` to Φ = I + Δt·∂f/∂x before filterpy's ``predict`` so that
P⁻ = Φ P Φᵀ + Q. filterpy's ``update`` is the Joseph form P = (I − KH)P(I − KH)ᵀ + KRKᵀ.

``predict_update_staged`` is the lean form of ``propagate`` + ``correct`` used by ``AttitudeEstimator`` in cycle
mode: the caller evaluates Φ, Q, x⁻, H(x⁻), h(x⁻) and R in one compiled call (``attitude_batch.stage_cycle``) and
filterpy's ``predict`` and ``update`` run on them unchanged.

Shapes: every vector is 1-D (x (2,), z (3,), u (3,)). filterpy's default column-vector x combined with a 1-D z
silently broadcasts the residual and turns x into a matrix (style-anchors §1.7), so the shapes are checked on every
predict and update and a ``ShapeTrapError`` is raised instead (in the staged path by checks that allocate nothing).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

__all__ = [
    "AttitudeEKF",
    "GyroIntegrator",
    "ShapeTrapError",
    "attitude_from_accel",
    "input_jacobian",
    "measurement_jacobian",
    "measurement_model",
    "process_jacobian",
    "process_model",
]

DIM_X, DIM_Z, DIM_U = 2, 3, 3
_I2 = np.eye(DIM_X)
_I2.setflags(write=False)


class ShapeTrapError(AssertionError):
    """A vector reached the filter with the wrong shape (the filterpy column-vector broadcast trap)."""


def process_model(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """f(x, u): Euler-angle rates [φ̇, θ̇] from body rates u = [p, q, r] (rad/s)."""
    phi, theta = x[0], x[1]
    p, q, r = u[0], u[1], u[2]
    s, c, t = math.sin(phi), math.cos(phi), math.tan(theta)
    return np.array([p + q * s * t + r * c * t, q * c - r * s])


def process_jacobian(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """F = ∂f/∂x (2×2)."""
    phi, theta = x[0], x[1]
    q, r = u[1], u[2]
    s, c = math.sin(phi), math.cos(phi)
    t, sec2 = math.tan(theta), 1.0 / math.cos(theta) ** 2
    return np.array([[(q * c - r * s) * t, (q * s + r * c) * sec2], [-q * s - r * c, 0.0]])


def input_jacobian(x: np.ndarray) -> np.ndarray:
    """G = ∂f/∂u (2×3), which maps rate-input noise into the state."""
    phi, theta = x[0], x[1]
    s, c, t = math.sin(phi), math.cos(phi), math.tan(theta)
    return np.array([[1.0, s * t, c * t], [0.0, c, -s]])


def measurement_model(x: np.ndarray, gravity_m_s2: float) -> np.ndarray:
    """h(x): the specific force of gravity alone in body axes (m/s²); no vehicle-speed term (paper §3)."""
    phi, theta = x[0], x[1]
    g = gravity_m_s2
    return np.array([g * math.sin(theta), -g * math.cos(theta) * math.sin(phi), -g * math.cos(theta) * math.cos(phi)])


def measurement_jacobian(x: np.ndarray, gravity_m_s2: float) -> np.ndarray:
    """H = ∂h/∂x (3×2)."""
    phi, theta = x[0], x[1]
    g = gravity_m_s2
    sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return np.array([[0.0, g * ct], [-g * cp * ct, g * sp * st], [g * sp * ct, g * cp * st]])


def attitude_from_accel(accel_m_s2: np.ndarray) -> np.ndarray:
    """[φ, θ] of a specific-force reading taken as gravity: θ = atan2(a_x, √(a_y² + a_z²)), φ = atan2(−a_y, −a_z)."""
    ax, ay, az = float(accel_m_s2[0]), float(accel_m_s2[1]), float(accel_m_s2[2])
    return np.array([math.atan2(-ay, -az), math.atan2(ax, math.hypot(ay, az))])


def _is_shape(value: Any, n: int, m: int = 0) -> bool:
    """Whether ``value`` is an (n,) array (``m`` = 0) or an (n, m) array, without allocating a shape tuple."""
    if not isinstance(value, np.ndarray):
        return False
    if m == 0:
        return value.ndim == 1 and len(value) == n
    return value.ndim == 2 and len(value) == n and value.size == n * m


def _require_shape(name: str, value: Any, shape: tuple[int, ...]) -> None:
    actual = value.shape if isinstance(value, np.ndarray) else np.shape(value)
    if actual != shape:
        raise ShapeTrapError(
            f"{name} has shape {actual}, expected {shape}: the attitude EKF keeps every vector 1-D "
            "(a column vector next to a 1-D one would broadcast inside filterpy and corrupt x)"
        )


class AttitudeEKF(ExtendedKalmanFilter):
    """filterpy EKF for x = [φ, θ] with the nonlinear predict of docs/model.md §2.5.

    Args:
        gravity_m_s2: g used in h(x) (m/s²).

    Attributes:
        dt_s: the step of the last ``propagate`` (s).
        gravity_m_s2: g of the measurement model.
    """

    def __init__(self, gravity_m_s2: float) -> None:
        super().__init__(dim_x=DIM_X, dim_z=DIM_Z, dim_u=DIM_U)
        self.gravity_m_s2 = gravity_m_s2
        self.dt_s = 0.0
        self.x = np.zeros(DIM_X)
        self.P = np.eye(DIM_X)
        self._staged_x: np.ndarray | None = None
        self._staged_h = np.zeros((DIM_Z, DIM_X))
        self._staged_hx = np.zeros(DIM_Z)

    def initialise(self, x0: np.ndarray, p0: np.ndarray) -> None:
        """Set the state and covariance (copies)."""
        self.x = np.array(x0, dtype=float)
        self.P = np.array(p0, dtype=float)
        self._check_state()

    def _check_state(self) -> None:
        _require_shape("x", self.x, (DIM_X,))
        _require_shape("P", self.P, (DIM_X, DIM_X))

    def predict_x(self, u: np.ndarray | float = 0) -> None:
        """x⁻ = x + Δt·f(x, u), the nonlinear state prediction (filterpy's default is linear F·x + B·u).

        Inside ``predict_update_staged`` the caller's x⁻ is taken instead of being evaluated again.
        """
        if self._staged_x is not None:
            self.x, self._staged_x = self._staged_x, None
            return
        self._check_state()
        _require_shape("u", u, (DIM_U,))
        self.x = self.x + self.dt_s * process_model(self.x, np.asarray(u))

    def propagate(self, u: np.ndarray, dt_s: float, q: np.ndarray) -> None:
        """One predict over ``dt_s`` with rate input ``u`` and process noise ``q`` (2×2).

        Φ = I + Δt·F(x, u) is evaluated at the prior state, then filterpy's ``predict`` runs ``predict_x`` and
        P⁻ = Φ P Φᵀ + Q.
        """
        self._check_state()
        _require_shape("u", u, (DIM_U,))
        _require_shape("Q", q, (DIM_X, DIM_X))
        self.dt_s = dt_s
        self.F = _I2 + dt_s * process_jacobian(self.x, u)
        self.Q = q
        self.predict(u=u)
        self._check_state()

    def update(
        self,
        z: np.ndarray,
        HJacobian: Callable[..., np.ndarray],  # noqa: N803 (filterpy's argument name)
        Hx: Callable[..., np.ndarray],  # noqa: N803
        R: np.ndarray | float | None = None,  # noqa: N803
        args: tuple[Any, ...] = (),
        hx_args: tuple[Any, ...] = (),
        residual: Callable[[np.ndarray, np.ndarray], np.ndarray] = np.subtract,
    ) -> None:
        """Run filterpy's Joseph-form update, with the shapes of x, z and the residual checked before and after."""
        self._check_state()
        _require_shape("z", z, (DIM_Z,))
        super().update(z, HJacobian, Hx, R=R, args=args, hx_args=hx_args, residual=residual)
        _require_shape("residual y", self.y, (DIM_Z,))
        self._check_state()

    def predict_update_staged(
        self,
        u: np.ndarray,
        dt_s: float,
        phi: np.ndarray,
        q: np.ndarray,
        x_prior: np.ndarray,
        z: np.ndarray,
        r: np.ndarray,
        h: np.ndarray,
        hx: np.ndarray,
    ) -> None:
        """Run filterpy's ``predict`` then ``update`` with Φ, Q, x⁻, H(x⁻) and h(x⁻) evaluated by the caller.

        The lean form of ``propagate`` + ``correct`` for a caller that evaluated the models already (the compiled
        ``attitude_batch.stage_cycle``): filterpy still computes P⁻ = Φ P Φᵀ + Q and the Joseph-form update. The
        shape guard is kept as checks that allocate nothing: x (2,) and P (2×2) before, z (3,) and x, P, the
        residual after.

        Args:
            u: rate input [p, q, r] (rad/s), (3,).
            dt_s: the predict interval (s).
            phi: Φ = I + Δt·∂f/∂x at the prior state, (2, 2).
            q: process noise Q, (2, 2).
            x_prior: x⁻ = x + Δt·f(x, u) (rad), (2,); becomes the filter state until the update replaces it.
            z: specific-force measurement (m/s²), (3,).
            r: measurement noise R, (3, 3).
            h: H = ∂h/∂x at x⁻, (3, 2).
            hx: h(x⁻) (m/s²), (3,).

        Raises:
            ShapeTrapError: if x, P or z has the wrong shape, or the update broadcast the residual.
        """
        if not (_is_shape(self.x, DIM_X) and _is_shape(self.P, DIM_X, DIM_X) and _is_shape(z, DIM_Z)):
            self._check_state()
            _require_shape("z", z, (DIM_Z,))
        self.dt_s = dt_s
        self.F = phi
        self.Q = q
        self._staged_x = x_prior
        self._staged_h = h
        self._staged_hx = hx
        try:
            ExtendedKalmanFilter.predict(self, u=u)
        finally:
            self._staged_x = None
        ExtendedKalmanFilter.update(self, z, self._staged_jacobian, self._staged_measurement, R=r)
        if not (_is_shape(self.y, DIM_Z) and _is_shape(self.x, DIM_X) and _is_shape(self.P, DIM_X, DIM_X)):
            _require_shape("residual y", self.y, (DIM_Z,))
            self._check_state()

    def _staged_jacobian(self, x: np.ndarray) -> np.ndarray:
        return self._staged_h

    def _staged_measurement(self, x: np.ndarray) -> np.ndarray:
        return self._staged_hx

    def correct(self, z: np.ndarray, r: np.ndarray) -> None:
        """Update with a specific-force measurement ``z`` (3,) and its noise covariance ``r`` (3×3)."""
        _require_shape("R", r, (DIM_Z, DIM_Z))
        g = (self.gravity_m_s2,)
        self.update(z, measurement_jacobian, measurement_model, R=r, args=g, hx_args=g)


class GyroIntegrator:
    """Pure rate integration x ← x + Δt·f(x, u) with no measurement update (the paper's drifting baseline)."""

    def __init__(self) -> None:
        self.x = np.zeros(DIM_X)

    def initialise(self, x0: np.ndarray) -> None:
        """Start from ``x0`` = [φ, θ] (rad)."""
        self.x = np.array(x0, dtype=float)

    def step(self, u: np.ndarray, dt_s: float) -> np.ndarray:
        """Integrate one step of rates ``u`` = [p, q, r] (rad/s); returns the new [φ, θ]."""
        self.x = self.x + dt_s * process_model(self.x, u)
        return self.x
