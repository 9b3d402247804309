"""N vehicles of one design, stepped one fin cycle at a time in one compiled call, in parallel over vehicles.

``BatchPlant.step_cycle`` with N > 1 runs the SIMD kernel ``lanes.lane_cycles`` (``lanes.LANES`` vehicles per
vector block, blocks in parallel), equal to ``Plant`` to rounding (fused multiply-adds; the tests hold it to 1e-9
over a 15 s run and observe about 1e-14). With N = 1 it runs ``Plant``'s kernel on the calling thread
(bit-identical). Vehicles share the design (fins, kinematics library, cycle and ``n_sub``) but each has its own
packed parameters (drag scale, mass error, buoyancy offset, current), its own commands and its own state.

Threads: numba's default (one per core). ``BatchPlant`` starts the pool with workers that sleep between cycles
(``_compile.launch_parallel_threads``; call it first when using the kernels below directly), which keeps it fast
when a training loop competes for the cores. Set ``OMP_WAIT_POLICY=ACTIVE`` for spinning workers on an otherwise idle
machine, ``NUMBA_NUM_THREADS`` for fewer threads. GNU OpenMP is not fork-safe: start worker processes with
``spawn`` or ``forkserver`` once a parallel batch has run.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from fin_env._compile import jit, launch_parallel_threads
from fin_env.config import VehicleConfig
from fin_env.dynamics.fins import COMPOSITION_CODES, KinematicsLibrary
from fin_env.dynamics.kernel import command_and_integrate, mass_matrices_are_diagonal, phase_basis_table
from fin_env.dynamics.lanes import LANE_SHAPES, LANES, lane_cycles
from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT, P_CYCLE, STATE_DIM, PlantModifiers, pack_params
from fin_env.dynamics.rigid_body import euler_from_quaternion, quaternion_from_euler

__all__ = ["BatchPlant", "euler_angles", "place_vehicles"]


@jit
def place_vehicles(
    states: np.ndarray, rows: np.ndarray, position_ned_m: np.ndarray, euler_rad: np.ndarray, nu: np.ndarray
) -> None:
    """Write row j of the position (k, 3), ZYX Euler (k, 3) and ν (k, 6) arrays into ``states[rows[j]]``."""
    for j in range(rows.shape[0]):
        v = rows[j]
        q0, q1, q2, q3 = quaternion_from_euler(euler_rad[j, 0], euler_rad[j, 1], euler_rad[j, 2])
        states[v, I_QUAT], states[v, I_QUAT + 1], states[v, I_QUAT + 2], states[v, I_QUAT + 3] = q0, q1, q2, q3
        for i in range(3):
            states[v, I_POS + i] = position_ned_m[j, i]
        for i in range(6):
            states[v, I_NU + i] = nu[j, i]


@jit
def euler_angles(states: np.ndarray, out: np.ndarray) -> None:
    """ZYX Euler angles (φ, θ, ψ) of every vehicle's quaternion, states (N, 13) into ``out`` (N, 3)."""
    for v in range(states.shape[0]):
        out[v, 0], out[v, 1], out[v, 2] = euler_from_quaternion(
            states[v, I_QUAT], states[v, I_QUAT + 1], states[v, I_QUAT + 2], states[v, I_QUAT + 3]
        )


def _rows(value: np.ndarray | Sequence[float], k: int, width: int) -> np.ndarray:
    """``value`` as a fresh, writable C-contiguous (k, width) float64 array: one compiled signature of its callee.

    (``np.ascontiguousarray`` of a broadcast keeps it read-only when no copy is needed, and numba compiles read-only
    arrays as another type.)
    """
    return np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), (k, width)), dtype=np.float64, order="C")


