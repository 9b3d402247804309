"""The batched RK4 fin cycle across vehicles: the arithmetic of ``kernel``, laid out so the compiler vectorises it.

``kernel.tabulated_derivative`` evaluates ẋ of one vehicle with every intermediate in a scalar register; here the
same expressions run for a block of ``LANES`` vehicles at once, one vehicle per SIMD lane. Every per-vehicle number
(state, stage derivatives, packed parameters, fin force tables) is transposed once per cycle into a structure of
arrays whose innermost (fastest) index is the lane, and ẋ is one loop over the lanes with no inner loop of unknown
length and no branch, so LLVM turns it into vector instructions (AVX2/AVX-512 on x86). What it takes:

- The loop bounds inside the lane loop (fins, speed-grid points, harmonic coefficients) are compile-time constants:
  the kernel is specialised on (n_fins, n_U, n_coef) (``static_dims``), and LLVM unrolls those loops.
- Branches become arithmetic that gives the same numbers, or one flag per block. A block whose vehicles are all in
  still water skips the current's rotation, as the reference does; in a block with any current every lane rotates
  its own (a zero current subtracts ±0, which leaves ν unchanged). A tail of zero area is always evaluated (it adds
  ±0). The speed-grid interpolation picks its segment by comparisons and weights each grid point (1 − f at the
  segment's start, f at its end, 0 elsewhere): adding the zero-weighted points adds ±0, so the sum equals the
  reference's (1 − f)·T[i0] + f·T[i1].
- ``diagonal`` mass matrices are a flag per block, as in ``kernel``; a block with any dense vehicle takes the dense
  products, which equal the diagonal ones on a diagonal vehicle (the skipped terms are ±0).
- One reassociation: a fin's force is its harmonic series summed at each speed-grid point and then interpolated in
  inflow speed (``_phase_forces``, once per substep and stage time for all four RK4 stages), where ``kernel``
  interpolates each coefficient and then sums the series; the interpolation is linear, so the two are the same sum
  in another order (1.06× the speed of the two-fin block, 1.11× the four-fin one, measured). Every other sum is
  accumulated in ``kernel``'s order. Fused multiply-add is allowed (``_jit_contract``), so products and sums round
  once where the scalar kernel rounds twice.

So for finite states vehicle v of ``lane_cycles`` equals ``kernel.command_and_integrate`` on the same inputs up to
roundings (about 1e-16 relative per operation; 15 s of 33 varied vehicles stayed within 1.3e-14 of ``Plant``); the
tests hold it to 1e-9 against ``Plant``.

Layout of a block's work arrays (flat, row-major, the lane last): state ``x`` and stage input (13, L), stage
derivatives (4, 13, L), lane parameters (P, L), lane fin tables (n_fins, n_U, 2, n_coef, L). A block whose
vehicles run out (N not a multiple of ``LANES``) fills its idle lanes with copies of its first vehicle and writes
nothing back from them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np

from fin_env._compile import JIT_ENABLED, jit, prange
from fin_env.dynamics.fins import command_table_row
from fin_env.dynamics.kernel import WORK_ROWS, mass_matrices_are_diagonal, rk4_cycle
from fin_env.dynamics.packing import (
    I_NU,
    I_POS,
    I_QUAT,
    P_B,
    P_CDC,
    P_CLA,
    P_CURRENT,
    P_CYCLE,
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
    STATE_DIM,
)
from fin_env.dynamics.rigid_body import gravity_direction_body, quaternion_rate, rotate_body_to_ned, rotate_ned_to_body

__all__ = [
    "LANES",
    "LANE_SHAPES",
    "lane_block",
    "lane_cycles",
    "lane_record_rows",
    "lane_record_shape",
    "n_lane_blocks",
    "new_lane_record",
]

LANES = 16  # vehicles per block: one lane each (4 AVX2 / 2 AVX-512 vectors of float64)
NARROW_LANES = 8  # a block of at most this many vehicles runs a kernel of this many lanes (half the work)
# (n_fins, n_U, n_coef) of the fin tables the lane kernel is compiled for (the bundled two- and four-fin designs);
# any other design runs the scalar ``kernel.rk4_cycle`` per vehicle inside the same parallel loop
LANE_SHAPES = ((2, 3, 5), (4, 3, 5))


F = TypeVar("F", bound=Callable[..., Any])


def _jit_contract(func: F) -> F:
    """``_compile.jit`` with fused multiply-add allowed (numba ``fastmath={"contract"}``), for the lane arithmetic.

    FMA halves the time of the lane derivative; it rounds a·b + c once instead of twice, so the results differ from
    the scalar kernel's in the last bits (the tests hold vehicles to 1e-9 against ``Plant``). The Python reference
    (``FIN_ENV_JIT=0``) rounds twice, as the scalar kernel does.
    """
    return _contracted(func, False)


def _jit_contract_inline(func: F) -> F:
    """``_jit_contract``, inlined into its caller at numba's IR level (``_lane_derivative`` into ``_block_rk4``).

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


