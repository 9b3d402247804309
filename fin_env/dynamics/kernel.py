"""The plant's derivative and its RK4 fin cycle, written for the compiler.

``tabulated_derivative`` is the plant's one ẋ: the Fossen rigid body (Coriolis with the Munk scale, damping,
restoring forces), the tails and every fin's force, with every intermediate in a local scalar so the compiled code
keeps them in registers. ``integrate.state_derivative`` evaluates it at any time into the cycle (for ``solve_ivp``
and the tests' textbook RK4); the SIMD lanes of ``lane_derivative`` repeat its expressions in its order and are held
to it bit for bit. What makes it fast, without changing a single rounding:

- Every sum is accumulated in one fixed order, the lanes' too, so the scalar and SIMD paths agree bit for bit
  wherever they share a libm.
- The harmonic basis depends only on the time into the cycle, and every cycle restarts the phase at 0 with the same
  ``n_sub``, so the three stage times of each substep (t, t + dt/2, t + dt) are tabulated once per vehicle
  (``phase_basis_table``) with exactly the expressions ``state_derivative`` evaluates per call: no ``sin``/``cos``
  per ẋ.
- When the three packed mass matrices are diagonal (every vehicle ``pack_params`` builds: the origin is at the CG
  and the added mass is diagonal) the products skip their zero terms; dropping ``+ 0·x`` leaves a sum unchanged.
  ``rk4_cycle`` passes the flag down as a compile-time constant, so the compiled ẋ has no branch on it. In still
  water ν_r = ν exactly, and the current's rotation is skipped.
- No array views, no allocation and no exception branch inside the substep loop: numba can then prune the
  reference counting of the array arguments of ``tabulated_derivative``, which was half the cost of a substep.
- ``tabulated_derivative`` is inlined into the RK4 loop (as ``lane_derivative.lane_derivative`` is into the lanes'
  loop): a call passed each of its five arrays as a seven-word structure four times a substep. ``Plant.step_cycle`` took
  11.9–12.6 µs against 13.9–16.7 µs called (medians of 15 × 2 000 cycles, three processes each).
"""

from __future__ import annotations

import math

import numpy as np

from fin_env._compile import jit
from fin_env.dynamics.fins import build_command_table, harmonic_basis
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
    P_NFIN,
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
    "WORK_ROWS",
    "command_and_integrate",
    "mass_matrices_are_diagonal",
    "phase_basis_table",
    "rk4_cycle",
    "tabulated_derivative",
]

STAGE_START, STAGE_MID, STAGE_END = 0, 1, 2  # the rows of a phase basis table
WORK_ROWS = 5  # rows of the per-vehicle work array: k1..k4 and the stage input
_STAGE_X = 4


@jit
def phase_basis_table(cycle_s: float, n_sub: int, out: np.ndarray) -> None:
    """The harmonic basis at the RK4 stage times of every substep, into ``out`` of shape (n_sub, 3, n_coef).

    Row ``[s, 0]`` is the phase of t = s·dt, ``[s, 1]`` of t + dt/2 and ``[s, 2]`` of t + dt, each computed as the
    reference integrator computes it (dt = cycle / n_sub, t = s·dt, phase = t / cycle).
    """
    dt = cycle_s / n_sub
    for s in range(n_sub):
        t = s * dt
        harmonic_basis(t / cycle_s, out[s, STAGE_START])
        harmonic_basis((t + 0.5 * dt) / cycle_s, out[s, STAGE_MID])
        harmonic_basis((t + dt) / cycle_s, out[s, STAGE_END])


@jit
def mass_matrices_are_diagonal(params: np.ndarray) -> bool:
    """True when M⁻¹, M_RB and M_A in ``params`` have no non-zero off-diagonal entry."""
    for offset in (P_MINV, P_MRB, P_MA):
        for i in range(6):
            for j in range(6):
                if i != j and params[offset + 6 * i + j] != 0.0:
                    return False
    return True


@jit(inline=True)
def _row_dot(params: np.ndarray, row: int, u: float, v: float, w: float, p: float, q: float, r: float) -> float:
    """One matrix row at ``params[row:row+6]`` times [u, v, w, p, q, r], accumulated from 0 in column order."""
    acc = 0.0
    acc += params[row] * u
    acc += params[row + 1] * v
    acc += params[row + 2] * w
    acc += params[row + 3] * p
    acc += params[row + 4] * q
    acc += params[row + 5] * r
    return acc


