"""One vehicle's fin cycle: the entry points ``Plant`` and the single-vehicle paths call.

The plant has one derivative, ``lane_derivative.lane_derivative`` (hull, tails, restoring forces and fins), and one
RK4 cycle, ``lanes._block_rk4``; one vehicle is a block of one lane (``lanes.vehicle_cycle``), so the single env, the
batch and the vector env integrate with the same compiled arithmetic. This module adds what a single vehicle needs
around it:

- ``phase_basis_table``: the harmonic basis depends only on the time into the cycle, and every cycle restarts the
  phase at 0 with the same ``n_sub``, so the three stage times of each substep (t, t + dt/2, t + dt) are tabulated
  once per vehicle, with exactly the expressions ``integrate.state_derivative`` evaluates per call: no ``sin``/``cos``
  per ẋ.
- ``mass_matrices_are_diagonal``: when the three packed mass matrices are diagonal (every vehicle ``pack_params``
  builds) the products skip their zero terms; dropping ``+ 0·x`` leaves a sum unchanged.
- ``rk4_cycle`` and ``command_and_integrate`` (the fin table of the cycle's command, then the cycle: one compiled call
  per fin cycle).
"""

from __future__ import annotations

import numpy as np

from fin_env._compile import jit
from fin_env.dynamics.fins import build_command_table, harmonic_basis
from fin_env.dynamics.lanes import vehicle_cycle
from fin_env.dynamics.packing import P_MA, P_MINV, P_MRB

__all__ = [
    "command_and_integrate",
    "mass_matrices_are_diagonal",
    "phase_basis_table",
    "rk4_cycle",
]

STAGE_START, STAGE_MID, STAGE_END = 0, 1, 2  # the rows of a phase basis table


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


rk4_cycle = vehicle_cycle  # one vehicle's fin cycle of RK4 substeps: the plant's block of one lane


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
) -> None:
    """``fins.build_command_table`` into ``table``, then ``rk4_cycle``: one fin cycle in one compiled call."""
    build_command_table(library, thrust_membership, lift_membership, bias_rad, efficiency, composition, table)
    vehicle_cycle(x, params, table, speed_grid, basis, diagonal, record_x, record_xdot)
