"""The plant's derivative at any time into a fin cycle, and one fin cycle of the plant's RK4.

The plant has one derivative, ``lane_derivative.lane_derivative`` (hull, tails, restoring forces and fins; one vehicle
is a block of one lane, ``lane_derivative.vehicle_derivative``). ``state_derivative`` evaluates it at any time into the
cycle, with the harmonic basis of that one phase, for integrators other than the plant's own: the tests hold the
plant's RK4 to scipy's ``solve_ivp`` over it, and a textbook RK4 loop over it to the plant's substep record.
``integrate_cycle`` is that RK4 (``kernel.rk4_cycle``) with its phase basis tabulated per call; ``Plant`` calls
``kernel`` directly with its basis and work buffers allocated once.

The RK4 advances the 13-element state through the ``n_sub`` substeps of one fin cycle with the cycle's force table
latched, and records the state and its derivative at the start of every substep (the RK4 first stage, so the record
costs nothing extra). The sensor models sample from that record. The quaternion is renormalised after every
substep. The fin phase restarts at 0 at each cycle (the controller latches at the cycle boundary).
"""

from __future__ import annotations

import numpy as np

from fin_env._compile import jit
from fin_env.dynamics.fins import harmonic_basis
from fin_env.dynamics.kernel import mass_matrices_are_diagonal, phase_basis_table, rk4_cycle
from fin_env.dynamics.lane_derivative import vehicle_derivative
from fin_env.dynamics.packing import P_CYCLE

__all__ = ["integrate_cycle", "state_derivative"]


@jit
def state_derivative(
    x: np.ndarray,
    t_in_cycle: float,
    params: np.ndarray,
    table: np.ndarray,
    speed_grid: np.ndarray,
    scratch: np.ndarray,
    xdot: np.ndarray,
) -> None:
    """ẋ of the full plant at time ``t_in_cycle`` into the current fin cycle, into ``xdot``.

    ``lane_derivative.vehicle_derivative`` at the phase ``t_in_cycle / cycle``; ``scratch`` is a work vector of
    length ≥ n_coef (the harmonic basis of that phase).
    """
    basis = scratch[: table.shape[3]]
    harmonic_basis(t_in_cycle / params[P_CYCLE], basis)
    vehicle_derivative(x, params, table, speed_grid, basis, mass_matrices_are_diagonal(params), xdot)


@jit
def integrate_cycle(
    x: np.ndarray,
    params: np.ndarray,
    table: np.ndarray,
    speed_grid: np.ndarray,
    n_sub: int,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
) -> None:
    """Advance ``x`` in place through one fin cycle of ``n_sub`` RK4 substeps.

    Tabulates the phase basis on every call; ``Plant`` keeps it and calls ``kernel.rk4_cycle`` directly.

    Args:
        x: state (13,), advanced in place.
        params: packed parameters (``packing.pack_params``).
        table: the cycle's fin force table (``fins.build_command_table``).
        speed_grid: the kinematics library's inflow-speed grid.
        n_sub: substeps per cycle; dt = cycle / n_sub.
        record_x: (n_sub, 13) out: the state at the start of each substep.
        record_xdot: (n_sub, 13) out: its derivative (ν̇ in the last six columns).
    """
    basis = np.empty((n_sub, 3, table.shape[3]))
    phase_basis_table(params[P_CYCLE], n_sub, basis)
    rk4_cycle(x, params, table, speed_grid, basis, mass_matrices_are_diagonal(params), record_x, record_xdot)
