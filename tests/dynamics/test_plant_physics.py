"""The plant against external oracles: solve_ivp, conservation laws, hydrostatics by hand, symmetry."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fin_env.config import VehicleConfig, load_vehicle
from fin_env.dynamics.integrate import integrate_cycle, state_derivative
from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT, P_MA, P_MRB, STATE_DIM
from fin_env.dynamics.plant import Plant
from fin_env.dynamics.rigid_body import quaternion_from_euler, rotate_body_to_ned

ZERO_DAMPING = {k: 0.0 for k in ("X_u Y_v Z_w K_p M_q N_r X_uu Y_vv Z_ww K_pp M_qq N_rr".split())}
NO_TAILS = {"vertical": {"area_m2": 0.0}, "horizontal": {"area_m2": 0.0}}


def ideal_fluid_vehicle(**extra: object) -> VehicleConfig:
    """Two-fin hull with no damping, no tails, no restoring moment and the full (skew-symmetric) C_A."""
    return load_vehicle(
        "two_fin", damping=ZERO_DAMPING, tails=NO_TAILS, munk_scale=1.0, hull={"r_b_m": [0, 0, 0]}, **extra
    )


def start_state(euler: tuple[float, float, float], nu: tuple[float, ...]) -> np.ndarray:
    x = np.zeros(STATE_DIM)
    x[I_QUAT : I_QUAT + 4] = quaternion_from_euler(*euler)
    x[I_NU:] = nu
    return x


def mass_matrix(plant: Plant) -> np.ndarray:
    p = plant.params
    return p[P_MRB : P_MRB + 36].reshape(6, 6) + p[P_MA : P_MA + 36].reshape(6, 6)


def wrench(plant: Plant, x: np.ndarray, t: float = 0.0) -> np.ndarray:
    """The total wrench τ = M·ν̇ on the vehicle in state ``x``, from the plant's derivative at time ``t``."""
    out = np.empty(STATE_DIM)
    scratch = np.empty(plant.table.shape[3])
    state_derivative(x, t, plant.params, plant.table, plant.library.speed_grid, scratch, out)
    return mass_matrix(plant) @ out[I_NU:]


def run_cycles(plant: Plant, x: np.ndarray, n_cycles: int) -> tuple[np.ndarray, np.ndarray]:
    """Integrate n cycles with the plant's current table; return all substep states and the final state."""
    rec_x = np.zeros((plant.n_sub, STATE_DIM))
    rec_d = np.zeros((plant.n_sub, STATE_DIM))
    states = []
    for _ in range(n_cycles):
        integrate_cycle(x, plant.params, plant.table, plant.library.speed_grid, plant.n_sub, rec_x, rec_d)
        states.append(rec_x.copy())
    return np.concatenate([*states, x[None]]), x


def latch(plant: Plant, thrust: list[float], lift: list[float], bias: list[float], eta: list[float]) -> None:
    """Build the plant's force table for one command without stepping."""
    from fin_env.dynamics.fins import build_command_table

    build_command_table(
        plant.library.tables,
        np.array(thrust),
        np.array(lift),
        np.array(bias),
        np.array(eta),
        plant.composition,
        plant.table,
    )


def test_rk4_matches_solve_ivp_over_10s(two_fin: VehicleConfig) -> None:
    plant = Plant(two_fin)
    latch(plant, [0.9, 0.4], [0.3, -0.2], [0.2, -0.1], [1.0, 0.7])
    x0 = start_state((0.05, -0.1, 0.3), (0.05, 0.0, 0.01, 0.02, -0.01, 0.05))
    scratch = np.empty(12 + plant.table.shape[3])

    def f(t: float, x: np.ndarray) -> np.ndarray:
        out = np.empty(STATE_DIM)
        state_derivative(x, t % plant.cycle_s, plant.params, plant.table, plant.library.speed_grid, scratch, out)
        return out

    n_cycles = 25  # 10 s
    ref = solve_ivp(f, (0.0, n_cycles * plant.cycle_s), x0.copy(), method="DOP853", rtol=1e-12, atol=1e-13)
    assert ref.success
    _, x = run_cycles(plant, x0.copy(), n_cycles)
    assert np.max(np.abs(x - ref.y[:, -1])) <= 1e-6
    assert np.linalg.norm(x[I_POS : I_POS + 3]) > 0.5  # it really moved