# the lane counts as tuples of that length: numba types a tuple by its length, so ``len(lanes)`` is a
# compile-time constant of the kernel it is passed to (one specialisation per width)
_WIDE = (0,) * LANES
_NARROW = (0,) * NARROW_LANES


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


@_jit_contract_inline
def _lane_derivative(
    src: np.ndarray,
    lp: np.ndarray,
    ph: np.ndarray,
    stage: int,
    grid: np.ndarray,
    diagonal: bool,
    still: bool,
    dims: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]],
    lanes: tuple[int, ...],
    hw: np.ndarray,
    k: np.ndarray,
    rk_stage: int,
    n_ln: int,
) -> None:
    """ẋ of the (13, L) block state ``src`` at the phase of ``ph[stage]``, into ``k[rk_stage]`` (13·L,).

    Lane ln equals ``kernel.tabulated_derivative`` of vehicle ln (same expressions, same order). The stage's rows
    of ``ph`` and ``k`` are indexed here rather than passed as views: a view costs two atomic reference-count
    updates, which stall the vector code around them (the plant ×0.94 without these and the per-vehicle table views).

    Args:
        src: (13·L,) the block's stage state, lane last.
        lp: (P·L,) the lanes' packed parameters, lane last.
        ph: (3, n_fins·n_U·2·L) the lanes' fin forces at the three stage times on each grid point
            (``_phase_forces``).
        stage: the row of ``ph`` of this stage's time.
        grid: the shared inflow-speed grid (n_U,).
        diagonal: every lane's mass matrices are diagonal.
        still: every lane's water current is zero (ν_r = ν, the current's rotation skipped, as ``kernel`` does).
        dims: three tuples of zeros whose lengths are (n_fins, n_U, n_coef): numba types a tuple by its length, so
            the compiled code sees the sizes as constants and unrolls the loops over fins, grid points and
            coefficients (which would otherwise stop the lane loop from vectorising).
        lanes: a tuple of zeros whose length is the block's lane count L (``_WIDE`` or ``_NARROW``).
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
        # −C_RB(ν)ν and −C_A(ν_r)ν_r (Fossen m2c, Munk block × k_munk), as kernel._coriolis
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
        # tails (a zero area adds ±0), as kernel._tail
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
            g_hi = grid[1]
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


@_jit_contract
def _phase_forces(
    lt: np.ndarray,
    basis: np.ndarray,
    s: int,
    dims: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]],
    lanes: tuple[int, ...],
    ph: np.ndarray,
) -> None:
    """Each lane's fin forces at the three stage times of substep ``s``, on every speed-grid point.

    ``ph[stage, ((f·n_U + j)·2 + c)·L + ln]`` = Σ_k table[f, j, c, k]·basis[s, stage, k] of lane ln (c = 0: X,
    1: Z): the harmonic series at the stage's phase, before the interpolation in inflow speed, which is linear, so
    ``_lane_derivative`` then only weights the grid points. Summed over the coefficients first, where the scalar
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


