"""The fast and batched plant paths against a textbook RK4 loop, and the batch against single plants.

Oracles: ``rk4_textbook`` (the classic RK4 written out here, in NumPy, over the plant's derivative at any time,
``state_derivative``; the derivative itself is held to solve_ivp, conservation laws and hydrostatics in
``test_plant_physics.py``),
N independent ``Plant`` objects, and kinetic-energy conservation in an ideal fluid for the non-diagonal mass-matrix
path. Every comparison of the one-vehicle paths (blocks of one lane) is held to 1e-12 (they run the same compiled
arithmetic; the textbook loop rounds its RK4 sums its own way). The SIMD path of ``BatchPlant.step_cycle``
(``lanes.lane_cycles``, N > 1) may place its fused multiply-adds differently, so it is held to ``SIMD_TOL`` = 1e-9
against ``Plant`` over 15 s runs (observed about 1e-14).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from fin_env.config import VehicleConfig, load_vehicle
from fin_env.dynamics.batch import BatchPlant
from fin_env.dynamics.fins import build_command_table, harmonic_basis
from fin_env.dynamics.integrate import integrate_cycle, state_derivative
from fin_env.dynamics.kernel import mass_matrices_are_diagonal, phase_basis_table
from fin_env.dynamics.lanes import (
    LANE_SHAPES,
    LANES,
    NARROW_LANES,
    lane_block,
    lane_record_rows,
    n_lane_blocks,
    new_lane_record,
)
from fin_env.dynamics.packing import (
    I_NU,
    I_QUAT,
    P_CURRENT,
    P_CYCLE,
    P_MA,
    P_MINV,
    P_MRB,
    P_RB,
    P_RG,
    STATE_DIM,
    PlantModifiers,
    pack_params,
    rigid_body_mass,
)
from fin_env.dynamics.plant import Plant
from fin_env.dynamics.rigid_body import quaternion_from_euler
from fin_env.sensing.sensor_rows import N_PARAMS, P_GRAVITY
from fin_env.sensing.sensor_truth import N_TRUTH, T_Z, lane_substep_truth, substep_truth

TOL = 1e-12
SIMD_TOL = 1e-9
MODIFIERS = PlantModifiers(drag_scale=1.4, mass_scale=1.1, buoyancy_offset_n=0.02, current_ned_mps=(0.05, -0.03, 0.01))


def random_commands(rng: np.random.Generator, shape: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    """Thrust, lift (signed memberships), bias (rad) and efficiency, including saturated memberships."""
    thrust = rng.uniform(-1.2, 1.2, shape)
    lift = rng.uniform(-1.2, 1.2, shape)
    return thrust, lift, rng.uniform(-0.5, 0.5, shape), rng.uniform(0.3, 1.0, shape)


def start_state(euler: tuple[float, float, float], nu: tuple[float, ...]) -> np.ndarray:
    x = np.zeros(STATE_DIM)
    x[I_QUAT : I_QUAT + 4] = quaternion_from_euler(*euler)
    x[I_NU:] = nu
    return x


# surging past the top of the speed grid, backing past its bottom, and tumbling
STARTS = [
    start_state((0.1, -0.2, 0.3), (0.8, 0.05, -0.02, 0.3, -0.2, 0.4)),
    start_state((-0.4, 0.6, -1.0), (-0.7, -0.1, 0.05, -0.5, 0.3, -0.6)),
    start_state((1.2, -1.4, 2.5), (0.2, 0.0, 0.1, 2.0, -1.5, 1.0)),
]


def csv_vehicle(tmp_path: Path) -> VehicleConfig:
    """Two-fin vehicle whose max-thrust set is a 4-harmonic CSV table on five speeds (n_coef 9, finer grid)."""
    rows = ["inflow_speed_mps,phase,fx_n,fz_n"]
    for speed in (-0.6, -0.2, 0.0, 0.25, 0.6):
        for tau in np.arange(32) / 32:
            fx = 0.07 * max(0.0, 1 - speed / 0.6) * (1 - np.cos(4 * np.pi * tau)) + 0.004 * np.sin(8 * np.pi * tau)
            fz = -0.12 * np.sin(2 * np.pi * tau) + 0.01 * np.cos(6 * np.pi * tau)
            rows.append(f"{speed},{tau},{fx:.12f},{fz:.12f}")
    (tmp_path / "thrust.csv").write_text("\n".join(rows) + "\n")
    spec = {
        "base": "two_fin",
        "name": "csv_fin",
        "fin_model": {
            "composition": "normalize",
            "kinematics_sets": {"max_thrust": {"path": "thrust.csv", "n_harmonics": 4}},
        },
    }
    (tmp_path / "csv_fin.yaml").write_text(yaml.safe_dump(spec))
    return load_vehicle(tmp_path / "csv_fin.yaml")


def cg_offset_params(plant: Plant, r_g: tuple[float, float, float], cross_added_mass: float) -> np.ndarray:
    """The plant's parameters with the CG moved to ``r_g`` and a coupled added mass: every mass matrix is dense."""
    params = plant.params.copy()
    vehicle = plant.vehicle
    m_rb = rigid_body_mass(vehicle.hull.mass_kg, np.asarray(vehicle.hull.inertia_kg_m2), np.asarray(r_g))
    m_a = params[P_MA : P_MA + 36].reshape(6, 6).copy()
    m_a[1, 5] = m_a[5, 1] = cross_added_mass  # sway-yaw coupling keeps M_A symmetric
    params[P_MRB : P_MRB + 36] = m_rb.ravel()
    params[P_MA : P_MA + 36] = m_a.ravel()
    params[P_MINV : P_MINV + 36] = np.linalg.inv(m_rb + m_a).ravel()
    params[P_RG : P_RG + 3] = r_g
    return params