@jit(inline=True)
def _product(
    params: np.ndarray, offset: int, diagonal: bool, u: float, v: float, w: float, p: float, q: float, r: float
) -> tuple[float, float, float, float, float, float]:
    """The 6×6 matrix at ``params[offset:offset+36]`` times [u, v, w, p, q, r]."""
    if diagonal:
        return (
            params[offset] * u,
            params[offset + 7] * v,
            params[offset + 14] * w,
            params[offset + 21] * p,
            params[offset + 28] * q,
            params[offset + 35] * r,
        )
    return (
        _row_dot(params, offset, u, v, w, p, q, r),
        _row_dot(params, offset + 6, u, v, w, p, q, r),
        _row_dot(params, offset + 12, u, v, w, p, q, r),
        _row_dot(params, offset + 18, u, v, w, p, q, r),
        _row_dot(params, offset + 24, u, v, w, p, q, r),
        _row_dot(params, offset + 30, u, v, w, p, q, r),
    )


@jit(inline=True)
def _coriolis(
    params: np.ndarray,
    offset: int,
    diagonal: bool,
    munk: float,
    u: float,
    v: float,
    w: float,
    p: float,
    q: float,
    r: float,
) -> tuple[float, float, float, float, float, float]:
    """−C(ν)ν (Fossen ``m2c``: C = [[0, −S(a1)], [−S(a1), −S(a2)]], a = Mν) with the Munk block × ``munk``."""
    a1x, a1y, a1z, a2x, a2y, a2z = _product(params, offset, diagonal, u, v, w, p, q, r)
    return (
        a1y * r - a1z * q,
        a1z * p - a1x * r,
        a1x * q - a1y * p,
        munk * (a1y * w - a1z * v) + (a2y * r - a2z * q),
        munk * (a1z * u - a1x * w) + (a2z * p - a2x * r),
        munk * (a1x * v - a1y * u) + (a2x * q - a2y * p),
    )


@jit(inline=True)
def _tail(
    params: np.ndarray, i_area: int, i_pos: int, axis: int, u: float, v: float, w: float, p: float, q: float, r: float
) -> tuple[float, float, float, float, float]:
    """One tail's (Y, Z, K, M, N): lift ½ρS·CL_α·|u|·v⊥ + cross-flow drag ½ρ·C_D·S·v⊥|v⊥|; ``axis`` 1 sway, 2 heave."""
    rx, ry, rz = params[i_pos], params[i_pos + 1], params[i_pos + 2]
    half_rho_s = 0.5 * params[P_RHO] * params[i_area]
    if axis == 1:
        vel = v + r * rx - p * rz
    else:
        vel = w + p * ry - q * rx
    force = -half_rho_s * (params[P_CLA] * abs(u) * vel + params[P_CDC] * abs(vel) * vel)
    fy = force if axis == 1 else 0.0
    fz = force if axis == 2 else 0.0
    return fy, fz, ry * fz - rz * fy, -rx * fz, rx * fy