@_jit_contract
def _block_rk4(
    states: np.ndarray,
    params: np.ndarray,
    tables: np.ndarray,
    grid: np.ndarray,
    basis: np.ndarray,
    v0: int,
    n_valid: int,
    diagonal: bool,
    dims: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]],
    lanes: tuple[int, ...],
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    lane_record: np.ndarray,
) -> None:
    """One fin cycle of the vehicles ``v0 .. v0 + n_valid − 1`` (a block of ``len(lanes)`` lanes), as ``rk4_cycle``.

    ``dims`` as in ``_lane_derivative``; ``diagonal``: every vehicle of the block has diagonal mass matrices. A block
    whose vehicles are all in still water skips the current's rotation (``_lane_derivative``'s ``still``).

    Transposes their states, parameters and fin tables into lane-last work arrays, runs the RK4 substeps over
    ``_lane_derivative`` and writes the states of the valid lanes back, and the substep record: into ``record_x``
    and ``record_xdot`` (one scalar store per vehicle and number), or, when ``lane_record`` is not empty, into it in
    the lane layout (``lane_block``), with vector stores.
    """
    L = len(lanes)
    X = STATE_DIM * L  # floats in one (13, L) state block
    n_fins, n_u, n_coef = len(dims[0]), len(dims[1]), len(dims[2])
    n_par = params.shape[1]
    n_tab = n_fins * n_u * 2 * n_coef
    x = np.empty(X)
    stage_x = np.empty(X)
    k = np.empty((4, X))
    hw = np.empty(7 * L)
    lp = np.empty(n_par * L)
    lt = np.empty(n_tab * L)
    for ln in range(L):
        v = v0 + ln if ln < n_valid else v0  # idle lanes repeat the block's first vehicle
        for i in range(STATE_DIM):
            x[i * L + ln] = states[v, i]
        for i in range(n_par):
            lp[i * L + ln] = params[v, i]
        i = 0  # the table in row-major order (indexed, not through a view of it: see _lane_derivative)
        for f in range(n_fins):
            for j in range(n_u):
                for c in range(2):
                    for kk in range(n_coef):
                        lt[i * L + ln] = tables[v, f, j, c, kk]
                        i += 1
    still = True
    for ln in range(n_valid):
        for i in range(3):
            still = still and params[v0 + ln, P_CURRENT + i] == 0.0
    n_sub = basis.shape[0]
    dt = params[v0, P_CYCLE] / n_sub
    to_lanes = lane_record.shape[0] > 0
    # the lane loops' trip count: LANES as a constant; in a narrow block the same number, but from the states' shape,
    # which the compiler cannot see: LLVM unrolls a loop of a known count below 16 instead of vectorising it
    # (measured: 1.2× slower than 16 lanes; 1.4× at 8 vehicles with the count of a local array's shape, which the
    # inlined derivative lets LLVM fold)
    n_ln = L if L == LANES else (states.shape[1] * L) // STATE_DIM
    ph = np.empty((3, n_fins * n_u * 2 * L))
    for s in range(n_sub):
        _phase_forces(lt, basis, s, dims, lanes, ph)
        if to_lanes:  # lane ln of number i at i·LANES + ln, whatever the block's width
            for i in range(STATE_DIM):
                for ln in range(n_ln):
                    lane_record[0, s, i * LANES + ln] = x[i * L + ln]
        else:
            for i in range(STATE_DIM):
                for ln in range(n_valid):
                    record_x[v0 + ln, s, i] = x[i * L + ln]
        for i in range(X):
            stage_x[i] = x[i]
        for j in range(4):
            stage_time = (j + 1) // 2  # stages at t, t + dt/2, t + dt/2, t + dt
            _lane_derivative(stage_x, lp, ph, stage_time, grid, diagonal, still, dims, lanes, hw, k, j, n_ln)
            if j < 3:
                h = 0.5 * dt if j < 2 else dt
                for i in range(X):
                    stage_x[i] = x[i] + h * k[j, i]
        if to_lanes:
            for i in range(STATE_DIM):
                for ln in range(n_ln):
                    lane_record[1, s, i * LANES + ln] = k[0, i * L + ln]
        else:
            for i in range(STATE_DIM):
                for ln in range(n_valid):
                    record_xdot[v0 + ln, s, i] = k[0, i * L + ln]
        for i in range(X):
            x[i] += dt / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
        for ln in range(L):
            a = x[I_QUAT * L + ln]
            b = x[(I_QUAT + 1) * L + ln]
            c = x[(I_QUAT + 2) * L + ln]
            d = x[(I_QUAT + 3) * L + ln]
            norm = math.sqrt(a * a + b * b + c * c + d * d)
            x[I_QUAT * L + ln] = a / norm
            x[(I_QUAT + 1) * L + ln] = b / norm
            x[(I_QUAT + 2) * L + ln] = c / norm
            x[(I_QUAT + 3) * L + ln] = d / norm
    for i in range(STATE_DIM):
        for ln in range(n_valid):
            states[v0 + ln, i] = x[i * L + ln]