class BatchPlant:
    """N vehicles of one design, stepped together one fin cycle at a time (the batched counterpart of ``Plant``).

    Args:
        vehicle: the validated vehicle design shared by every vehicle.
        n_vehicles: N.
        modifiers: physical changes applied when packing: one for all vehicles, or a sequence of N (None = none).

    Attributes:
        params: (N, P) packed parameters; assigning it (or ``set_modifiers``) refreshes what the fast path derives.
        tables: (N, n_fins, n_U, 2, n_coef) the last cycle's fin force tables.
        states: (N, 13) the vehicles' states ``[x, y, z, q0..q3, u, v, w, p, q, r]``.
        time_s: (N,) simulated time of each vehicle since its last reset.
        record_x, record_xdot: (N, n_sub, 13) state and derivative at the start of each substep of the last cycle
            of ``step_cycle``. A caller that runs ``lanes.lane_block`` with a lane record (the vector env's fused
            step) gets the record there instead, and these arrays keep what they held.
    """

    def __init__(
        self,
        vehicle: VehicleConfig,
        n_vehicles: int,
        modifiers: PlantModifiers | Sequence[PlantModifiers | None] | None = None,
    ) -> None:
        if n_vehicles < 1:
            raise ValueError(f"n_vehicles must be ≥ 1, got {n_vehicles}")
        if n_vehicles > 1:  # one vehicle runs on the calling thread
            launch_parallel_threads()
        self.vehicle = vehicle
        self.n_vehicles = n_vehicles
        self.fin_names = vehicle.fin_model.fin_names
        self.n_fins = len(self.fin_names)
        self.n_sub = vehicle.substeps_per_cycle
        self.cycle_s = vehicle.fin_model.cycle_s
        self.dt_s = self.cycle_s / self.n_sub
        self.library = KinematicsLibrary.from_config(vehicle.fin_model)
        self.composition = COMPOSITION_CODES[vehicle.fin_model.composition]
        self.tables = np.zeros((n_vehicles, self.n_fins, *self.library.tables.shape[1:]))
        shape = (self.n_fins, self.tables.shape[2], self.tables.shape[4])
        if n_vehicles > 1 and shape not in LANE_SHAPES:
            warnings.warn(
                f"BatchPlant: fin tables of {shape[0]} fins × {shape[1]} speed-grid points × {shape[2]} harmonic "
                f"coefficients are not among the SIMD kernel's shapes {LANE_SHAPES} (lanes.LANE_SHAPES): the "
                f"{n_vehicles} vehicles run as blocks of one lane (Plant's numbers, without the SIMD speed: several "
                "times slower)",
                RuntimeWarning,
                stacklevel=2,
            )
        self.basis = np.zeros((self.n_sub, 3, self.tables.shape[4]))
        self._packed: dict[PlantModifiers | None, tuple[np.ndarray, bool]] = {}
        self.params = np.stack([pack_params(vehicle, m) for m in self._per_vehicle(modifiers)])
        self.states = np.zeros((n_vehicles, STATE_DIM))
        self.record_x = np.zeros((n_vehicles, self.n_sub, STATE_DIM))
        self.record_xdot = np.zeros((n_vehicles, self.n_sub, STATE_DIM))
        self._last_lane_arguments: tuple[Any, ...] | None = None  # lane_arguments' last arrays and tuple
        self.time_s = np.zeros(n_vehicles)
        self.reset()

    def _per_vehicle(
        self, modifiers: PlantModifiers | Sequence[PlantModifiers | None] | None
    ) -> list[PlantModifiers | None]:
        if modifiers is None or isinstance(modifiers, PlantModifiers):
            return [modifiers] * self.n_vehicles
        per_vehicle = list(modifiers)
        if len(per_vehicle) != self.n_vehicles:
            raise ValueError(f"modifiers: expected {self.n_vehicles} entries (one per vehicle), got {len(per_vehicle)}")
        return per_vehicle

    @property
    def params(self) -> np.ndarray:
        """The (N, P) packed parameters, one row per vehicle (``packing.pack_params``)."""
        return self._params

    @params.setter
    def params(self, params: np.ndarray) -> None:
        params = np.array(params, dtype=np.float64, order="C")  # a copy: set_modifiers writes rows in place
        if params.ndim != 2 or params.shape[0] != self.n_vehicles:
            raise ValueError(f"params: expected shape ({self.n_vehicles}, P), got {params.shape}")
        if np.any(params[:, P_CYCLE] != self.cycle_s):
            raise ValueError(f"params: every vehicle's cycle must be the design's {self.cycle_s} s")
        self._params = params
        self._diagonal = np.array([mass_matrices_are_diagonal(row) for row in params], dtype=np.bool_)
        self._update_block_diagonal()
        phase_basis_table(self.cycle_s, self.n_sub, self.basis)

    def set_modifiers(
        self,
        modifiers: PlantModifiers | Sequence[PlantModifiers | None] | None,
        indices: Sequence[int] | np.ndarray | None = None,
    ) -> None:
        """Repack the physical parameters of the vehicles ``indices`` (default all) for their next episode.

        Args:
            modifiers: one for all the selected vehicles, or one per selected vehicle.
            indices: which vehicles; default every vehicle.
        """
        chosen = np.arange(self.n_vehicles) if indices is None else np.asarray(indices, dtype=np.intp).reshape(-1)
        if modifiers is None or isinstance(modifiers, PlantModifiers):
            row, diagonal = self._packed_row(modifiers)
            self._params[chosen] = row
            self._diagonal[chosen] = diagonal
        else:
            per_vehicle = list(modifiers)
            if len(per_vehicle) != len(chosen):
                raise ValueError(f"modifiers: expected {len(chosen)} entries (one per index), got {len(per_vehicle)}")
            for i, m in zip(chosen.tolist(), per_vehicle, strict=True):
                self._params[i], self._diagonal[i] = self._packed_row(m)
        self._update_block_diagonal()

    def _packed_row(self, modifiers: PlantModifiers | None) -> tuple[np.ndarray, bool]:
        """The packed parameter row of a modifiers value and whether its mass matrices are diagonal (cached)."""
        if modifiers not in self._packed:  # a vector env's resets repeat a few modifiers (nominal, above all)
            row = pack_params(self.vehicle, modifiers)
            self._packed[modifiers] = (row, bool(mass_matrices_are_diagonal(row)))
        return self._packed[modifiers]

    def _update_block_diagonal(self) -> None:
        n_blocks = -(-self.n_vehicles // LANES)
        padded = np.ones(n_blocks * LANES, dtype=np.bool_)
        padded[: self.n_vehicles] = self._diagonal
        self._block_diagonal = np.asarray(padded.reshape(n_blocks, LANES).all(axis=1), dtype=np.bool_)

    def reset(
        self,
        position_ned_m: np.ndarray | Sequence[float] = (0.0, 0.0, 0.0),
        euler_rad: np.ndarray | Sequence[float] = (0.0, 0.0, 0.0),
        nu: np.ndarray | Sequence[float] = (0.0,) * 6,
        indices: Sequence[int] | np.ndarray | None = None,
    ) -> None:
        """Place the vehicles ``indices`` (default all): NED position, ZYX Euler attitude (φ, θ, ψ) and ν.

        Each argument is one value for every selected vehicle, shape (3,) / (3,) / (6,), or one row per selected
        vehicle, shape (k, 3) / (k, 3) / (k, 6).
        """
        rows = np.arange(self.n_vehicles) if indices is None else np.asarray(indices, dtype=np.intp).reshape(-1)
        if rows.size and (rows.min() < 0 or rows.max() >= self.n_vehicles):
            raise ValueError(f"indices: every index must be in [0, {self.n_vehicles - 1}], got {rows.tolist()}")
        k = rows.shape[0]
        place_vehicles(self.states, rows, _rows(position_ned_m, k, 3), _rows(euler_rad, k, 3), _rows(nu, k, 6))
        self.time_s[rows] = 0.0

    def step_cycle(
        self,
        thrust_membership: np.ndarray,
        lift_membership: np.ndarray,
        bias_rad: np.ndarray,
        efficiency: np.ndarray,
    ) -> None:
        """Latch one cycle's command of every vehicle and integrate the cycle (all arguments (N, n_fins)).

        ``states``, ``tables``, ``record_x`` and ``record_xdot`` hold the results when this returns (the SIMD kernel
        keeps its vector layout only inside the call). N = 1 runs ``Plant``'s kernel; N > 1 ``lanes.lane_cycles``.

        Args:
            thrust_membership: signed per-fin thrust membership in [−1, 1] (negative = reverse set).
            lift_membership: signed per-fin lift membership in [−1, 1] (negative = down-lift set).
            bias_rad: per-fin rotation bias β (rad).
            efficiency: per-fin thrust efficiency η ≥ 0 multiplying all of that fin's forces.
        """
        thrust, lift, bias, eta = self._commands(thrust_membership, lift_membership, bias_rad, efficiency)
        if self.n_vehicles == 1:  # Plant's call (a block of one lane), without launching threads
            command_and_integrate(
                self.library.tables,
                thrust[0],
                lift[0],
                bias[0],
                eta[0],
                self.composition,
                self.tables[0],
                self.states[0],
                self._params[0],
                self.library.speed_grid,
                self.basis,
                bool(self._diagonal[0]),
                self.record_x[0],
                self.record_xdot[0],
            )
        else:  # the SIMD kernel: LANES vehicles per vector block, blocks in parallel
            lane_cycles(self._lane_arguments(thrust, lift, bias, eta))
        self.advance_clock()

    def lane_arguments(
        self,
        thrust_membership: np.ndarray,
        lift_membership: np.ndarray,
        bias_rad: np.ndarray,
        efficiency: np.ndarray,
    ) -> tuple[Any, ...]:
        """The ``plant`` tuple of ``lanes.lane_cycles`` and ``lanes.lane_block`` for this command.

        The command is validated as ``step_cycle`` validates it, except that the arrays of the previous call, passed
        again (a vector env's own buffers, filled in place every step), are not checked again: the previous tuple is
        returned, unless one of the plant's arrays was replaced since (``set_modifiers``, ``params``). For a caller
        that runs ``lane_block`` inside its own parallel loop over ``lanes.n_lane_blocks(N)`` blocks (more
        per-vehicle work while the record is in cache); it calls ``advance_clock`` afterwards, as ``step_cycle`` does.
        """
        last = self._last_lane_arguments
        if not (
            last is not None
            and last[0] is thrust_membership
            and last[1] is lift_membership
            and last[2] is bias_rad
            and last[3] is efficiency
            and last[4][6] is self.tables
            and last[4][7] is self.states
            and last[4][8] is self._params
            and last[4][11] is self._block_diagonal
            and last[4][12] is self.record_x
            and last[4][13] is self.record_xdot
        ):
            plant = self._lane_arguments(*self._commands(thrust_membership, lift_membership, bias_rad, efficiency))
            last = (thrust_membership, lift_membership, bias_rad, efficiency, plant)
            self._last_lane_arguments = last
        return last[4]

    def advance_clock(self) -> None:
        """Count one fin cycle on every vehicle's clock (``time_s``)."""
        self.time_s += self.cycle_s

    def _lane_arguments(
        self, thrust: np.ndarray, lift: np.ndarray, bias: np.ndarray, eta: np.ndarray
    ) -> tuple[Any, ...]:
        return (
            self.library.tables,
            thrust,
            lift,
            bias,
            eta,
            self.composition,
            self.tables,
            self.states,
            self._params,
            self.library.speed_grid,
            self.basis,
            self._block_diagonal,
            self.record_x,
            self.record_xdot,
            self.n_fins,
            self.tables.shape[2],
            self.tables.shape[4],
        )

    def _commands(
        self, thrust: np.ndarray, lift: np.ndarray, bias: np.ndarray, efficiency: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return (
            self._command("thrust_membership", thrust),
            self._command("lift_membership", lift),
            self._command("bias_rad", bias),
            self._command("efficiency", efficiency),
        )

    def _command(self, name: str, values: np.ndarray) -> np.ndarray:
        if type(values) is np.ndarray and values.dtype == np.float64 and values.flags.c_contiguous:
            array = values  # already the kernel's layout (the vector env's own buffers): no copy
        else:
            array = np.ascontiguousarray(values, dtype=np.float64)
        if array.shape != (self.n_vehicles, self.n_fins):
            raise ValueError(f"{name}: expected shape ({self.n_vehicles}, {self.n_fins}), got {array.shape}")
        return array

    @property
    def positions_ned_m(self) -> np.ndarray:
        """(N, 3) NED positions of the CGs (m)."""
        return self.states[:, I_POS : I_POS + 3].copy()

    @property
    def nu(self) -> np.ndarray:
        """(N, 6) body velocities ν = [u, v, w, p, q, r]."""
        return self.states[:, I_NU : I_NU + 6].copy()

    @property
    def euler_rad(self) -> np.ndarray:
        """(N, 3) ZYX Euler angles (φ, θ, ψ) (rad)."""
        out = np.empty((self.n_vehicles, 3))
        euler_angles(self.states, out)
        return out

    def is_finite(self) -> np.ndarray:
        """(N,) False for each vehicle whose state has blown up."""
        return np.all(np.isfinite(self.states), axis=1)
