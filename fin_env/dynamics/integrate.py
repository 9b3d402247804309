"""Fixed-step RK4 over one fin cycle: the plant's hot loop.

``state_derivative`` and ``integrate_cycle_reference`` are the readable reference: ẋ assembled from
``rigid_body.hull_wrench`` and ``fins.add_fin_wrench``, and the RK4 loop over it. ``integrate_cycle`` gives the same
numbers through the fast path of ``kernel`` (the tests compare the two to 1e-12); ``Plant`` calls that path directly
with its phase basis and work buffers allocated once.

Each integrator advances the 13-element state through the ``n_sub`` substeps of one fin cycle with the cycle's
force table latched, and records the state and its derivative at the start of every substep (the RK4 first stage,
so the record costs nothing extra). The sensor models sample from that record. The quaternion is renormalised after
every substep. The fin phase restarts at 0 at each cycle (the controller latches at the cycle boundary).
"""

from __future__ import annotations

import math

import numpy as np

from fin_env._compile import jit
from fin_env.dynamics.fins import add_fin_wrench, harmonic_basis
from fin_env.dynamics.kernel import WORK_ROWS, mass_matrices_are_diagonal, phase_basis_table, rk4_cycle
from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT, P_CYCLE, P_MINV, STATE_DIM
from fin_env.dynamics.rigid_body import hull_wrench, quaternion_rate, relative_velocity, rotate_body_to_ned

__all__ = ["integrate_cycle", "integrate_cycle_reference", "state_derivative"]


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

    ``scratch`` is a work vector of length ≥ 12 + n_coef (no allocation here).
    """
    q0, q1, q2, q3 = x[I_QUAT], x[I_QUAT + 1], x[I_QUAT + 2], x[I_QUAT + 3]
    u, v, w, p, q, r = x[I_NU], x[I_NU + 1], x[I_NU + 2], x[I_NU + 3], x[I_NU + 4], x[I_NU + 5]
    nu_r = scratch[0:6]
    tau = scratch[6:12]
    basis = scratch[12 : 12 + table.shape[3]]
    relative_velocity(x, params, nu_r)
    hull_wrench(x, params, nu_r, tau)
    harmonic_basis(t_in_cycle / params[P_CYCLE], basis)
    add_fin_wrench(nu_r, params, table, speed_grid, basis, tau)
    dx, dy, dz = rotate_body_to_ned(q0, q1, q2, q3, u, v, w)
    xdot[I_POS] = dx
    xdot[I_POS + 1] = dy
    xdot[I_POS + 2] = dz
    dq0, dq1, dq2, dq3 = quaternion_rate(q0, q1, q2, q3, p, q, r)
    xdot[I_QUAT] = dq0
    xdot[I_QUAT + 1] = dq1
    xdot[I_QUAT + 2] = dq2
    xdot[I_QUAT + 3] = dq3
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += params[P_MINV + 6 * i + j] * tau[j]
        xdot[I_NU + i] = acc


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
    """Advance ``x`` in place through one fin cycle of ``n_sub`` RK4 substeps (``integrate_cycle_reference``'s result).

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
    work = np.empty((WORK_ROWS, STATE_DIM))
    rk4_cycle(x, params, table, speed_grid, basis, mass_matrices_are_diagonal(params), record_x, record_xdot, work)


@jit
def integrate_cycle_reference(
    x: np.ndarray,
    params: np.ndarray,
    table: np.ndarray,
    speed_grid: np.ndarray,
    n_sub: int,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
) -> None:
    """Advance ``x`` in place through one fin cycle of ``n_sub`` RK4 substeps (the reference loop).

    Args:
        x: state (13,), advanced in place.
        params: packed parameters (``packing.pack_params``).
        table: the cycle's fin force table (``fins.build_command_table``).
        speed_grid: the kinematics library's inflow-speed grid.
        n_sub: substeps per cycle; dt = cycle / n_sub.
        record_x: (n_sub, 13) out: the state at the start of each substep.
        record_xdot: (n_sub, 13) out: its derivative (ν̇ in the last six columns).
    """
    dt = params[P_CYCLE] / n_sub
    scratch = np.empty(12 + table.shape[3])
    k1 = np.empty(STATE_DIM)
    k2 = np.empty(STATE_DIM)
    k3 = np.empty(STATE_DIM)
    k4 = np.empty(STATE_DIM)
    tmp = np.empty(STATE_DIM)
    for s in range(n_sub):
        t = s * dt
        state_derivative(x, t, params, table, speed_grid, scratch, k1)
        for i in range(STATE_DIM):
            record_x[s, i] = x[i]
            record_xdot[s, i] = k1[i]
            tmp[i] = x[i] + 0.5 * dt * k1[i]
        state_derivative(tmp, t + 0.5 * dt, params, table, speed_grid, scratch, k2)
        for i in range(STATE_DIM):
            tmp[i] = x[i] + 0.5 * dt * k2[i]
        state_derivative(tmp, t + 0.5 * dt, params, table, speed_grid, scratch, k3)
        for i in range(STATE_DIM):
            tmp[i] = x[i] + dt * k3[i]
        state_derivative(tmp, t + dt, params, table, speed_grid, scratch, k4)
        for i in range(STATE_DIM):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        norm = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
        for i in range(I_QUAT, I_QUAT + 4):
            x[i] /= norm