@jit
def _block_cycle(
    states: np.ndarray,
    params: np.ndarray,
    tables: np.ndarray,
    grid: np.ndarray,
    basis: np.ndarray,
    v0: int,
    n_valid: int,
    diagonal: bool,
    n_fins: int,
    n_u: int,
    n_coef: int,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    lane_record: np.ndarray,
) -> None:
    """``_block_rk4`` specialised on the table shape (``LANE_SHAPES``) and the lane width, else the scalar kernel.

    A block of at most ``NARROW_LANES`` vehicles (a small batch, or the last block of a large one) runs the narrow
    kernel: about 0.85× the time of a wide block with the same vehicles (measured at 8 vehicles). The record goes
    where ``_block_rk4`` puts it (the scalar kernel writes ``record_x`` and ``record_xdot``, copied into a
    non-empty ``lane_record``).
    """
    # literal tuples: compile-time sizes inside (one specialisation per table shape and lane width)
    args = (states, params, tables, grid, basis, v0, n_valid, diagonal)
    if n_u == 3 and n_coef == 5 and n_fins == 2:
        if n_valid <= NARROW_LANES:
            _block_rk4(*args, ((0, 0), (0, 0, 0), (0, 0, 0, 0, 0)), _NARROW, record_x, record_xdot, lane_record)
        else:
            _block_rk4(*args, ((0, 0), (0, 0, 0), (0, 0, 0, 0, 0)), _WIDE, record_x, record_xdot, lane_record)
    elif n_u == 3 and n_coef == 5 and n_fins == 4:
        if n_valid <= NARROW_LANES:
            _block_rk4(*args, ((0, 0, 0, 0), (0, 0, 0), (0, 0, 0, 0, 0)), _NARROW, record_x, record_xdot, lane_record)
        else:
            _block_rk4(*args, ((0, 0, 0, 0), (0, 0, 0), (0, 0, 0, 0, 0)), _WIDE, record_x, record_xdot, lane_record)
    else:
        work = np.empty((WORK_ROWS, STATE_DIM))
        for v in range(v0, v0 + n_valid):
            rk4_cycle(
                states[v],
                params[v],
                tables[v],
                grid,
                basis,
                mass_matrices_are_diagonal(params[v]),
                record_x[v],
                record_xdot[v],
                work,
            )
            if lane_record.shape[0] > 0:  # into the lane layout of ``lane_block``
                for s in range(basis.shape[0]):
                    for i in range(STATE_DIM):
                        lane_record[0, s, i * LANES + v - v0] = record_x[v, s, i]
                        lane_record[1, s, i * LANES + v - v0] = record_xdot[v, s, i]


@jit
def _blocks_are_diagonal(diagonal: np.ndarray, out: np.ndarray) -> None:
    """``out[b]`` = every vehicle of lane block b has diagonal mass matrices (``diagonal`` per vehicle, (N,))."""
    n = diagonal.shape[0]
    for b in range(out.shape[0]):
        flag = True
        for v in range(b * LANES, min(n, (b + 1) * LANES)):
            flag = flag and diagonal[v]
        out[b] = flag


@jit(parallel=True)
def lane_cycles(plant: tuple[Any, ...]) -> None:
    """``kernel.command_and_integrate`` for every vehicle, ``LANES`` vehicles per SIMD block, blocks in parallel.

    ``plant`` is the tuple ``lane_block`` takes (``BatchPlant.lane_arguments``). Every per-vehicle array has the
    vehicle first, as in ``batch.step_cycles_batch``; the results equal that kernel's (see the module docstring).
    """
    per_vehicle = np.empty((0, 0, 0))  # no lane record: each block writes the plant's record_x and record_xdot
    for b in prange(n_lane_blocks(plant[7].shape[0])):  # plant[7]: the (N, 13) states
        lane_block(b, plant, per_vehicle)


@jit(inline=True)
def n_lane_blocks(n_vehicles: int) -> int:
    """How many blocks of ``LANES`` vehicles ``lane_cycles`` steps (the last one may be partly idle)."""
    return (n_vehicles + LANES - 1) // LANES


