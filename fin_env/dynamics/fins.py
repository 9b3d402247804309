"""Pectoral-fin force model: kinematics sets, memberships, bias rotation, inflow fall-off, intra-cycle shape.

Each kinematics set (gait) is stored as a table of Fourier coefficients of its per-fin body-x and body-z force over
the flap phase τ ∈ [0, 1), at each point of a common inflow-speed grid::

    F_c(τ, U) = a0(U) + Σ_k a_k(U)·cos 2πkτ + b_k(U)·sin 2πkτ,     c ∈ {X (forward), Z (down)}

with the coefficients linear in U between grid points (held beyond the ends). The analytic sets of docs/model.md §4.2
are represented exactly (their shapes are single harmonics and their speed fall-off is piecewise linear with its
breakpoints on the grid); a user's CSV set is fitted by its first harmonics.

Because forces superpose linearly in the memberships (docs/model.md §4.2 "Blending"), and the bias rotation β and the
thrust efficiency η are constant over a cycle, a fin's whole cycle command collapses into one blended, rotated, scaled
coefficient table, built once per cycle (``build_command_table``). The substep only interpolates in the fin's local
inflow speed and sums the harmonics, inside the plant's one derivative (``lane_derivative``: ``phase_forces`` sums the
series on each speed-grid point, ``lane_derivative`` interpolates in the fin's inflow speed and applies the force).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fin_env._compile import jit
from fin_env.config import (
    KINEMATICS_SET_NAMES,
    AnalyticKinematicsSet,
    FinModel,
    TabulatedKinematicsSet,
)

__all__ = [
    "COMPOSITION_CODES",
    "KinematicsLibrary",
    "blended_force",
    "build_command_table",
    "command_table_row",
    "compose_weights",
]

SET_MAX_THRUST, SET_UP_LIFT, SET_DOWN_LIFT, SET_REVERSE, SET_IDLE = range(5)
COMPOSITION_CODES = {"lift_priority": 0, "normalize": 1}


def n_coefficients(n_harmonics: int) -> int:
    """Coefficients per channel: a0 and (a_k, b_k) for k = 1..H."""
    return 1 + 2 * n_harmonics


def _analytic_breakpoints(spec: AnalyticKinematicsSet) -> list[float]:
    return [-spec.thrust_zero_speed_mps, 0.0, spec.thrust_zero_speed_mps]


def _analytic_coefficients(spec: AnalyticKinematicsSet, speeds: np.ndarray, n_harmonics: int) -> np.ndarray:
    """Exact coefficients (n_U, 2, n_coef) of an analytic set on the speed grid."""
    coef = np.zeros((len(speeds), 2, n_coefficients(n_harmonics)))
    uz = spec.thrust_zero_speed_mps
    sign = 1.0 if spec.mean_thrust_n >= 0 else -1.0
    falloff = np.maximum(0.0, 1.0 - sign * speeds / uz)
    thrust = spec.mean_thrust_n * falloff
    coef[:, 0, 0] = thrust
    coef[:, 0, 2 * spec.thrust_ripple_harmonic - 1] = -spec.thrust_ripple_fraction * thrust
    # body z is down: Z = -(L̄ + A_L sin(2π n τ + φ))
    k = spec.lift_ripple_harmonic
    coef[:, 1, 0] = -spec.mean_lift_n
    coef[:, 1, 2 * k - 1] = -spec.lift_ripple_n * math.sin(spec.lift_ripple_phase_rad)
    coef[:, 1, 2 * k] = -spec.lift_ripple_n * math.cos(spec.lift_ripple_phase_rad)
    return coef


def fourier_coefficients(phase: np.ndarray, values: np.ndarray, n_harmonics: int) -> np.ndarray:
    """[a0, a1, b1, ..., aH, bH] fitted by least squares to a periodic history sampled at phases in [0, 1).

    Exact for band-limited data; with fewer than 2H + 1 samples only the harmonics the samples determine are fitted
    and the rest are zero.
    """
    coef = np.zeros(n_coefficients(n_harmonics))
    fitted = min(n_harmonics, (len(phase) - 1) // 2)
    columns = [np.ones_like(phase)]
    for k in range(1, fitted + 1):
        columns += [np.cos(2 * np.pi * k * phase), np.sin(2 * np.pi * k * phase)]
    solution, *_ = np.linalg.lstsq(np.column_stack(columns), values, rcond=None)
    coef[: len(solution)] = solution
    return coef


def _tabulated_coefficients(spec: TabulatedKinematicsSet, speeds: np.ndarray, n_harmonics: int) -> np.ndarray:
    table_speeds, phases, fxs, fzs = spec.table()
    per_speed = np.array(
        [
            [fourier_coefficients(ph, fx, n_harmonics), fourier_coefficients(ph, fz, n_harmonics)]
            for ph, fx, fz in zip(phases, fxs, fzs, strict=True)
        ]
    )  # (n_table, 2, n_coef)
    coef = np.empty((len(speeds), 2, n_coefficients(n_harmonics)))
    for c in range(2):
        for j in range(coef.shape[2]):
            coef[:, c, j] = np.interp(speeds, table_speeds, per_speed[:, c, j])
    return coef


@dataclass(frozen=True)
class KinematicsLibrary:
    """Every kinematics set of a vehicle as Fourier tables on one shared inflow-speed grid.

    Attributes:
        names: set names in library order (``config.KINEMATICS_SET_NAMES``).
        speed_grid: inflow speeds U (m/s), increasing.
        tables: coefficients, shape (n_sets, n_U, 2, n_coef); channel 0 is body x, 1 is body z, per fin, zero bias.
        n_harmonics: harmonics H kept per channel.
    """

    names: tuple[str, ...]
    speed_grid: np.ndarray
    tables: np.ndarray
    n_harmonics: int

    @classmethod
    def from_config(cls, fin_model: FinModel) -> KinematicsLibrary:
        """Tabulate the vehicle's kinematics sets."""
        specs = fin_model.kinematics_sets.ordered()
        breakpoints: set[float] = set()
        n_harmonics = 1
        for spec in specs:
            if isinstance(spec, AnalyticKinematicsSet):
                breakpoints.update(_analytic_breakpoints(spec))
                n_harmonics = max(n_harmonics, spec.thrust_ripple_harmonic, spec.lift_ripple_harmonic)
            else:
                breakpoints.update(float(s) for s in spec.table()[0])
                n_harmonics = max(n_harmonics, spec.n_harmonics)
        speeds = np.array(sorted(breakpoints))
        tables = np.stack(
            [
                _analytic_coefficients(spec, speeds, n_harmonics)
                if isinstance(spec, AnalyticKinematicsSet)
                else _tabulated_coefficients(spec, speeds, n_harmonics)
                for spec in specs
            ]
        )
        return cls(KINEMATICS_SET_NAMES, speeds, np.ascontiguousarray(tables), n_harmonics)

    def mean_force(self, set_name: str, inflow_speed_mps: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cycle-mean (X, Z) force of one fin running ``set_name`` alone at zero bias (N)."""
        j = self.names.index(set_name)
        speed = np.asarray(inflow_speed_mps, dtype=float)
        x = np.interp(speed, self.speed_grid, self.tables[j, :, 0, 0])
        z = np.interp(speed, self.speed_grid, self.tables[j, :, 1, 0])
        return x, z

    def force_history(self, set_name: str, inflow_speed_mps: float, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Intra-cycle (X, Z) force of one fin running ``set_name`` alone at zero bias, at the given phases (N)."""
        j = self.names.index(set_name)
        phase = np.asarray(phase, dtype=float)
        out = []
        for c in range(2):
            coef = np.array(
                [
                    np.interp(inflow_speed_mps, self.speed_grid, self.tables[j, :, c, k])
                    for k in range(self.tables.shape[3])
                ]
            )
            value = np.full_like(phase, coef[0])
            for k in range(1, self.n_harmonics + 1):
                value += coef[2 * k - 1] * np.cos(2 * np.pi * k * phase) + coef[2 * k] * np.sin(2 * np.pi * k * phase)
            out.append(value)
        return out[0], out[1]


@jit
def compose_weights(thrust_membership: float, lift_membership: float, composition: int, out: np.ndarray) -> None:
    """Per-fin kinematics-set weights from signed thrust and lift memberships in [−1, 1].

    A positive thrust membership selects the max-thrust set, a negative one the reverse set; a positive lift
    membership selects the up-lift set, a negative one the down-lift set. When |μ_T| + |μ_L| > 1 the fin is shared
    by ``composition``: 0 = lift priority (w_L = |μ_L|, w_T = min(|μ_T|, 1 − w_L)), 1 = both scaled to sum to 1. The
    rest goes to the idle set. Writes the 5 weights (library order) into ``out``.
    """
    w_t = min(1.0, abs(thrust_membership))
    w_l = min(1.0, abs(lift_membership))
    if w_t + w_l > 1.0:
        if composition == 0:
            w_t = 1.0 - w_l
        else:
            total = w_t + w_l
            w_t /= total
            w_l /= total
    out[SET_MAX_THRUST] = w_t if thrust_membership > 0.0 else 0.0
    out[SET_REVERSE] = w_t if thrust_membership < 0.0 else 0.0
    out[SET_UP_LIFT] = w_l if lift_membership > 0.0 else 0.0
    out[SET_DOWN_LIFT] = w_l if lift_membership < 0.0 else 0.0
    out[SET_IDLE] = max(0.0, 1.0 - w_t - w_l)


@jit
def build_command_table(
    library: np.ndarray,
    thrust_membership: np.ndarray,
    lift_membership: np.ndarray,
    bias_rad: np.ndarray,
    efficiency: np.ndarray,
    composition: int,
    out: np.ndarray,
) -> None:
    """One cycle's per-fin force table: η_i · R(β_i) · Σ_j w_ij · library_j, shape (n_fins, n_U, 2, n_coef).

    The bias β rotates the force vector in the body x–z plane, positive nose-up: X = X₀ cos β + Z₀ sin β,
    Z = −X₀ sin β + Z₀ cos β (docs/model.md §4.2). One vehicle's commands (n_fins,); ``command_table_row`` on row 0.
    """
    n_fins = out.shape[0]
    command_table_row(
        library,
        thrust_membership.reshape((1, n_fins)),
        lift_membership.reshape((1, n_fins)),
        bias_rad.reshape((1, n_fins)),
        efficiency.reshape((1, n_fins)),
        composition,
        out.reshape((1,) + out.shape),
        0,
        np.empty(library.shape[0]),
    )


@jit
def command_table_row(
    library: np.ndarray,
    thrust_membership: np.ndarray,
    lift_membership: np.ndarray,
    bias_rad: np.ndarray,
    efficiency: np.ndarray,
    composition: int,
    tables: np.ndarray,
    v: int,
    weights: np.ndarray,
) -> None:
    """``build_command_table`` of vehicle ``v``: row v of the (N, n_fins) commands into ``tables[v]``.

    The batched kernels' form: whole arrays and a row index rather than row views (each view of an array costs
    two atomic reference-count updates, which stall the vector code around them), with caller-owned ``weights``
    (n_sets,) scratch.
    """
    _, n_u, _, n_coef = library.shape
    for f in range(tables.shape[1]):
        compose_weights(thrust_membership[v, f], lift_membership[v, f], composition, weights)
        c, s = math.cos(bias_rad[v, f]), math.sin(bias_rad[v, f])
        eta = efficiency[v, f]
        for i in range(n_u):
            for k in range(n_coef):
                x, z = blended_force(library, weights, i, k, c, s, eta)
                tables[v, f, i, 0, k] = x
                tables[v, f, i, 1, k] = z


@jit(inline=True)
def blended_force(
    library: np.ndarray, weights: np.ndarray, i: int, k: int, cos_b: float, sin_b: float, eta: float
) -> tuple[float, float]:
    """One fin's blended force coefficient (X, Z) = η · R(β) · Σ_j w_j · library_j[i, :, k] (docs/model.md §4.2).

    The one home of the kinematics-set blend and the bias rotation: ``command_table_row`` (every plant path) and
    the dead-reckoning fin model (``sensing.navigation.fin_model_speed_row``) both call it. ``i`` is the speed-grid
    point, ``k`` the harmonic coefficient, ``cos_b``, ``sin_b`` of the fin's bias β, ``eta`` its efficiency.
    """
    x0 = 0.0
    z0 = 0.0
    for j in range(library.shape[0]):
        x0 += weights[j] * library[j, i, 0, k]
        z0 += weights[j] * library[j, i, 1, k]
    return eta * (cos_b * x0 + sin_b * z0), eta * (-sin_b * x0 + cos_b * z0)


@jit
def harmonic_basis(phase: float, out: np.ndarray) -> None:
    """[1, cos 2πτ, sin 2πτ, cos 4πτ, sin 4πτ, ...] at phase τ, into ``out`` (length n_coef)."""
    out[0] = 1.0
    c1, s1 = math.cos(2.0 * math.pi * phase), math.sin(2.0 * math.pi * phase)
    ck, sk = 1.0, 0.0
    for k in range(1, (out.shape[0] - 1) // 2 + 1):
        ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
        out[2 * k - 1] = ck
        out[2 * k] = sk
