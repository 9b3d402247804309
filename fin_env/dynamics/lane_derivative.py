"""The plant's one derivative ẋ, for a block of vehicles one per SIMD lane; a single vehicle is a block of one lane.

``lane_derivative`` is the Fossen rigid body (Coriolis with the Munk scale, damping, restoring forces), the tails and
every fin's force, for every lane of a block (the lane layout and what makes it vectorise are in the docstring of
``fin_env.dynamics.lanes``); ``phase_forces`` sums each lane's fin force series at the RK4 stage times on every
speed-grid point, and ``lane_derivative`` interpolates those in each fin's local inflow speed. That is the fin force
model's one home. ``vehicle_derivative`` is ẋ of one vehicle at any phase of its cycle (a block of one lane, its sizes
read at run time), for ``integrate.state_derivative``. Both are compiled with fused multiply-add allowed
(``jit_contract``). ``LANES`` and ``NARROW_LANES`` are the block widths (re-exported by ``lanes``).

The block's sizes (fins, speed-grid points, harmonic coefficients) come in ``dims``: for the vectorised blocks three
tuples of zeros of those lengths (numba types a tuple by its length, so the sizes are compile-time constants and the
loops unroll); for a block of one lane three ``range`` objects of those lengths (one compiled specialisation for every
design: a single vehicle has no lanes to vectorise).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar, cast

import numpy as np

from fin_env._compile import JIT_ENABLED, jit
from fin_env.dynamics.packing import (
    I_NU,
    I_POS,
    I_QUAT,
    P_B,
    P_CDC,
    P_CLA,
    P_CURRENT,
    P_DLIN,
    P_DQUAD,
    P_FINPOS,
    P_MA,
    P_MINV,
    P_MRB,
    P_MUNK,
    P_RB,
    P_RG,
    P_RH,
    P_RHO,
    P_RV,
    P_SH,
    P_SV,
    P_W,
)
from fin_env.dynamics.rigid_body import gravity_direction_body, quaternion_rate, rotate_body_to_ned, rotate_ned_to_body

__all__ = [
    "LANES",
    "NARROW_LANES",
    "Dims",
    "ONE_LANE",
    "jit_contract",
    "jit_contract_inline",
    "lane_derivative",
    "phase_forces",
    "vehicle_derivative",
]

LANES = 16  # vehicles per block: one lane each (4 AVX2 / 2 AVX-512 vectors of float64)
NARROW_LANES = 8  # a block of at most this many vehicles runs a kernel of this many lanes (half the work)
ONE_LANE = (0,)  # the ``lanes`` argument of a block of one vehicle
# a block's (fins, speed-grid points, harmonic coefficients) as lengths: tuples of zeros (compile-time) or ranges
Dims = tuple[Sequence[int], Sequence[int], Sequence[int]]


F = TypeVar("F", bound=Callable[..., Any])


def jit_contract(func: F) -> F:
    """``_compile.jit`` with fused multiply-add allowed (numba ``fastmath={"contract"}``), for the lane arithmetic.

    FMA halves the time of the lane derivative; it rounds a·b + c once instead of twice, and the vectoriser may place
    those roundings differently in a wide block than in a block of one lane (the tests hold the batch's vehicles to
    1e-9 against ``Plant``). The Python reference (``FIN_ENV_JIT=0``) rounds twice.
    """
    return _contracted(func, False)


def jit_contract_inline(func: F) -> F:
    """``jit_contract``, inlined into its caller at numba's IR level (``lane_derivative`` into ``_block_rk4``).

    A call passes each array argument as a structure of seven words, built on the stack four times a substep; inlined,
    the plant took 0.90× the time (two orders of an in-process comparison).
    """
    return _contracted(func, True)


def _contracted(func: F, inline: bool) -> F:
    if not JIT_ENABLED:
        return func
    import numba

    options: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract"}}
    if inline:
        options["inline"] = "always"
    return cast(F, numba.njit(**options)(func))


@jit
def _row(
    lp: np.ndarray, row: int, ln: int, L: int, u: float, v: float, w: float, p: float, q: float, r: float
) -> float:
    """Lane ``ln`` of ``L``: the matrix row at parameter offset ``row`` times [u, v, w, p, q, r] (``_row_dot``)."""
    acc = 0.0
    acc += lp[row * L + ln] * u
    acc += lp[(row + 1) * L + ln] * v
    acc += lp[(row + 2) * L + ln] * w
    acc += lp[(row + 3) * L + ln] * p
    acc += lp[(row + 4) * L + ln] * q
    acc += lp[(row + 5) * L + ln] * r
    return acc


@jit_contract_inline
def lane_derivative(
    src: np.ndarray,
    lp: np.ndarray,
    ph: np.ndarray,
    stage: int,
    grid: np.ndarray,
    diagonal: bool,
    still: bool,
    dims: Dims,
    lanes: tuple[int, ...],
    hw: np.ndarray,
    k: np.ndarray,
    rk_stage: int,
    n_ln: int,
) -> None:
    """ẋ of the (13, L) block state ``src`` at the phase of ``ph[stage]``, into ``k[rk_stage]`` (13·L,).

    Lane ln is the derivative of vehicle ln, whatever the block's width. The stage's rows
    of ``ph`` and ``k`` are indexed here rather than passed as views: a view costs two atomic reference-count
    updates, which stall the vector code around them (the plant ×0.94 without these and the per-vehicle table views).

    Args:
        src: (13·L,) the block's stage state, lane last.
        lp: (P·L,) the lanes' packed parameters, lane last.
        ph: (3, n_fins·n_U·2·L) the lanes' fin forces at the three stage times on each grid point
            (``phase_forces``).
        stage: the row of ``ph`` of this stage's time.
        grid: the shared inflow-speed grid (n_U,).
        diagonal: every lane's mass matrices are diagonal.
        still: every lane's water current is zero (ν_r = ν, the current's rotation skipped, as ``kernel`` does).
        dims: three tuples of zeros whose lengths are (n_fins, n_U, n_coef): numba types a tuple by its length, so
            the compiled code sees the sizes as constants and unrolls the loops over fins, grid points and
            coefficients (which would otherwise stop the lane loop from vectorising); or, in a block of one lane,
            three ``range`` objects of those lengths (sizes at run time).
        lanes: a tuple of zeros whose length is the block's lane count L (``lanes._WIDE`` or ``lanes._NARROW``).
        hw: (7·L,) scratch: the wrench τ (6, L) and u_r (L,) between the hull, fin and output loops.
        k: (4, 13·L) the stage derivatives; row ``rk_stage`` receives ẋ, lane last.
        rk_stage: the RK4 stage (0–3).
        n_ln: the lane loops' trip count, L; in a narrow block a number the compiler cannot see (``_block_rk4``).
    """
    L = len(lanes)
    n_fins, n_u = len(dims[0]), len(dims[1])
    g_first = grid[0]
    g_last = grid[n_u - 1]
    for ln in range(n_ln):
        q0 = src[I_QUAT * L + ln]
        q1 = src[(I_QUAT + 1) * L + ln]
        q2 = src[(I_QUAT + 2) * L + ln]
        q3 = src[(I_QUAT + 3) * L + ln]
        u = src[I_NU * L + ln]
        v = src[(I_NU + 1) * L + ln]
        w = src[(I_NU + 2) * L + ln]
        p = src[(I_NU + 3) * L + ln]
        q = src[(I_NU + 4) * L + ln]
        r = src[(I_NU + 5) * L + ln]
        # ν_r: relative to the water current (a block with any current rotates every lane's; a zero one gives ±0)
        if still:
            ur, vr, wr = u, v, w
        else:
            cu, cv, cw = rotate_ned_to_body(
                q0, q1, q2, q3, lp[P_CURRENT * L + ln], lp[(P_CURRENT + 1) * L + ln], lp[(P_CURRENT + 2) * L + ln]
            )
            ur, vr, wr = u - cu, v - cv, w - cw
        # −C_RB(ν)ν and −C_A(ν_r)ν_r (Fossen m2c, the added-mass block × k_munk)
        if diagonal:
            a1x = lp[P_MRB * L + ln] * u
            a1y = lp[(P_MRB + 7) * L + ln] * v
            a1z = lp[(P_MRB + 14) * L + ln] * w
            a2x = lp[(P_MRB + 21) * L + ln] * p
            a2y = lp[(P_MRB + 28) * L + ln] * q
            a2z = lp[(P_MRB + 35) * L + ln] * r
            b1x = lp[P_MA * L + ln] * ur
            b1y = lp[(P_MA + 7) * L + ln] * vr
            b1z = lp[(P_MA + 14) * L + ln] * wr
            b2x = lp[(P_MA + 21) * L + ln] * p
            b2y = lp[(P_MA + 28) * L + ln] * q
            b2z = lp[(P_MA + 35) * L + ln] * r
        else:
            a1x = _row(lp, P_MRB, ln, L, u, v, w, p, q, r)
            a1y = _row(lp, P_MRB + 6, ln, L, u, v, w, p, q, r)
            a1z = _row(lp, P_MRB + 12, ln, L, u, v, w, p, q, r)
            a2x = _row(lp, P_MRB + 18, ln, L, u, v, w, p, q, r)
            a2y = _row(lp, P_MRB + 24, ln, L, u, v, w, p, q, r)
            a2z = _row(lp, P_MRB + 30, ln, L, u, v, w, p, q, r)
            b1x = _row(lp, P_MA, ln, L, ur, vr, wr, p, q, r)
            b1y = _row(lp, P_MA + 6, ln, L, ur, vr, wr, p, q, r)
            b1z = _row(lp, P_MA + 12, ln, L, ur, vr, wr, p, q, r)
            b2x = _row(lp, P_MA + 18, ln, L, ur, vr, wr, p, q, r)
            b2y = _row(lp, P_MA + 24, ln, L, ur, vr, wr, p, q, r)
            b2z = _row(lp, P_MA + 30, ln, L, ur, vr, wr, p, q, r)
        munk = lp[P_MUNK * L + ln]
        t0 = (a1y * r - a1z * q) + (b1y * r - b1z * q)
        t1 = (a1z * p - a1x * r) + (b1z * p - b1x * r)
        t2 = (a1x * q - a1y * p) + (b1x * q - b1y * p)
        t3 = (1.0 * (a1y * w - a1z * v) + (a2y * r - a2z * q)) + (munk * (b1y * wr - b1z * vr) + (b2y * r - b2z * q))
        t4 = (1.0 * (a1z * u - a1x * w) + (a2z * p - a2x * r)) + (munk * (b1z * ur - b1x * wr) + (b2z * p - b2x * r))
        t5 = (1.0 * (a1x * v - a1y * u) + (a2x * q - a2y * p)) + (munk * (b1x * vr - b1y * ur) + (b2x * q - b2y * p))
        # −D(ν_r)ν_r
        t0 += (lp[P_DLIN * L + ln] + lp[P_DQUAD * L + ln] * abs(ur)) * ur
        t1 += (lp[(P_DLIN + 1) * L + ln] + lp[(P_DQUAD + 1) * L + ln] * abs(vr)) * vr
        t2 += (lp[(P_DLIN + 2) * L + ln] + lp[(P_DQUAD + 2) * L + ln] * abs(wr)) * wr
        t3 += (lp[(P_DLIN + 3) * L + ln] + lp[(P_DQUAD + 3) * L + ln] * abs(p)) * p
        t4 += (lp[(P_DLIN + 4) * L + ln] + lp[(P_DQUAD + 4) * L + ln] * abs(q)) * q
        t5 += (lp[(P_DLIN + 5) * L + ln] + lp[(P_DQUAD + 5) * L + ln] * abs(r)) * r
        # −g(η): weight W at r_g, buoyancy B at r_b
        dx, dy, dz = gravity_direction_body(q0, q1, q2, q3)
        weight = lp[P_W * L + ln]
        buoyancy = lp[P_B * L + ln]
        w_net = weight - buoyancy
        t0 += w_net * dx
        t1 += w_net * dy
        t2 += w_net * dz
        rx, ry, rz = lp[P_RG * L + ln], lp[(P_RG + 1) * L + ln], lp[(P_RG + 2) * L + ln]
        fx, fy, fz = weight * dx, weight * dy, weight * dz
        t3 += ry * fz - rz * fy
        t4 += rz * fx - rx * fz
        t5 += rx * fy - ry * fx
        rx, ry, rz = lp[P_RB * L + ln], lp[(P_RB + 1) * L + ln], lp[(P_RB + 2) * L + ln]
        mag = -buoyancy
        fx, fy, fz = mag * dx, mag * dy, mag * dz
        t3 += ry * fz - rz * fy
        t4 += rz * fx - rx * fz
        t5 += rx * fy - ry * fx
        # tails: lift ½ρS·CL_α·|u_r|·v⊥ + cross-flow drag ½ρ·C_D·S·v⊥|v⊥| (a zero area adds ±0)
        rho = lp[P_RHO * L + ln]
        cla = lp[P_CLA * L + ln]
        cdc = lp[P_CDC * L + ln]
        rx, ry, rz = lp[P_RV * L + ln], lp[(P_RV + 1) * L + ln], lp[(P_RV + 2) * L + ln]
        half_rho_s = 0.5 * rho * lp[P_SV * L + ln]
        vel = vr + r * rx - p * rz
        fy = -half_rho_s * (cla * abs(ur) * vel + cdc * abs(vel) * vel)
        fz = 0.0
        t1 += fy
        t2 += fz
        t3 += ry * fz - rz * fy
        t4 += -rx * fz
        t5 += rx * fy
        rx, ry, rz = lp[P_RH * L + ln], lp[(P_RH + 1) * L + ln], lp[(P_RH + 2) * L + ln]
        half_rho_s = 0.5 * rho * lp[P_SH * L + ln]
        vel = wr + p * ry - q * rx
        fy = 0.0
        fz = -half_rho_s * (cla * abs(ur) * vel + cdc * abs(vel) * vel)
        t1 += fy
        t2 += fz
        t3 += ry * fz - rz * fy
        t4 += -rx * fz
        t5 += rx * fy
        hw[ln] = t0
        hw[L + ln] = t1
        hw[2 * L + ln] = t2
        hw[3 * L + ln] = t3
        hw[4 * L + ln] = t4
        hw[5 * L + ln] = t5
        hw[6 * L + ln] = ur
    # fins: local inflow U_i = u_r + q·z_i − r·y_i, force (X, 0, Z) at r_i; one lane loop per fin (a loop over the
    # fins inside would be too long for LLVM to unroll, and an inner loop stops the lanes from vectorising)
    for f in range(n_fins):
        for ln in range(n_ln):
            ur = hw[6 * L + ln]
            q = src[(I_NU + 4) * L + ln]
            r = src[(I_NU + 5) * L + ln]
            rx = lp[(P_FINPOS + 3 * f) * L + ln]
            ry = lp[(P_FINPOS + 3 * f + 1) * L + ln]
            rz = lp[(P_FINPOS + 3 * f + 2) * L + ln]
            inflow = ur + q * rz - r * ry
            # the reference's segment [i0, i1] and fraction, by comparisons
            i0 = 0
            g_lo = grid[0]
            g_hi = grid[min(1, n_u - 1)]  # a one-speed set: the clamps below decide
            for j in range(1, n_u - 1):
                if grid[j] < inflow:
                    i0 = j
                    g_lo = grid[j]
                    g_hi = grid[j + 1]
            i1 = i0 + 1
            frac = (inflow - g_lo) / (g_hi - g_lo)
            if inflow <= g_first:
                i1 = 0
                frac = 0.0
            if inflow >= g_last:
                i0 = n_u - 1
                i1 = n_u - 1
                frac = 0.0
            fx = 0.0
            fz = 0.0
            for j in range(n_u):
                wj = ((1.0 - frac) if j == i0 else 0.0) + (frac if j == i1 else 0.0)
                row = (f * n_u + j) * 2 * L + ln
                fx += wj * ph[stage, row]
                fz += wj * ph[stage, row + L]
            hw[ln] += fx
            hw[2 * L + ln] += fz
            hw[3 * L + ln] += ry * fz
            hw[4 * L + ln] += rz * fx - rx * fz
            hw[5 * L + ln] += -ry * fx
    # kinematics, then ν̇ = M⁻¹ τ
    for ln in range(n_ln):
        q0 = src[I_QUAT * L + ln]
        q1 = src[(I_QUAT + 1) * L + ln]
        q2 = src[(I_QUAT + 2) * L + ln]
        q3 = src[(I_QUAT + 3) * L + ln]
        u = src[I_NU * L + ln]
        v = src[(I_NU + 1) * L + ln]
        w = src[(I_NU + 2) * L + ln]
        p = src[(I_NU + 3) * L + ln]
        q = src[(I_NU + 4) * L + ln]
        r = src[(I_NU + 5) * L + ln]
        t0 = hw[ln]
        t1 = hw[L + ln]
        t2 = hw[2 * L + ln]
        t3 = hw[3 * L + ln]
        t4 = hw[4 * L + ln]
        t5 = hw[5 * L + ln]
        e0, e1, e2 = rotate_body_to_ned(q0, q1, q2, q3, u, v, w)
        k[rk_stage, I_POS * L + ln] = e0
        k[rk_stage, (I_POS + 1) * L + ln] = e1
        k[rk_stage, (I_POS + 2) * L + ln] = e2
        dq0, dq1, dq2, dq3 = quaternion_rate(q0, q1, q2, q3, p, q, r)
        k[rk_stage, I_QUAT * L + ln] = dq0
        k[rk_stage, (I_QUAT + 1) * L + ln] = dq1
        k[rk_stage, (I_QUAT + 2) * L + ln] = dq2
        k[rk_stage, (I_QUAT + 3) * L + ln] = dq3
        if diagonal:
            n0 = lp[P_MINV * L + ln] * t0
            n1 = lp[(P_MINV + 7) * L + ln] * t1
            n2 = lp[(P_MINV + 14) * L + ln] * t2
            n3 = lp[(P_MINV + 21) * L + ln] * t3
            n4 = lp[(P_MINV + 28) * L + ln] * t4
            n5 = lp[(P_MINV + 35) * L + ln] * t5
        else:
            n0 = _row(lp, P_MINV, ln, L, t0, t1, t2, t3, t4, t5)
            n1 = _row(lp, P_MINV + 6, ln, L, t0, t1, t2, t3, t4, t5)
            n2 = _row(lp, P_MINV + 12, ln, L, t0, t1, t2, t3, t4, t5)
            n3 = _row(lp, P_MINV + 18, ln, L, t0, t1, t2, t3, t4, t5)
            n4 = _row(lp, P_MINV + 24, ln, L, t0, t1, t2, t3, t4, t5)
            n5 = _row(lp, P_MINV + 30, ln, L, t0, t1, t2, t3, t4, t5)
        k[rk_stage, I_NU * L + ln] = n0
        k[rk_stage, (I_NU + 1) * L + ln] = n1
        k[rk_stage, (I_NU + 2) * L + ln] = n2
        k[rk_stage, (I_NU + 3) * L + ln] = n3
        k[rk_stage, (I_NU + 4) * L + ln] = n4
        k[rk_stage, (I_NU + 5) * L + ln] = n5


@jit_contract
def phase_forces(
    lt: np.ndarray,
    basis: np.ndarray,
    s: int,
    dims: Dims,
    lanes: tuple[int, ...],
    ph: np.ndarray,
) -> None:
    """Each lane's fin forces at the three stage times of substep ``s``, on every speed-grid point.

    ``ph[stage, ((f·n_U + j)·2 + c)·L + ln]`` = Σ_k table[f, j, c, k]·basis[s, stage, k] of lane ln (c = 0: X,
    1: Z): the harmonic series at the stage's phase, before the interpolation in inflow speed, which is linear, so
    ``lane_derivative`` then only weights the grid points. Summed over the coefficients first, where the scalar
    kernel interpolates first: the same sum in another order (differences of rounding, ~1e-16 relative).
    """
    L = len(lanes)
    n_rows = len(dims[0]) * len(dims[1]) * 2
    n_coef = len(dims[2])
    n_ln = L if L == LANES else ph.shape[1] // n_rows  # a narrow block's count read at run time: see _block_rk4
    for stage in range(3):
        for row in range(n_rows):
            for ln in range(n_ln):
                acc = 0.0
                for k in range(n_coef):
                    acc += lt[(row * n_coef + k) * L + ln] * basis[s, stage, k]
                ph[stage, row * L + ln] = acc


@jit_contract
def vehicle_derivative(
    x: np.ndarray,
    params: np.ndarray,
    table: np.ndarray,
    speed_grid: np.ndarray,
    basis: np.ndarray,
    diagonal: bool,
    xdot: np.ndarray,
) -> None:
    """ẋ of one vehicle, the state ``x`` (13,), at the phase whose harmonic basis is ``basis`` (n_coef,), into ``xdot``.

    ``lane_derivative`` on a block of one lane (``phase_forces`` first, at that one phase).

    Args:
        x: the state (13,).
        params: packed parameters (P,).
        table: the cycle's fin force table (n_fins, n_U, 2, n_coef), C-contiguous.
        speed_grid: the kinematics library's inflow-speed grid (n_U,).
        basis: ``fins.harmonic_basis`` of the phase (n_coef,).
        diagonal: ``kernel.mass_matrices_are_diagonal(params)``.
        xdot: (13,) out.
    """
    n_fins, n_u, n_coef = table.shape[0], table.shape[1], table.shape[3]
    dims = (range(n_fins), range(n_u), range(n_coef))
    still = params[P_CURRENT] == 0.0 and params[P_CURRENT + 1] == 0.0 and params[P_CURRENT + 2] == 0.0
    stage_basis = np.empty((1, 3, n_coef))
    for stage in range(3):
        for c in range(n_coef):
            stage_basis[0, stage, c] = basis[c]
    ph = np.empty((3, n_fins * n_u * 2))
    phase_forces(table.reshape(n_fins * n_u * 2 * n_coef), stage_basis, 0, dims, ONE_LANE, ph)
    k = np.empty((4, x.shape[0]))
    lane_derivative(x, params, ph, 0, speed_grid, diagonal, still, dims, ONE_LANE, np.empty(7), k, 0, 1)
    for i in range(x.shape[0]):
        xdot[i] = k[0, i]