@jit(inline=True)
def lane_record_shape(n_sub: int) -> tuple[int, int, int]:
    """The shape of a block's substep record in the lane layout: (2, n_sub, 13·``LANES``).

    ``[0, s, i·LANES + ln]`` is number i of the state of the block's vehicle ln at the start of substep s,
    ``[1, s, i·LANES + ln]`` its derivative (``record_x`` and ``record_xdot`` of that vehicle at [s, i]).
    """
    return (2, n_sub, STATE_DIM * LANES)


@jit(inline=True)
def new_lane_record(plant: tuple[Any, ...]) -> np.ndarray:
    """A block's substep record in the lane layout (``lane_record_shape``), uninitialised, for ``lane_block``."""
    return np.empty(lane_record_shape(plant[10].shape[0]))  # plant[10]: the basis, (n_sub, 3, n_coef)


@jit(inline=True)
def lane_record_rows(lane_record: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Views of a ``new_lane_record`` as per-vehicle records: (x, xdot), each (``LANES``, n_sub, 13), strided.

    Row ln of each is what ``record_x[v0 + ln]`` and ``record_xdot[v0 + ln]`` would hold.
    """
    by_lane = lane_record.reshape((2, lane_record.shape[1], STATE_DIM, LANES)).transpose((0, 3, 1, 2))
    return by_lane[0], by_lane[1]


@jit
def lane_block(b: int, plant: tuple[Any, ...], lane_record: np.ndarray) -> tuple[int, int]:
    """Block ``b`` of ``lane_cycles``: latch the tables, integrate the cycle.

    For ``lane_cycles`` and for a caller that fuses more per-vehicle work into the same parallel loop while the
    block's record is in cache. ``plant`` is the tuple below, in this order (``BatchPlant.lane_arguments``).
    ``lane_record``: empty (shape (0, 0, 0)) to write the substep record into ``record_x`` and ``record_xdot``, or a
    ``new_lane_record`` that receives it instead, in the lane layout, with a quarter of the store instructions
    (``lane_record_rows`` reads it back per vehicle); the plant's record is then left as it was.

    Args (the entries of ``plant``):
        library: the kinematics library's tables (n_sets, n_U, 2, n_coef).
        thrust_membership: (N, n_fins) signed thrust memberships.
        lift_membership: (N, n_fins) signed lift memberships.
        bias_rad: (N, n_fins) rotation biases β (rad).
        efficiency: (N, n_fins) thrust efficiencies η.
        composition: ``fins.COMPOSITION_CODES`` of the design.
        tables: (N, n_fins, n_U, 2, n_coef) out: each vehicle's fin force table of this cycle.
        states: (N, 13), advanced in place.
        params: (N, P) packed parameters, all with the same cycle duration.
        speed_grid: the library's inflow-speed grid (n_U,).
        basis: ``kernel.phase_basis_table`` of the cycle, (n_sub, 3, n_coef).
        diagonal: (n_blocks,) per block of ``LANES`` vehicles: all have diagonal mass matrices.
        record_x: (N, ≥ n_sub, 13) out: each vehicle's state at the start of each substep.
        record_xdot: (N, ≥ n_sub, 13) out: its derivative.
        n_fins: ``tables.shape[1]``.
        n_u: ``tables.shape[2]``.
        n_coef: ``tables.shape[4]``; a (n_fins, n_u, n_coef) in ``LANE_SHAPES`` runs the lane kernel, any other
            the scalar ``kernel.rk4_cycle`` per vehicle (bit-identical to ``Plant``, slower).

    Returns:
        (first vehicle, number of vehicles) of the block.
    """
    (
        library,
        thrust_membership,
        lift_membership,
        bias_rad,
        efficiency,
        composition,
        tables,
        states,
        params,
        speed_grid,
        basis,
        diagonal,
        record_x,
        record_xdot,
        n_fins,
        n_u,
        n_coef,
    ) = plant
    v0 = b * LANES
    n_valid = min(LANES, states.shape[0] - v0)
    weights = np.empty(library.shape[0])
    for v in range(v0, v0 + n_valid):
        command_table_row(
            library, thrust_membership, lift_membership, bias_rad, efficiency, composition, tables, v, weights
        )
    _block_cycle(
        states,
        params,
        tables,
        speed_grid,
        basis,
        v0,
        n_valid,
        diagonal[b],
        n_fins,
        n_u,
        n_coef,
        record_x,
        record_xdot,
        lane_record,
    )
    return v0, n_valid
