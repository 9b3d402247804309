"""The plant as one object: a vehicle's packed parameters, kinematics library, state and buffers.

``Plant`` is the thin stateful shell around the pure hot loop. It packs everything once, allocates every buffer once
(including the tabulated phase basis of the fast path, ``kernel``), and each ``step_cycle`` call builds the cycle's
fin force table and integrates one fin cycle in a single compiled call. It holds no randomness.
"""

from __future__ import annotations

import numpy as np

from fin_env.config import VehicleConfig
from fin_env.dynamics.fins import COMPOSITION_CODES, KinematicsLibrary
from fin_env.dynamics.kernel import command_and_integrate, mass_matrices_are_diagonal, phase_basis_table
from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT, P_CYCLE, STATE_DIM, PlantModifiers, pack_params
from fin_env.dynamics.rigid_body import euler_from_quaternion, quaternion_from_euler

__all__ = ["Plant"]


class Plant:
    """6-DOF pectoral-fin vehicle stepped one fin cycle at a time.

    Args:
        vehicle: the validated vehicle.
        modifiers: physical changes (drag scale, mass error, current) applied when packing.

    Attributes:
        params: the packed parameter vector; assigning it refreshes what the fast path derives from it.
        table: the last cycle's fin force table (n_fins, n_U, 2, n_coef).
        state: the 13-element state ``[x, y, z, q0..q3, u, v, w, p, q, r]``.
        time_s: simulated time since ``reset``.
        record_x, record_xdot: state and derivative at the start of each substep of the last cycle.
    """

    def __init__(self, vehicle: VehicleConfig, modifiers: PlantModifiers | None = None) -> None:
        self.vehicle = vehicle
        self.fin_names = vehicle.fin_model.fin_names
        self.n_fins = len(self.fin_names)
        self.n_sub = vehicle.substeps_per_cycle
        self.cycle_s = vehicle.fin_model.cycle_s
        self.dt_s = self.cycle_s / self.n_sub
        self.library = KinematicsLibrary.from_config(vehicle.fin_model)
        self.composition = COMPOSITION_CODES[vehicle.fin_model.composition]
        self.table = np.zeros((self.n_fins, *self.library.tables.shape[1:]))
        self.basis = np.zeros((self.n_sub, 3, self.table.shape[3]))
        self.params = pack_params(vehicle, modifiers)
        self.state = np.zeros(STATE_DIM)
        self.record_x = np.zeros((self.n_sub, STATE_DIM))
        self.record_xdot = np.zeros((self.n_sub, STATE_DIM))
        self.time_s = 0.0
        self.reset()

    @property
    def params(self) -> np.ndarray:
        """The packed parameter vector (``packing.pack_params``)."""
        return self._params

    @params.setter
    def params(self, params: np.ndarray) -> None:
        self._params = np.ascontiguousarray(params, dtype=np.float64)
        self._diagonal = bool(mass_matrices_are_diagonal(self._params))
        phase_basis_table(float(self._params[P_CYCLE]), self.n_sub, self.basis)
        self._packed_for: PlantModifiers | None = None

    def set_modifiers(self, modifiers: PlantModifiers | None) -> None:
        """Repack the physical parameters (e.g. a new drag scale for the next episode).

        The packed parameters are kept when ``modifiers`` equals the last call's (an episode reset with the
        same modifiers costs a comparison); assigning ``params`` directly always takes effect.
        """
        modifiers = modifiers if modifiers is not None else PlantModifiers()
        if modifiers == self._packed_for:
            return
        self.params = pack_params(self.vehicle, modifiers)
        self._packed_for = modifiers

    def reset(
        self,
        position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        euler_rad: tuple[float, float, float] = (0.0, 0.0, 0.0),
        nu: tuple[float, ...] = (0.0,) * 6,
    ) -> None:
        """Place the vehicle: NED position, ZYX Euler attitude (φ, θ, ψ) and body velocity ν."""
        self.state[I_POS : I_POS + 3] = position_ned_m
        self.state[I_QUAT : I_QUAT + 4] = quaternion_from_euler(*euler_rad)
        self.state[I_NU : I_NU + 6] = nu
        self.time_s = 0.0

    def step_cycle(
        self,
        thrust_membership: np.ndarray,
        lift_membership: np.ndarray,
        bias_rad: np.ndarray,
        efficiency: np.ndarray,
    ) -> None:
        """Latch one cycle's per-fin command and integrate the cycle.

        Args:
            thrust_membership: signed per-fin thrust membership in [−1, 1] (negative = reverse set).
            lift_membership: signed per-fin lift membership in [−1, 1] (negative = down-lift set).
            bias_rad: per-fin rotation bias β (rad).
            efficiency: per-fin thrust efficiency η ≥ 0 multiplying all of that fin's forces.
        """
        command_and_integrate(
            self.library.tables,
            np.asarray(thrust_membership, dtype=np.float64),
            np.asarray(lift_membership, dtype=np.float64),
            np.asarray(bias_rad, dtype=np.float64),
            np.asarray(efficiency, dtype=np.float64),
            self.composition,
            self.table,
            self.state,
            self._params,
            self.library.speed_grid,
            self.basis,
            self._diagonal,
            self.record_x,
            self.record_xdot,
        )
        self.time_s += self.cycle_s

    def get_state(self) -> dict[str, np.ndarray | float]:
        """What the next ``step_cycle`` depends on, as copies: state, time, last record and packed parameters."""
        return {
            "state": self.state.copy(),
            "time_s": float(self.time_s),
            "record_x": self.record_x.copy(),
            "record_xdot": self.record_xdot.copy(),
            "params": self._params.copy(),
        }

    def set_state(self, state: dict[str, np.ndarray | float]) -> None:
        """Restore ``get_state``'s dict (call ``set_modifiers`` first: parameters equal to its packing are kept)."""
        self.state[:] = state["state"]
        self.time_s = float(state["time_s"])
        self.record_x[:] = state["record_x"]
        self.record_xdot[:] = state["record_xdot"]
        params = np.asarray(state["params"], dtype=np.float64)
        if params.shape != self._params.shape:
            raise ValueError(f"plant params: shape {params.shape}, this vehicle packs {self._params.shape}")
        if not np.array_equal(params, self._params):
            self.params = params

    @property
    def position_ned_m(self) -> np.ndarray:
        """NED position of the CG (m)."""
        return self.state[I_POS : I_POS + 3].copy()

    @property
    def nu(self) -> np.ndarray:
        """Body velocity ν = [u, v, w, p, q, r]."""
        return self.state[I_NU : I_NU + 6].copy()

    @property
    def euler_rad(self) -> tuple[float, float, float]:
        """ZYX Euler angles (φ, θ, ψ) (rad)."""
        return euler_from_quaternion(*self.state[I_QUAT : I_QUAT + 4])

    def is_finite(self) -> bool:
        """False once the state has blown up."""
        return bool(np.all(np.isfinite(self.state)))