def test_ideal_fluid_conserves_energy_and_momentum() -> None:
    plant = Plant(ideal_fluid_vehicle())
    latch(plant, [0, 0], [0, 0], [0, 0], [0, 0])  # fins exert nothing
    x0 = start_state((0.2, -0.3, 1.0), (0.2, -0.05, 0.04, 0.3, -0.2, 0.25))
    states, _ = run_cycles(plant, x0.copy(), 25)
    m = mass_matrix(plant)
    nus = states[:, I_NU:]
    energy = 0.5 * np.einsum("ni,ij,nj->n", nus, m, nus)
    assert np.ptp(energy) / energy[0] < 1e-6
    impulse = nus @ m.T  # body-axes impulse (Kirchhoff)
    linear = np.array([rotate_body_to_ned(*s[I_QUAT : I_QUAT + 4], *imp[:3]) for s, imp in zip(states, impulse)])
    angular = np.array([rotate_body_to_ned(*s[I_QUAT : I_QUAT + 4], *imp[3:]) for s, imp in zip(states, impulse)])
    angular += np.cross(states[:, I_POS : I_POS + 3], linear)
    assert np.max(np.abs(linear - linear[0])) < 1e-6 * np.linalg.norm(linear[0])
    assert np.max(np.abs(angular - angular[0])) < 1e-6 * np.linalg.norm(angular[0])
    assert np.ptp(nus[:, 3]) > 0.01  # the motion was not trivial: the body tumbled


def test_damping_and_tails_only_dissipate(two_fin: VehicleConfig) -> None:
    vehicle = load_vehicle(two_fin, munk_scale=1.0, hull={"r_b_m": [0, 0, 0]})
    plant = Plant(vehicle)
    latch(plant, [0, 0], [0, 0], [0, 0], [0, 0])
    x0 = start_state((0.1, 0.2, 0.0), (0.3, 0.1, -0.05, 0.5, -0.3, 0.4))
    states, _ = run_cycles(plant, x0.copy(), 10)
    m = mass_matrix(plant)
    nus = states[:, I_NU:]
    energy = 0.5 * np.einsum("ni,ij,nj->n", nus, m, nus)
    assert np.all(np.diff(energy) <= 1e-12)
    assert energy[-1] < 0.5 * energy[0]


@pytest.mark.parametrize("angle_deg", [5.0, 20.0, -35.0])
def test_restoring_moment_sign_and_size(two_fin: VehicleConfig, angle_deg: float) -> None:
    plant = Plant(two_fin)
    bg = -two_fin.hull.r_b_m[2]
    b = two_fin.buoyancy_n
    a = np.radians(angle_deg)
    latch(plant, [0, 0], [0, 0], [0, 0], [0, 0])  # fins exert nothing
    for euler, axis, expected in (((0.0, a, 0.0), 4, -bg * b * np.sin(a)), ((a, 0.0, 0.0), 3, -bg * b * np.sin(a))):
        out = wrench(plant, start_state(euler, (0.0,) * 6))  # at rest: only the restoring forces
        assert out[axis] == pytest.approx(expected, rel=1e-9)
        assert np.sign(out[axis]) == -np.sign(angle_deg)  # restoring: back towards level
        assert np.allclose(out[:3], 0.0, atol=1e-12)  # neutral buoyancy: no net force
        assert np.allclose(np.delete(out[3:], axis - 3), 0.0, atol=1e-12)  # about that axis only


@pytest.mark.parametrize("vehicle_name", ["two_fin", "four_fin"])
def test_mirror_symmetric_fin_commands_give_no_yaw_or_roll(vehicle_name: str) -> None:
    plant = Plant(load_vehicle(vehicle_name))
    n = plant.n_fins
    thrust = [0.8, 0.8, -0.3, -0.3][:n]
    lift = [0.4, 0.4, -0.6, -0.6][:n]
    latch(plant, thrust, lift, [0.3] * n, [0.9] * n)
    idle = Plant(load_vehicle(vehicle_name))
    latch(idle, [0] * n, [0] * n, [0] * n, [0] * n)
    x = start_state((0.0, 0.05, 0.0), (0.25, 0.0, 0.02, 0.0, 0.1, 0.0))  # symmetric (longitudinal) motion
    for t in np.linspace(0.0, plant.cycle_s, 17):
        out = wrench(plant, x, t)
        assert abs(out[1]) < 1e-15 and abs(out[3]) < 1e-15 and abs(out[5]) < 1e-15
        still = wrench(idle, x, t)  # the same motion with the fins off
        assert abs(out[0] - still[0]) + abs(out[2] - still[2]) > 1e-3  # the fins do push


def test_bias_rotates_the_force_by_the_bias_angle(two_fin: VehicleConfig) -> None:
    plant = Plant(two_fin)
    i_zero = int(np.searchsorted(plant.library.speed_grid, 0.0))
    for lift in (0.0, 0.5):
        latch(plant, [1.0 - lift, 0.0], [lift, 0.0], [0.0, 0.0], [1.0, 1.0])
        x0, z0 = plant.table[0, i_zero, :, 0]
        for beta in np.radians([-30.0, -10.0, 15.0, 30.0]):
            latch(plant, [1.0 - lift, 0.0], [lift, 0.0], [beta, 0.0], [1.0, 1.0])
            x1, z1 = plant.table[0, i_zero, :, 0]
            # positive bias turns the force nose-up (towards -z) by exactly beta
            turned = np.arctan2(-z1, x1) - np.arctan2(-z0, x0)
            assert turned == pytest.approx(beta, abs=1e-12)
            assert np.hypot(x1, z1) == pytest.approx(np.hypot(x0, z0), rel=1e-12)