@jit(inline=True)
def _hull_terms(
    params: np.ndarray,
    diagonal: bool,
    q0: float,
    q1: float,
    q2: float,
    q3: float,
    u: float,
    v: float,
    w: float,
    p: float,
    q: float,
    r: float,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """(u_r, v_r, w_r) and the hull wrench −C_RB(ν)ν − C_A(ν_r)ν_r − D(ν_r)ν_r − g(η) + τ_tails."""
    # ν_r: relative to the water current (in still water R(q)ᵀ·0 = 0 and ν − 0 = ν exactly)
    ncx, ncy, ncz = params[P_CURRENT], params[P_CURRENT + 1], params[P_CURRENT + 2]
    if ncx == 0.0 and ncy == 0.0 and ncz == 0.0:
        ur, vr, wr = u, v, w
    else:
        cu, cv, cw = rotate_ned_to_body(q0, q1, q2, q3, ncx, ncy, ncz)
        ur, vr, wr = u - cu, v - cv, w - cw
    # −C_RB(ν)ν − C_A(ν_r)ν_r
    t0, t1, t2, t3, t4, t5 = _coriolis(params, P_MRB, diagonal, 1.0, u, v, w, p, q, r)
    c0, c1, c2, c3, c4, c5 = _coriolis(params, P_MA, diagonal, params[P_MUNK], ur, vr, wr, p, q, r)
    t0, t1, t2, t3, t4, t5 = t0 + c0, t1 + c1, t2 + c2, t3 + c3, t4 + c4, t5 + c5
    # −D(ν_r)ν_r
    t0 += (params[P_DLIN] + params[P_DQUAD] * abs(ur)) * ur
    t1 += (params[P_DLIN + 1] + params[P_DQUAD + 1] * abs(vr)) * vr
    t2 += (params[P_DLIN + 2] + params[P_DQUAD + 2] * abs(wr)) * wr
    t3 += (params[P_DLIN + 3] + params[P_DQUAD + 3] * abs(p)) * p
    t4 += (params[P_DLIN + 4] + params[P_DQUAD + 4] * abs(q)) * q
    t5 += (params[P_DLIN + 5] + params[P_DQUAD + 5] * abs(r)) * r
    # −g(η): weight W at r_g and buoyancy B at r_b, along the NED down direction
    dx, dy, dz = gravity_direction_body(q0, q1, q2, q3)
    w_net = params[P_W] - params[P_B]
    t0 += w_net * dx
    t1 += w_net * dy
    t2 += w_net * dz
    for i_r, mag in ((P_RG, params[P_W]), (P_RB, -params[P_B])):
        rx, ry, rz = params[i_r], params[i_r + 1], params[i_r + 2]
        fx, fy, fz = mag * dx, mag * dy, mag * dz
        t3 += ry * fz - rz * fy
        t4 += rz * fx - rx * fz
        t5 += rx * fy - ry * fx
    # tails
    for i_area, i_pos, axis in ((P_SV, P_RV, 1), (P_SH, P_RH, 2)):
        if params[i_area] != 0.0:
            fy, fz, mx, my, mz = _tail(params, i_area, i_pos, axis, ur, vr, wr, p, q, r)
            t1 += fy
            t2 += fz
            t3 += mx
            t4 += my
            t5 += mz
    return ur, vr, wr, t0, t1, t2, t3, t4, t5


@jit(inline=True)
def tabulated_derivative(
    src: np.ndarray,
    src_row: int,
    params: np.ndarray,
    table: np.ndarray,
    speed_grid: np.ndarray,
    basis: np.ndarray,
    s: int,
    stage: int,
    diagonal: bool,
    dst: np.ndarray,
    dst_row: int,
) -> None:
    """ẋ of the state ``src[src_row]`` at stage ``stage`` of substep ``s``, into ``dst[dst_row]``.

    ``integrate.state_derivative`` is this at any time; here at t = s·dt (stage 0), t + dt/2 (1) or t + dt (2).

    Args:
        src: array whose row ``src_row`` is the state (13,).
        src_row: that row.
        params: packed parameters.
        table: the cycle's fin force table (n_fins, n_U, 2, n_coef).
        speed_grid: the kinematics library's inflow-speed grid.
        basis: ``phase_basis_table`` of this vehicle's cycle and ``n_sub``.
        s: substep index.
        stage: 0, 1 or 2 (stage time t, t + dt/2, t + dt).
        diagonal: ``mass_matrices_are_diagonal(params)``.
        dst: array whose row ``dst_row`` receives ẋ.
        dst_row: that row.
    """
    q0, q1, q2, q3 = src[src_row, I_QUAT], src[src_row, I_QUAT + 1], src[src_row, I_QUAT + 2], src[src_row, I_QUAT + 3]
    u, v, w = src[src_row, I_NU], src[src_row, I_NU + 1], src[src_row, I_NU + 2]
    p, q, r = src[src_row, I_NU + 3], src[src_row, I_NU + 4], src[src_row, I_NU + 5]
    ur, vr, wr, t0, t1, t2, t3, t4, t5 = _hull_terms(params, diagonal, q0, q1, q2, q3, u, v, w, p, q, r)
    # fins: local inflow U_i = u_r + q·z_i − r·y_i; force (X, 0, Z) at r_i (written out here rather than in a helper:
    # an inlined helper would rebind the arrays inside this loop, and numba cannot prune that reference counting)
    n_u = speed_grid.shape[0]
    for f in range(int(params[P_NFIN])):
        rx = params[P_FINPOS + 3 * f]
        ry = params[P_FINPOS + 3 * f + 1]
        rz = params[P_FINPOS + 3 * f + 2]
        inflow = ur + q * rz - r * ry
        if inflow <= speed_grid[0]:
            i0, i1, frac = 0, 0, 0.0
        elif inflow >= speed_grid[n_u - 1]:
            i0, i1, frac = n_u - 1, n_u - 1, 0.0
        else:
            i1 = 1
            while speed_grid[i1] < inflow:
                i1 += 1
            i0 = i1 - 1
            frac = (inflow - speed_grid[i0]) / (speed_grid[i1] - speed_grid[i0])
        fx = 0.0
        fz = 0.0
        for k in range(table.shape[3]):
            b = basis[s, stage, k]
            fx += ((1.0 - frac) * table[f, i0, 0, k] + frac * table[f, i1, 0, k]) * b
            fz += ((1.0 - frac) * table[f, i0, 1, k] + frac * table[f, i1, 1, k]) * b
        t0 += fx
        t2 += fz
        t3 += ry * fz
        t4 += rz * fx - rx * fz
        t5 += -ry * fx
    # kinematics, then ν̇ = M⁻¹ τ
    d = dst_row
    dst[d, I_POS], dst[d, I_POS + 1], dst[d, I_POS + 2] = rotate_body_to_ned(q0, q1, q2, q3, u, v, w)
    dst[d, I_QUAT], dst[d, I_QUAT + 1], dst[d, I_QUAT + 2], dst[d, I_QUAT + 3] = quaternion_rate(
        q0, q1, q2, q3, p, q, r
    )
    a0, a1, a2, a3, a4, a5 = _product(params, P_MINV, diagonal, t0, t1, t2, t3, t4, t5)
    dst[d, I_NU], dst[d, I_NU + 1], dst[d, I_NU + 2] = a0, a1, a2
    dst[d, I_NU + 3], dst[d, I_NU + 4], dst[d, I_NU + 5] = a3, a4, a5


@jit
def _rk4_cycle(
    x: np.ndarray,
    params: np.ndarray,
    table: np.ndarray,
    speed_grid: np.ndarray,
    basis: np.ndarray,
    diagonal: bool,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    work: np.ndarray,
) -> None:
    """The classic RK4 loop over ``tabulated_derivative``, the quaternion renormalised after each substep.

    The four stages run as one loop (one call site, so one compiled specialisation of ẋ): stage j's derivative goes
    into ``work[j]`` and the next stage's state into ``work[4]``.
    """
    n_sub = basis.shape[0]
    dt = params[P_CYCLE] / n_sub
    for s in range(n_sub):
        for i in range(STATE_DIM):
            record_x[s, i] = x[i]
            work[_STAGE_X, i] = x[i]
        for j in range(4):
            stage_time = (j + 1) // 2  # stages at t, t + dt/2, t + dt/2, t + dt
            tabulated_derivative(work, _STAGE_X, params, table, speed_grid, basis, s, stage_time, diagonal, work, j)
            if j < 3:
                h = 0.5 * dt if j < 2 else dt
                for i in range(STATE_DIM):
                    work[_STAGE_X, i] = x[i] + h * work[j, i]
        for i in range(STATE_DIM):
            record_xdot[s, i] = work[0, i]
            x[i] += dt / 6.0 * (work[0, i] + 2.0 * work[1, i] + 2.0 * work[2, i] + work[3, i])
        norm = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
        for i in range(I_QUAT, I_QUAT + 4):
            x[i] /= norm


@jit
def rk4_cycle(
    x: np.ndarray,
    params: np.ndarray,
    table: np.ndarray,
    speed_grid: np.ndarray,
    basis: np.ndarray,
    diagonal: bool,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    work: np.ndarray,
) -> None:
    """Advance ``x`` in place through one fin cycle of RK4 substeps (``_rk4_cycle``).

    Args:
        x: state (13,), advanced in place.
        params: packed parameters.
        table: the cycle's fin force table.
        speed_grid: the kinematics library's inflow-speed grid.
        basis: ``phase_basis_table(params[P_CYCLE], n_sub, ...)``, shape (n_sub, 3, n_coef); fixes n_sub.
        diagonal: ``mass_matrices_are_diagonal(params)``.
        record_x: (n_sub, 13) out: the state at the start of each substep.
        record_xdot: (n_sub, 13) out: its derivative.
        work: (``WORK_ROWS``, 13) scratch.
    """
    # the literal True/False makes ``diagonal`` a compile-time constant below (one specialisation each)
    if diagonal:
        _rk4_cycle(x, params, table, speed_grid, basis, True, record_x, record_xdot, work)
    else:
        _rk4_cycle(x, params, table, speed_grid, basis, False, record_x, record_xdot, work)


@jit
def command_and_integrate(
    library: np.ndarray,
    thrust_membership: np.ndarray,
    lift_membership: np.ndarray,
    bias_rad: np.ndarray,
    efficiency: np.ndarray,
    composition: int,
    table: np.ndarray,
    x: np.ndarray,
    params: np.ndarray,
    speed_grid: np.ndarray,
    basis: np.ndarray,
    diagonal: bool,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    work: np.ndarray,
) -> None:
    """``fins.build_command_table`` into ``table``, then ``rk4_cycle``: one fin cycle in one compiled call."""
    build_command_table(library, thrust_membership, lift_membership, bias_rad, efficiency, composition, table)
    rk4_cycle(x, params, table, speed_grid, basis, diagonal, record_x, record_xdot, work)
