"""The plant's RK4 fin cycle, for a block of vehicles one per SIMD lane; a single vehicle is a block of one lane.

The plant's derivative (``lane_derivative``) runs for a block of ``LANES`` vehicles at once, one vehicle per SIMD
lane; ``vehicle_cycle`` runs it for one vehicle (``Plant``, ``kernel.rk4_cycle``). Every per-vehicle number
(state, stage derivatives, packed parameters, fin force tables) is transposed once per cycle into a structure of
arrays whose innermost (fastest) index is the lane, and ẋ is one loop over the lanes with no inner loop of unknown
length and no branch, so LLVM turns it into vector instructions (AVX2/AVX-512 on x86). What it takes:

- The loop bounds inside the lane loop (fins, speed-grid points, harmonic coefficients) are compile-time constants:
  the kernel is specialised on (n_fins, n_U, n_coef) (``LANE_SHAPES``, passed as tuples of those lengths), and LLVM
  unrolls those loops.
- Branches become arithmetic that gives the same numbers, or one flag per block. A block whose vehicles are all in
  still water skips the current's rotation (ν_r = ν exactly); in a block with any current every lane rotates its own
  (a zero current subtracts ±0, which leaves ν unchanged). A tail of zero area is always evaluated (it adds ±0). The
  speed-grid interpolation picks its segment by comparisons and weights each grid point (1 − f at the segment's
  start, f at its end, 0 elsewhere): adding the zero-weighted points adds ±0, so the sum is (1 − f)·T[i0] + f·T[i1].
- ``diagonal`` mass matrices are a flag per block (every vehicle ``pack_params`` builds: the origin is at the CG and
  the added mass is diagonal, so the products skip their zero terms); a block with any dense vehicle takes the dense
  products, which equal the diagonal ones on a diagonal vehicle (the skipped terms are ±0).
- A fin's force is its harmonic series summed at each speed-grid point and then interpolated in inflow speed
  (``phase_forces``, once per substep and stage time for all four RK4 stages): 1.06× the speed of interpolating each
  coefficient first in the two-fin block, 1.11× in the four-fin one (measured). Fused multiply-add is allowed
  (``jit_contract``).

A block of one vehicle (``vehicle_cycle``) reads its sizes at run time (one compiled specialisation for any design);
a wider block of a design outside ``LANE_SHAPES`` runs its vehicles as blocks of one lane (the same numbers, without
the vector speed). Every lane computes exactly what a block of one lane computes for that vehicle, up to the
roundings the vectoriser's fused multiply-adds may place differently (15 s of 33 varied vehicles stayed within
1.3e-14 of ``Plant``; the tests hold it to 1e-9).

Layout of a block's work arrays (flat, row-major, the lane last): state ``x`` and stage input (13, L), stage
derivatives (4, 13, L), lane parameters (P, L), lane fin tables (n_fins, n_U, 2, n_coef, L). A block whose
vehicles run out (N not a multiple of ``LANES``) fills its idle lanes with copies of its first vehicle and writes
nothing back from them.

The derivative and the fin forces of a block (``lane_derivative``, ``phase_forces``) are in
``fin_env.dynamics.lane_derivative``; this module holds the RK4 block loop, its specialisations and the entry points.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fin_env._compile import jit, prange
from fin_env.dynamics.fins import command_table_row
from fin_env.dynamics.lane_derivative import (
    LANES,
    NARROW_LANES,
    ONE_LANE,
    Dims,
    jit_contract,
    lane_derivative,
    phase_forces,
)
from fin_env.dynamics.packing import I_QUAT, P_CURRENT, P_CYCLE, STATE_DIM

__all__ = [
    "LANES",
    "LANE_SHAPES",
    "NARROW_LANES",
    "lane_block",
    "lane_cycles",
    "lane_record_rows",
    "lane_record_shape",
    "n_lane_blocks",
    "new_lane_record",
    "vehicle_cycle",
]

# (n_fins, n_U, n_coef) of the fin tables the vectorised blocks are compiled for (the bundled two- and four-fin
# designs); any other design runs its vehicles as blocks of one lane (``vehicle_cycle``) inside the same parallel loop
LANE_SHAPES = ((2, 3, 5), (4, 3, 5))

# the lane counts as tuples of that length: numba types a tuple by its length, so ``len(lanes)`` is a
# compile-time constant of the kernel it is passed to (one specialisation per width)
_WIDE = (0,) * LANES
_NARROW = (0,) * NARROW_LANES


@jit_contract
def _block_rk4(
    states: np.ndarray,
    params: np.ndarray,
    tables: np.ndarray,
    grid: np.ndarray,
    basis: np.ndarray,
    v0: int,
    n_valid: int,
    diagonal: bool,
    dims: Dims,
    lanes: tuple[int, ...],
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    lane_record: np.ndarray,
) -> None:
    """One RK4 fin cycle of the vehicles ``v0 .. v0 + n_valid − 1`` (a block of ``len(lanes)`` lanes).

    The classic RK4 over ``lane_derivative``, the quaternion renormalised after each substep; the record of each
    substep is its starting state and that state's derivative (the first stage).

    ``dims`` as in ``lane_derivative``; ``diagonal``: every vehicle of the block has diagonal mass matrices. A block
    whose vehicles are all in still water skips the current's rotation (``lane_derivative``'s ``still``).

    Transposes their states, parameters and fin tables into lane-last work arrays, runs the RK4 substeps over
    ``lane_derivative`` and writes the states of the valid lanes back, and the substep record: into ``record_x``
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
        i = 0  # the table in row-major order (indexed, not through a view of it: see lane_derivative)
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
        phase_forces(lt, basis, s, dims, lanes, ph)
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
            lane_derivative(stage_x, lp, ph, stage_time, grid, diagonal, still, dims, lanes, hw, k, j, n_ln)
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
    """``_block_rk4`` specialised on the table shape (``LANE_SHAPES``) and the lane width, else one lane per vehicle.

    A block of one vehicle (a vector env of one, or the last vehicle of a batch) runs one lane (``_one_lane``).

    A block of at most ``NARROW_LANES`` vehicles (a small batch, or the last block of a large one) runs the narrow
    kernel: about 0.85× the time of a wide block with the same vehicles (measured at 8 vehicles). The record goes
    where ``_block_rk4`` puts it (blocks of one lane write ``record_x`` and ``record_xdot``, copied into a
    non-empty ``lane_record``).
    """
    # literal tuples: compile-time sizes inside (one specialisation per table shape and lane width)
    args = (states, params, tables, grid, basis, v0, n_valid, diagonal)
    if n_valid == 1:
        _one_lane(states, params, tables, grid, basis, v0, diagonal, record_x, record_xdot, lane_record)
    elif n_u == 3 and n_coef == 5 and n_fins == 2:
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
        no_lane_record = np.empty((0, 0, 0))
        for v in range(v0, v0 + n_valid):
            _one_lane(states, params, tables, grid, basis, v, diagonal, record_x, record_xdot, no_lane_record)
            if lane_record.shape[0] > 0:  # into the lane layout of ``lane_block``
                for s in range(basis.shape[0]):
                    for i in range(STATE_DIM):
                        lane_record[0, s, i * LANES + v - v0] = record_x[v, s, i]
                        lane_record[1, s, i * LANES + v - v0] = record_xdot[v, s, i]