def test_efficiency_scales_every_force(two_fin: VehicleConfig) -> None:
    plant = Plant(two_fin)
    latch(plant, [0.7, -0.4], [0.3, 0.5], [0.1, -0.2], [1.0, 1.0])
    full = plant.table.copy()
    latch(plant, [0.7, -0.4], [0.3, 0.5], [0.1, -0.2], [0.4, 0.667])
    assert np.allclose(plant.table[0], 0.4 * full[0], atol=1e-15)
    assert np.allclose(plant.table[1], 0.667 * full[1], atol=1e-15)


def test_fin_force_holds_the_end_rows_for_inflows_beyond_the_speed_grid(two_fin: VehicleConfig) -> None:
    """Beyond either end of the kinematics sets' speed grid the fin force is that of the end row (``np.interp``'s
    clamp, as ``KinematicsLibrary.force_history``), not a line extrapolated through the last segment."""
    plant = Plant(two_fin)
    grid = plant.library.speed_grid
    t_s = plant.cycle_s * np.array([0.1, 0.3, 0.55, 0.8])

    def fin_wrench(u: float) -> np.ndarray:  # the fins' share of τ at surge speed u (no rates, still water)
        x = start_state((0.0, 0.0, 0.0), (u, 0.0, 0.0, 0.0, 0.0, 0.0))
        latch(plant, [1.0, -1.0], [0.2, -0.3], [0.0, 0.0], [1.0, 1.0])
        on = np.array([wrench(plant, x, t) for t in t_s])
        latch(plant, [1.0, -1.0], [0.2, -0.3], [0.0, 0.0], [0.0, 0.0])
        return on - np.array([wrench(plant, x, t) for t in t_s])

    for end, outward in ((grid[-1], 1.0), (grid[0], -1.0)):
        at_end = fin_wrench(end)
        inside = fin_wrench(end - 0.1 * outward)
        assert np.abs(inside - at_end).max() > 1e-3  # the force does change with inflow inside the grid
        for beyond in (0.1, 0.4):
            np.testing.assert_allclose(fin_wrench(end + beyond * outward), at_end, rtol=0, atol=1e-12)


def test_pitch_pole_state_integrates_without_garbage(two_fin: VehicleConfig) -> None:
    plant = Plant(two_fin)
    plant.reset(euler_rad=(0.0, np.pi / 2, 0.0), nu=(0.1, 0.0, 0.0, 0.0, 0.05, 0.0))
    for _ in range(5):
        plant.step_cycle(np.ones(2), np.zeros(2), np.zeros(2), np.ones(2))
    assert plant.is_finite()
    assert np.linalg.norm(plant.state[I_QUAT : I_QUAT + 4]) == pytest.approx(1.0, abs=1e-12)
    assert np.degrees(plant.euler_rad[1]) < 90.0  # the restoring moment pulls it back from the pole


def test_tail_cross_flow_by_hand_with_the_tails_off_the_centreline() -> None:
    """Each body rate alone (u = 0, so no tail lift, and no gyroscopic or Coriolis term) against the cross-flow drag
    −½ρ·S·C_D·|v⊥|v⊥ of each tail, its velocity v + r·x − p·z (vertical) or w + p·y − q·x (horizontal) computed here,
    with both tails off the centreline so that every lever arm counts (the shipped tails sit on it: y = z = 0)."""
    from fin_env.dynamics.packing import P_CDC, P_RHO

    rv, rh = np.array([-0.19, 0.0, -0.03]), np.array([-0.17, 0.02, 0.0])
    tails = {
        "vertical": {"area_m2": 1.0e-3, "position_m": rv.tolist()},
        "horizontal": {"area_m2": 2.0e-3, "position_m": rh.tolist()},
    }
    plant = Plant(load_vehicle("two_fin", damping=ZERO_DAMPING, tails=tails, hull={"r_b_m": [0, 0, 0]}))
    latch(plant, [0, 0], [0, 0], [0, 0], [0, 0])
    half = 0.5 * plant.params[P_RHO] * plant.params[P_CDC]
    for axis, rate in ((3, 0.8), (4, -0.6), (5, 0.7)):
        nu = np.zeros(6)
        nu[axis] = rate
        p, q, r = nu[3:]
        v_vert = r * rv[0] - p * rv[2]
        v_hori = p * rh[1] - q * rh[0]
        fy = -half * 1.0e-3 * abs(v_vert) * v_vert
        fz = -half * 2.0e-3 * abs(v_hori) * v_hori
        expected = [0.0, fy, fz, -rv[2] * fy + rh[1] * fz, -rh[0] * fz, rv[0] * fy]
        assert wrench(plant, start_state((0.0, 0.0, 0.0), tuple(nu))) == pytest.approx(expected, rel=1e-9, abs=1e-15)