def rk4_textbook(
    x: np.ndarray,
    params: np.ndarray,
    table: np.ndarray,
    grid: np.ndarray,
    n_sub: int,
    record_x: np.ndarray,
    record_xdot: np.ndarray,
) -> None:
    """One fin cycle of classic RK4 over ``state_derivative``, the quaternion renormalised after each substep."""
    dt = params[P_CYCLE] / n_sub
    scratch = np.empty(table.shape[3])
    k = np.empty((4, STATE_DIM))

    def f(state: np.ndarray, t: float, out: np.ndarray) -> np.ndarray:
        state_derivative(np.ascontiguousarray(state), t, params, table, grid, scratch, out)
        return out

    for s in range(n_sub):
        t = s * dt
        record_x[s] = x
        record_xdot[s] = f(x, t, k[0])
        f(x + 0.5 * dt * k[0], t + 0.5 * dt, k[1])
        f(x + 0.5 * dt * k[1], t + 0.5 * dt, k[2])
        f(x + dt * k[2], t + dt, k[3])
        x += dt / 6.0 * (k[0] + 2.0 * k[1] + 2.0 * k[2] + k[3])
        x[I_QUAT : I_QUAT + 4] /= np.sqrt(np.sum(x[I_QUAT : I_QUAT + 4] ** 2))


def assert_fast_matches_reference(plant: Plant, x0: np.ndarray, rng: np.random.Generator, n_cycles: int) -> None:
    """Fast ``integrate_cycle`` and ``Plant.step_cycle`` against the textbook RK4 loop, cycle by cycle."""
    n_fins, n_sub = plant.n_fins, plant.n_sub
    x_ref, x_fast = x0.copy(), x0.copy()
    plant.state[:] = x0
    rec = [np.zeros((n_sub, STATE_DIM)) for _ in range(4)]
    table = np.zeros_like(plant.table)
    for _ in range(n_cycles):
        command = random_commands(rng, (n_fins,))
        build_command_table(plant.library.tables, *command, plant.composition, table)
        rk4_textbook(x_ref, plant.params, table, plant.library.speed_grid, n_sub, rec[0], rec[1])
        integrate_cycle(x_fast, plant.params, table, plant.library.speed_grid, n_sub, rec[2], rec[3])
        plant.step_cycle(*command)
        for got_x, got_rx, got_rd in ((x_fast, rec[2], rec[3]), (plant.state, plant.record_x, plant.record_xdot)):
            assert np.max(np.abs(got_x - x_ref)) <= TOL
            assert np.max(np.abs(got_rx - rec[0])) <= TOL
            assert np.max(np.abs(got_rd - rec[1])) <= TOL
        assert np.array_equal(plant.table, table)
    assert np.all(np.isfinite(x_ref)) and np.ptp(rec[1][:, I_NU]) > 0.0