@jit
def _one_lane(
    states: np.ndarray,
    params: np.ndarray,
    tables: np.ndarray,
    grid: np.ndarray,
    basis: np.ndarray,
    v: int,
    diagonal: bool,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
    lane_record: np.ndarray,
) -> None:
    """Vehicle ``v`` as a block of one lane: the sizes of ``LANE_SHAPES`` as constants, any other read at run time.

    ``lane_record`` as in ``_block_rk4`` (the vehicle is lane 0).
    """
    n_fins, n_u, n_coef = tables.shape[1], tables.shape[2], tables.shape[4]
    args = (states, params, tables, grid, basis, v, 1, diagonal)
    if n_u == 3 and n_coef == 5 and n_fins == 2:
        _block_rk4(*args, ((0, 0), (0, 0, 0), (0, 0, 0, 0, 0)), ONE_LANE, record_x, record_xdot, lane_record)
    elif n_u == 3 and n_coef == 5 and n_fins == 4:
        _block_rk4(*args, ((0, 0, 0, 0), (0, 0, 0), (0, 0, 0, 0, 0)), ONE_LANE, record_x, record_xdot, lane_record)
    else:
        dims = (range(n_fins), range(n_u), range(n_coef))
        _block_rk4(*args, dims, ONE_LANE, record_x, record_xdot, lane_record)


@jit
def vehicle_cycle(
    x: np.ndarray,
    params: np.ndarray,
    table: np.ndarray,
    grid: np.ndarray,
    basis: np.ndarray,
    diagonal: bool,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
) -> None:
    """Advance one vehicle's state ``x`` (13,) in place through one fin cycle: ``_block_rk4`` on a block of one lane.

    Args:
        x: state (13,), advanced in place.
        params: packed parameters (P,).
        table: the cycle's fin force table (n_fins, n_U, 2, n_coef).
        grid: the kinematics library's inflow-speed grid.
        basis: ``kernel.phase_basis_table`` of the cycle, (n_sub, 3, n_coef); fixes n_sub.
        diagonal: ``kernel.mass_matrices_are_diagonal(params)`` (False is always correct, and slower).
        record_x: (≥ n_sub, 13) out: the state at the start of each substep.
        record_xdot: (≥ n_sub, 13) out: its derivative.
    """
    _one_lane(
        x.reshape((1, x.shape[0])),
        params.reshape((1, params.shape[0])),
        table.reshape((1, table.shape[0], table.shape[1], table.shape[2], table.shape[3])),
        grid,
        basis,
        0,
        diagonal,
        record_x.reshape((1, record_x.shape[0], record_x.shape[1])),
        record_xdot.reshape((1, record_xdot.shape[0], record_xdot.shape[1])),
        np.empty((0, 0, 0)),
    )


@jit(parallel=True)
def lane_cycles(plant: tuple[Any, ...]) -> None:
    """``kernel.command_and_integrate`` for every vehicle, ``LANES`` vehicles per SIMD block, blocks in parallel.

    ``plant`` is the tuple ``lane_block`` takes (``BatchPlant.lane_arguments``). Every per-vehicle array has the
    vehicle first (``BatchPlant``'s arrays); the results equal ``Plant``'s (see the module docstring).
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
            blocks of one lane, one per vehicle (``vehicle_cycle``: bit-identical to ``Plant``, slower).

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