@pytest.mark.parametrize("vehicle_name", ["two_fin", "four_fin"])
@pytest.mark.parametrize("modifiers", [None, MODIFIERS], ids=["nominal", "modified"])
def test_fast_cycle_matches_the_reference_loop(
    vehicle_name: str, modifiers: PlantModifiers | None, rng: np.random.Generator
) -> None:
    plant = Plant(load_vehicle(vehicle_name), modifiers)
    assert mass_matrices_are_diagonal(plant.params)
    for x0 in STARTS:
        assert_fast_matches_reference(plant, x0, rng, n_cycles=6)


def test_fast_cycle_matches_the_reference_with_a_csv_set_and_normalising_composition(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    plant = Plant(csv_vehicle(tmp_path))
    assert plant.table.shape[3] == 9 and plant.library.speed_grid.size == 5
    for x0 in STARTS:
        assert_fast_matches_reference(plant, x0, rng, n_cycles=4)


def test_dense_mass_matrix_path_matches_the_reference(two_fin: VehicleConfig, rng: np.random.Generator) -> None:
    plant = Plant(two_fin, MODIFIERS)
    plant.params = cg_offset_params(plant, (0.01, -0.004, 0.006), cross_added_mass=-0.002)
    assert not mass_matrices_are_diagonal(plant.params)
    assert not plant._diagonal  # assigning params refreshed the fast path's flag
    for x0 in STARTS:
        assert_fast_matches_reference(plant, x0, rng, n_cycles=4)


def test_dense_path_conserves_kinetic_energy_in_an_ideal_fluid() -> None:
    """With the CG off the origin M_RB is dense; C_RB(ν) and the full C_A stay workless, so ½νᵀMν is conserved."""
    no_damping = {k: 0.0 for k in "X_u Y_v Z_w K_p M_q N_r X_uu Y_vv Z_ww K_pp M_qq N_rr".split()}
    vehicle = load_vehicle(
        "two_fin",
        damping=no_damping,
        tails={"vertical": {"area_m2": 0.0}, "horizontal": {"area_m2": 0.0}},
        munk_scale=1.0,
    )
    plant = Plant(vehicle)
    r_g = (0.012, -0.005, 0.008)
    params = cg_offset_params(plant, r_g, cross_added_mass=-0.003)
    params[P_RB : P_RB + 3] = r_g  # weight and buoyancy (equal) act at one point: no restoring moment
    plant.params = params
    x = start_state((0.2, -0.3, 1.0), (0.2, -0.05, 0.04, 0.3, -0.2, 0.25))
    table = np.zeros_like(plant.table)  # fins idle
    m = params[P_MRB : P_MRB + 36].reshape(6, 6) + params[P_MA : P_MA + 36].reshape(6, 6)
    rec_x, rec_d = np.zeros((plant.n_sub, STATE_DIM)), np.zeros((plant.n_sub, STATE_DIM))
    energies = []
    for _ in range(25):  # 10 s
        integrate_cycle(x, params, table, plant.library.speed_grid, plant.n_sub, rec_x, rec_d)
        energies += [0.5 * nu @ m @ nu for nu in rec_x[:, I_NU:]]
    assert np.ptp(energies) / energies[0] < 1e-6
    assert np.ptp(rec_x[:, I_NU + 3]) > 0.01  # it tumbled


def test_phase_basis_table_is_the_basis_at_the_reference_stage_times(four_fin: VehicleConfig) -> None:
    plant = Plant(four_fin)
    cycle, n_sub = plant.params[P_CYCLE], plant.n_sub
    table = np.empty((n_sub, 3, 5))
    phase_basis_table(cycle, n_sub, table)
    dt = cycle / n_sub
    expected = np.empty(5)
    for s in range(n_sub):
        t = s * dt
        for stage, time_in_cycle in enumerate((t, t + 0.5 * dt, t + dt)):
            harmonic_basis(time_in_cycle / cycle, expected)
            assert np.array_equal(table[s, stage], expected)
    assert table[n_sub - 1, 2, 1] == pytest.approx(1.0, abs=1e-12)  # the cycle closes at phase 1


def per_vehicle_setup(vehicle: VehicleConfig, n: int) -> tuple[list[PlantModifiers], np.ndarray]:
    modifiers = [
        PlantModifiers(drag_scale=1.0 + 0.2 * i, mass_scale=1.0 + 0.03 * i, current_ned_mps=(0.02 * i, -0.01, 0.0))
        for i in range(n)
    ]
    return modifiers, np.stack([STARTS[i % len(STARTS)] for i in range(n)])


@pytest.mark.parametrize(("vehicle_name", "n"), [("two_fin", 5), ("four_fin", 3), ("two_fin", 1)])
def test_batch_plant_reproduces_independent_plants(vehicle_name: str, n: int, rng: np.random.Generator) -> None:
    vehicle = load_vehicle(vehicle_name)
    modifiers, starts = per_vehicle_setup(vehicle, n)
    batch = BatchPlant(vehicle, n, modifiers)
    singles = [Plant(vehicle, m) for m in modifiers]
    batch.states[:] = starts
    for plant, x0 in zip(singles, starts):
        plant.state[:] = x0
    for _ in range(6):
        commands = random_commands(rng, (n, batch.n_fins))
        batch.step_cycle(*commands)
        for i, plant in enumerate(singles):
            plant.step_cycle(*(c[i] for c in commands))
            assert np.max(np.abs(batch.states[i] - plant.state)) <= TOL
            assert np.max(np.abs(batch.record_x[i] - plant.record_x)) <= TOL
            assert np.max(np.abs(batch.record_xdot[i] - plant.record_xdot)) <= TOL
            assert np.array_equal(batch.tables[i], plant.table)
    assert np.allclose(batch.time_s, singles[0].time_s)
    assert np.allclose(batch.euler_rad, [p.euler_rad for p in singles], atol=TOL)
    assert batch.is_finite().all()
    if n > 1:  # the vehicles really differ
        assert np.ptp(batch.states[:, I_NU]) > 0.1


def test_batch_reset_and_modifiers_touch_only_the_chosen_vehicles(two_fin: VehicleConfig) -> None:
    batch = BatchPlant(two_fin, 4)
    ones = np.ones((4, 2))
    batch.step_cycle(ones, 0.3 * ones, 0 * ones, ones)
    before = batch.states.copy()
    batch.reset(position_ned_m=[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], euler_rad=(0.0, 0.1, 0.0), indices=[1, 3])
    assert np.array_equal(batch.states[[0, 2]], before[[0, 2]])
    assert np.array_equal(batch.positions_ned_m[[1, 3]], [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    assert np.allclose(batch.euler_rad[[1, 3]], [[0.0, 0.1, 0.0]] * 2, atol=1e-12)
    assert np.array_equal(batch.nu[[1, 3]], np.zeros((2, 6)))
    assert list(batch.time_s) == [two_fin.fin_model.cycle_s, 0.0, two_fin.fin_model.cycle_s, 0.0]
    heavy = PlantModifiers(drag_scale=1.85)
    batch.set_modifiers(heavy, indices=[2])
    assert np.array_equal(batch.params[2], pack_params(two_fin, heavy))
    assert np.array_equal(batch.params[[0, 1, 3]], np.tile(pack_params(two_fin), (3, 1)))
    # vehicle 2 now steps like a single plant with the extra drag
    single = Plant(two_fin, heavy)
    single.state[:] = batch.states[2]
    batch.step_cycle(ones, 0 * ones, 0 * ones, ones)
    single.step_cycle(np.ones(2), np.zeros(2), np.zeros(2), np.ones(2))
    assert np.max(np.abs(batch.states[2] - single.state)) <= TOL


def test_batch_rejects_wrong_shapes_and_mixed_cycles(two_fin: VehicleConfig) -> None:
    batch = BatchPlant(two_fin, 3)
    good = np.ones((3, 2))
    with pytest.raises(ValueError, match=r"lift_membership: expected shape \(3, 2\), got \(2, 3\)"):
        batch.step_cycle(good, np.ones((2, 3)), good, good)
    with pytest.raises(ValueError, match="modifiers: expected 3 entries"):
        BatchPlant(two_fin, 3, [None, None])
    with pytest.raises(ValueError, match="n_vehicles must be"):
        BatchPlant(two_fin, 0)
    with pytest.raises(ValueError, match=r"indices: every index must be in \[0, 2\], got \[1, 3\]"):
        batch.reset(indices=[1, 3])
    params = batch.params.copy()
    params[1, P_CYCLE] *= 1.5
    with pytest.raises(ValueError, match="cycle"):
        batch.params = params


def test_python_reference_batch_matches_the_compiled_batch(two_fin: VehicleConfig) -> None:
    """Under FIN_ENV_JIT=0 the same batch code runs as plain Python (prange is range) and gives the same numbers."""
    script = (
        "import json, numpy as np; from fin_env.config import load_vehicle;"
        "from fin_env.dynamics.batch import BatchPlant; from fin_env.dynamics.packing import PlantModifiers;"
        "b = BatchPlant(load_vehicle('two_fin'), 2, [None, PlantModifiers(current_ned_mps=(0.05, 0.02, 0.0))]);"
        "b.reset(nu=[[0.3, 0, 0, 0, 0, 0.2], [-0.1, 0.05, 0, 0.4, 0, 0]]);"
        "c = np.array([[1.0, 0.4], [-0.5, 0.9]]);"
        "[b.step_cycle(c, c[::-1], 0.1 * c, np.abs(c)) for _ in range(3)];"
        "print(json.dumps(b.states.tolist()))"
    )
    env = {**os.environ, "FIN_ENV_JIT": "0"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    reference = np.array(json.loads(out.stdout))
    batch = BatchPlant(two_fin, 2, [None, PlantModifiers(current_ned_mps=(0.05, 0.02, 0.0))])
    batch.reset(nu=[[0.3, 0, 0, 0, 0, 0.2], [-0.1, 0.05, 0, 0.4, 0, 0]])
    c = np.array([[1.0, 0.4], [-0.5, 0.9]])
    for _ in range(3):
        batch.step_cycle(c, c[::-1], 0.1 * c, np.abs(c))
    assert np.max(np.abs(batch.states - reference)) <= 1e-12
    assert np.linalg.norm(batch.states[:, :3], axis=1).min() > 0.05


def test_batch_plant_leaves_the_openmp_environment_as_it_found_it(
    two_fin: VehicleConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The passive wait policy is set only around the thread-pool launch (later OpenMP runtimes see the user's)."""
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    BatchPlant(two_fin, 2)
    assert "OMP_WAIT_POLICY" not in os.environ
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    BatchPlant(two_fin, 2)
    assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"


def assert_batch_tracks_plants(
    batch: BatchPlant, singles: list[Plant], rng: np.random.Generator, seconds: float = 15.0
) -> float:
    """Step the batch and the single plants with the same per-vehicle random commands; return the worst deviation.

    Deviations are relative to max(1, |value|) per entry, over states, records and tables, every cycle.
    """
    n = batch.n_vehicles
    worst = 0.0
    for _ in range(int(np.ceil(seconds / batch.cycle_s))):
        commands = random_commands(rng, (n, batch.n_fins))
        batch.step_cycle(*commands)
        for i, plant in enumerate(singles):
            plant.step_cycle(*(c[i] for c in commands))
            for got, want in (
                (batch.states[i], plant.state),
                (batch.record_x[i], plant.record_x),
                (batch.record_xdot[i], plant.record_xdot),
            ):
                worst = max(worst, float(np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want)))))
            assert np.array_equal(batch.tables[i], plant.table)
    assert np.all(np.isfinite(batch.states))
    assert np.allclose(batch.time_s, singles[0].time_s)
    return worst


def varied_modifiers(n: int) -> list[PlantModifiers]:
    """Per-vehicle drag scale, mass error, buoyancy offset and water current (every vehicle different)."""
    return [
        PlantModifiers(
            drag_scale=1.0 + 0.9 * (i % 5) / 4,
            mass_scale=0.9 + 0.2 * ((3 * i) % 7) / 6,
            buoyancy_offset_n=0.03 * ((i % 4) - 1.5),
            current_ned_mps=(0.0, 0.0, 0.0) if i % 3 == 0 else (0.05 * np.cos(i), 0.05 * np.sin(i), 0.01 * (i % 2)),
        )
        for i in range(n)
    ]


@pytest.mark.parametrize("vehicle_name", ["two_fin", "four_fin"])
@pytest.mark.parametrize("n", [1, 7, 64])
def test_simd_batch_matches_single_plants_over_15_s(vehicle_name: str, n: int, rng: np.random.Generator) -> None:
    """Vehicle v of the (SIMD for N > 1) batch equals a Plant with its parameters and commands, 15 s, to 1e-9."""
    vehicle = load_vehicle(vehicle_name)
    modifiers = varied_modifiers(n)
    batch = BatchPlant(vehicle, n, modifiers)
    assert (batch.n_fins, *batch.tables.shape[2:3], batch.tables.shape[4]) in LANE_SHAPES
    singles = [Plant(vehicle, m) for m in modifiers]
    starts = rng.uniform(-1.0, 1.0, (n, 3)), rng.uniform(-0.4, 0.4, (n, 6))
    batch.reset(euler_rad=starts[0], nu=starts[1])
    for i, plant in enumerate(singles):
        plant.reset(euler_rad=tuple(starts[0][i]), nu=tuple(starts[1][i]))
    assert np.max(np.abs(batch.states - np.stack([p.state for p in singles]))) <= 1e-15
    worst = assert_batch_tracks_plants(batch, singles, rng)
    assert worst <= SIMD_TOL
    if n > 1:  # the vehicles really differ
        assert np.ptp(batch.states[:, I_NU]) > 0.05 and np.ptp(batch.states[:, 0]) > 0.1


def test_simd_batch_with_a_dense_vehicle_in_a_block(two_fin: VehicleConfig, rng: np.random.Generator) -> None:
    """One vehicle with dense mass matrices sends its lane block down the dense products; all still match."""
    n = LANES + 3
    modifiers = varied_modifiers(n)
    batch = BatchPlant(two_fin, n, modifiers)
    singles = [Plant(two_fin, m) for m in modifiers]
    dense = cg_offset_params(singles[2], (0.01, -0.004, 0.006), cross_added_mass=-0.002)
    params = batch.params.copy()
    params[2] = dense
    batch.params = params
    singles[2].params = dense
    assert not batch._block_diagonal[0] and batch._block_diagonal[1]
    for i, plant in enumerate(singles):
        batch.states[i] = plant.state[:] = STARTS[i % len(STARTS)]
    assert assert_batch_tracks_plants(batch, singles, rng, seconds=6.0) <= SIMD_TOL


@pytest.mark.parametrize("vehicle_name", ["two_fin", "four_fin"])
def test_simd_blocks_in_still_water_and_narrow_blocks_match_plants(vehicle_name: str, rng: np.random.Generator) -> None:
    """Blocks whose vehicles are all in still water skip the current's rotation; a block of ≤ NARROW_LANES vehicles
    runs the narrow kernel (here with a dense vehicle in it): both still match Plant over 6 s."""
    vehicle = load_vehicle(vehicle_name)
    n = LANES + NARROW_LANES - 2  # one wide block, one narrow block of 6
    modifiers = [replace(m, current_ned_mps=(0.0, 0.0, 0.0)) for m in varied_modifiers(n)]
    batch = BatchPlant(vehicle, n, modifiers)
    singles = [Plant(vehicle, m) for m in modifiers]
    dense = cg_offset_params(singles[LANES + 1], (0.01, -0.004, 0.006), cross_added_mass=-0.002)
    params = batch.params.copy()
    params[LANES + 1] = dense
    batch.params = params
    singles[LANES + 1].params = dense
    assert batch._block_diagonal[0] and not batch._block_diagonal[1]
    assert not np.any(batch.params[:, P_CURRENT : P_CURRENT + 3])
    for i, plant in enumerate(singles):
        batch.states[i] = plant.state[:] = STARTS[i % len(STARTS)]
    assert assert_batch_tracks_plants(batch, singles, rng, seconds=6.0) <= SIMD_TOL


def test_simd_batch_with_the_tails_off_the_centreline_matches_plants(rng: np.random.Generator) -> None:
    """Every lever arm of the tails' velocities (zero for the shipped tails, on the centreline) in the lanes too."""
    tails = {"vertical": {"position_m": [-0.19, 0.0, -0.03]}, "horizontal": {"position_m": [-0.17, 0.02, 0.0]}}
    vehicle = load_vehicle("two_fin", tails=tails)
    n = LANES + 3
    modifiers = varied_modifiers(n)
    batch = BatchPlant(vehicle, n, modifiers)
    singles = [Plant(vehicle, m) for m in modifiers]
    for i, plant in enumerate(singles):
        batch.states[i] = plant.state[:] = STARTS[i % len(STARTS)]
    assert assert_batch_tracks_plants(batch, singles, rng, seconds=6.0) <= SIMD_TOL


def test_batch_of_a_design_outside_the_lane_shapes_runs_blocks_of_one_lane(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    """A CSV set with 4 harmonics on five speeds is not a lane shape: the batch runs Plant's block of one lane."""
    vehicle = csv_vehicle(tmp_path)
    modifiers = varied_modifiers(5)
    with pytest.warns(
        RuntimeWarning,
        match="2 fins × 5 speed-grid points × 9 harmonic coefficients are not among the SIMD kernel's shapes",
    ) as caught:
        batch = BatchPlant(vehicle, 5, modifiers)
    assert len(caught) == 1  # one warning per batch, not one per cycle
    assert (batch.n_fins, batch.tables.shape[2], batch.tables.shape[4]) not in LANE_SHAPES
    singles = [Plant(vehicle, m) for m in modifiers]
    for i, plant in enumerate(singles):
        batch.states[i] = plant.state[:] = STARTS[i % len(STARTS)]
    assert assert_batch_tracks_plants(batch, singles, rng, seconds=4.0) == 0.0


@pytest.mark.parametrize("design", ["two_fin", "four_fin", "csv"])
def test_lane_record_is_the_plant_record_in_the_lane_layout_bit_for_bit(
    design: str, tmp_path: Path, rng: np.random.Generator
) -> None:
    """``lane_block`` with a lane record (the vector env's fused kernel) moves the vehicles exactly as with the
    plant's record, and ``lane_record_rows`` reads back exactly the plant's record: a wide and a narrow block of a
    lane shape, and the blocks of one lane of a design outside the lane shapes. ``lane_substep_truth`` of the block then
    equals the sensors' ``substep_truth`` of each vehicle's record, bit for bit."""
    vehicle = csv_vehicle(tmp_path) if design == "csv" else load_vehicle(design)
    n = LANES + NARROW_LANES - 3 if design != "csv" else 5
    modifiers = varied_modifiers(n)
    with warnings.catch_warnings():  # the csv design's batches warn that they run blocks of one lane
        warnings.simplefilter("ignore" if design == "csv" else "error", RuntimeWarning)
        per_vehicle, in_lanes = BatchPlant(vehicle, n, modifiers), BatchPlant(vehicle, n, modifiers)
    for i in range(n):
        per_vehicle.states[i] = in_lanes.states[i] = STARTS[i % len(STARTS)]
    sensor_params = np.zeros((n, N_PARAMS))
    sensor_params[:, P_GRAVITY] = rng.uniform(9.7, 9.9, n)  # a different g per vehicle
    truth_ref = np.empty((per_vehicle.n_sub, N_TRUTH))
    for _ in range(3):
        command = random_commands(rng, (n, per_vehicle.n_fins))
        per_vehicle.step_cycle(*command)
        plant = in_lanes.lane_arguments(*(np.ascontiguousarray(c) for c in command))
        before_x, before_xdot = in_lanes.record_x.copy(), in_lanes.record_xdot.copy()
        for b in range(n_lane_blocks(n)):
            lane_record = new_lane_record(plant)
            v0, n_valid = lane_block(b, plant, lane_record)
            record_x, record_xdot = lane_record_rows(lane_record)
            assert record_x.shape == (LANES, per_vehicle.n_sub, STATE_DIM)
            assert np.array_equal(record_x[:n_valid], per_vehicle.record_x[v0 : v0 + n_valid])
            assert np.array_equal(record_xdot[:n_valid], per_vehicle.record_xdot[v0 : v0 + n_valid])
            truth = np.full((LANES, per_vehicle.n_sub, N_TRUTH), np.nan)
            lane_substep_truth(lane_record, v0, n_valid, sensor_params, truth)
            for ln in range(n_valid):
                v = v0 + ln
                substep_truth(
                    per_vehicle.record_x[v], per_vehicle.record_xdot[v], sensor_params[v, P_GRAVITY], truth_ref
                )
                assert np.array_equal(truth[ln, :, : T_Z + 1], truth_ref[:, : T_Z + 1])
        assert np.array_equal(in_lanes.states, per_vehicle.states)
        if design != "csv":  # the lane kernel left the plant's record alone (blocks of one lane write it)
            assert np.array_equal(in_lanes.record_x, before_x) and np.array_equal(in_lanes.record_xdot, before_xdot)
    assert np.ptp(per_vehicle.states[:, I_NU]) > 0.0


def test_lane_arguments_check_new_command_arrays_and_follow_the_current_parameters() -> None:
    """Arrays passed again are not checked again, but the tuple always carries the plant's current parameters."""
    batch = BatchPlant(load_vehicle("two_fin"), 3)
    commands = [np.zeros((3, 2)) for _ in range(4)]
    first = batch.lane_arguments(*commands)
    assert all(a is b for a, b in zip(first[1:5], commands, strict=True))  # the env's own buffers: no copies
    batch.set_modifiers(PlantModifiers(drag_scale=2.0), indices=[1])
    again = batch.lane_arguments(*commands)
    assert again[8] is batch.params and again[11] is batch._block_diagonal  # rebuilt around the repacked rows
    np.testing.assert_array_equal(again[8][1], pack_params(load_vehicle("two_fin"), PlantModifiers(drag_scale=2.0)))
    with pytest.raises(ValueError, match=r"bias_rad: expected shape \(3, 2\)"):
        batch.lane_arguments(commands[0], commands[1], np.zeros((2, 2)), commands[3])
    converted = batch.lane_arguments(commands[0], commands[1], [[0.0, 0.0]] * 3, commands[3])
    assert isinstance(converted[3], np.ndarray) and converted[3].shape == (3, 2)
    assert batch.lane_arguments(*commands) is batch.lane_arguments(*commands)  # nothing replaced: the same tuple
    batch.states = np.zeros_like(batch.states)
    assert batch.lane_arguments(*commands)[7] is batch.states
