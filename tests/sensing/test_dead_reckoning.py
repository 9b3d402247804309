"""Dead reckoning: the fin-model speed (compiled and batched), the position update, fixes, and the drift."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fin_env.characterisation import thrust_drag_curve
from fin_env.config import DeadReckoningConfig, InsConfig, VehicleConfig
from fin_env.dynamics.fins import build_command_table
from fin_env.sensing.estimate import N_NAV, NAV_POS
from fin_env.sensing.experiment import InsRun, run_ins_experiment
from fin_env.sensing.layout import A_DEPTH_LAST, A_HEADING_MEAN, N_AGGREGATES
from fin_env.sensing.navigation import DeadReckoning, FinModelSpeed, fin_model_speed_batch, navigation_row


@pytest.fixture(scope="module")
def default_run(two_fin: VehicleConfig) -> InsRun:
    return run_ins_experiment(two_fin, duration_s=30.0, seed=0)


def test_fin_model_speed_settles_at_the_thrust_drag_crossing(two_fin: VehicleConfig) -> None:
    model = FinModelSpeed(two_fin)
    for _ in range(150):
        model.step_cycle(np.ones(2), np.zeros(2), np.zeros(2))
    assert model.speed_mps == pytest.approx(thrust_drag_curve(two_fin).crossing_speed_mps, abs=1e-3)
    for _ in range(150):  # reverse set: brakes through zero and settles backwards
        model.step_cycle(-np.ones(2), np.zeros(2), np.zeros(2))
    assert model.speed_mps < -0.2


def test_position_update_and_fix_fusion(rng: np.random.Generator) -> None:
    cfg = DeadReckoningConfig(fix_interval_s=2.0, fix_std_m=0.1, speed_error_std_mps=0.0, heading_error_std_deg=0.0)
    nav = DeadReckoning(cfg, rng, use_fixes=False)
    nav.reset(np.zeros(3))
    heading, pitch = math.radians(30.0), math.radians(10.0)
    for k in range(5):
        nav.step_cycle(0.3, heading, pitch, 0.5, 0.4, 0.4 * (k + 1), np.zeros(3))
    horizontal = 0.3 * 2.0 * math.cos(pitch)
    np.testing.assert_allclose(
        nav.position_ned_m, [horizontal * math.cos(heading), horizontal * math.sin(heading), 0.5]
    )
    # a fix with the DR variance equal to the fix variance moves the estimate half way
    cfg_fix = DeadReckoningConfig(
        fix_interval_s=0.4, fix_std_m=1e-9, speed_error_std_mps=0.0, heading_error_std_deg=0.0
    )
    fused = DeadReckoning(cfg_fix, np.random.default_rng(0), use_fixes=True)
    fused.reset(np.zeros(3))
    fused.variance_m2 = 1e-18
    fused.step_cycle(0.0, 0.0, 0.0, 0.0, 0.4, 0.4, np.array([1.0, -1.0, 0.0]))
    np.testing.assert_allclose(fused.position_ned_m[:2], [0.5, -0.5], atol=1e-6)
    assert fused.fixes == 1


def test_the_compiled_navigation_row_steps_dead_reckoning_as_step_cycle_does() -> None:
    """``navigation_row`` (the INS's path) against ``DeadReckoning.step_cycle``: a fix every cycle, so the noise
    buffer that ``draw_due_fix`` fills as fixes fall due grows several times; the same generator order."""
    cfg = DeadReckoningConfig(fix_interval_s=0.4, fix_std_m=0.05, speed_error_std_mps=0.02, heading_error_std_deg=3.0)
    compiled, reference = DeadReckoning(cfg, np.random.default_rng(7)), DeadReckoning(cfg, np.random.default_rng(7))
    start = np.array([1.0, -2.0, 3.0])
    for nav in (compiled, reference):
        nav.reset(start)
    aggregates, row, depth_prev = np.zeros(N_AGGREGATES), np.zeros(N_NAV), np.zeros(1)
    attitude = np.array([0.01, 0.05])
    true_state = np.zeros(13)
    for k in range(30):
        speed, heading, depth, t_end = 0.3 + 0.001 * k, 0.1 * k - 1.0, 3.0 + 0.01 * k, 0.4 * (k + 1)
        true_state[:3] = start + [0.1 * k, 0.05 * k, 0.0]
        aggregates[A_HEADING_MEAN], aggregates[A_DEPTH_LAST] = heading, depth
        compiled.draw_due_fix(t_end)
        navigation_row(
            aggregates, attitude, False, speed, 0.4, False, compiled.dr, t_end, true_state, compiled.fix_noise,
            compiled.fix_count, depth_prev, compiled.position, compiled.variance, compiled.next_fix_s, 0, row,
        )  # fmt: skip
        expected = reference.step_cycle(speed, heading, float(attitude[1]), depth, 0.4, t_end, true_state[:3])
        assert compiled.position_ned_m.tolist() == expected.tolist()
        assert compiled.variance_m2 == reference.variance_m2
        assert row[NAV_POS : NAV_POS + 3].tolist() == expected.tolist()
    assert compiled.fixes == reference.fixes == 30 and compiled.fix_noise.shape[1] >= 30


def test_drift_without_fixes_is_bounded_and_grows(default_run: InsRun) -> None:
    err = np.linalg.norm(default_run.dr_position_m - default_run.true_position_m, axis=1)
    m = default_run.metrics
    assert m["distance_travelled_m"] > 6.0
    assert 0.05 < m["dead_reckoning_error_final_m"] < 1.0  # < 15 % of the distance travelled
    assert m["dead_reckoning_error_final_m"] == pytest.approx(err[-1])
    assert err[-1] > 2.0 * err[len(err) // 4]  # unbounded in principle: it keeps growing
    assert m["speed_estimate_rms_error_mps"] < 0.02


def test_fixes_bound_the_drift(default_run: InsRun) -> None:
    m = default_run.metrics
    err = np.linalg.norm(default_run.dr_fix_position_m - default_run.true_position_m, axis=1)
    assert m["dead_reckoning_fixes"] == 3.0  # every 10 s
    assert m["dead_reckoning_error_max_with_fixes_m"] < 0.3
    assert m["dead_reckoning_error_max_with_fixes_m"] < 0.75 * m["dead_reckoning_error_final_m"]
    after_fix = np.isclose(default_run.cycle_t_s % 10.0, 0.0, atol=1e-6) | np.isclose(
        default_run.cycle_t_s % 10.0, 10.0, atol=1e-6
    )
    assert after_fix.sum() == 3
    assert np.all(err[after_fix] < 0.15)  # within 3σ of a 5 cm fix


def test_integrated_acceleration_speed_is_much_worse(two_fin: VehicleConfig, default_run: InsRun) -> None:
    """Why the fin model: integrating a_x − g·sin θ̂ integrates ADC steps and attitude error twice."""
    ins = InsConfig(dead_reckoning=DeadReckoningConfig(speed_source="accelerometer"))
    m = run_ins_experiment(two_fin, ins, duration_s=30.0, seed=0).metrics
    assert m["dead_reckoning_error_final_m"] > 10.0 * default_run.metrics["dead_reckoning_error_final_m"]
    assert m["speed_estimate_rms_error_mps"] > 0.1


class FrozenFinModelSpeed(FinModelSpeed):
    """The Python ``FinModelSpeed.step_cycle`` as it was before the compiled call (np.interp in a Python loop)."""

    def step_cycle(self, thrust_membership: np.ndarray, lift_membership: np.ndarray, bias_rad: np.ndarray) -> float:
        build_command_table(
            self.library.tables,
            np.asarray(thrust_membership, dtype=np.float64),
            np.asarray(lift_membership, dtype=np.float64),
            np.asarray(bias_rad, dtype=np.float64),
            self._ones,
            self.composition,
            self.table,
        )
        self._total_x = self.table[:, :, 0, 0].sum(axis=0)
        dt = self.cycle_s / self.substeps
        u = self.speed_mps
        total = 0.5 * u
        for i in range(self.substeps):
            drag = self.x_u * u + self.x_uu * u * abs(u)
            u += dt * (float(np.interp(u, self.library.speed_grid, self._total_x)) + drag) / self.surge_mass_kg
            total += u if i < self.substeps - 1 else 0.5 * u
        self.speed_mps = u
        return total / self.substeps


def random_commands(rng: np.random.Generator, n_fins: int, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    thrust, lift = rng.uniform(-1.0, 1.0, n_fins), rng.uniform(-1.0, 1.0, n_fins)
    if k % 60 < 20:  # full thrust, then full reverse: the speed crosses the grid point at 0 both ways
        thrust[:] = 1.0
    elif k % 60 < 40:
        thrust[:] = -1.0
    return thrust, lift, rng.uniform(-0.5, 0.5, n_fins)


@pytest.mark.parametrize("vehicle_name", ["two_fin", "four_fin"])
def test_compiled_fin_model_speed_equals_the_python_code(vehicle_name: str, request: pytest.FixtureRequest) -> None:
    vehicle = request.getfixturevalue(vehicle_name)
    compiled, frozen = FinModelSpeed(vehicle), FrozenFinModelSpeed(vehicle)
    compiled.reset(0.05)
    frozen.reset(0.05)
    rng = np.random.default_rng(3)
    speeds = []
    for k in range(300):
        command = random_commands(rng, compiled.n_fins, k)
        assert compiled.step_cycle(*command) == pytest.approx(frozen.step_cycle(*command), abs=1e-12)
        assert abs(compiled.speed_mps - frozen.speed_mps) <= 1e-12
        assert np.abs(compiled.table - frozen.table).max() <= 1e-12
        assert compiled.thrust_n(0.1) == pytest.approx(frozen.thrust_n(0.1), abs=1e-12)
        speeds.append(compiled.speed_mps)
    assert min(speeds) < -0.1 and max(speeds) > 0.1


def test_fin_model_speed_batch_rows_equal_the_single_path(four_fin: VehicleConfig) -> None:
    n_rows, model = 5, FinModelSpeed(four_fin)
    singles = [FinModelSpeed(four_fin) for _ in range(n_rows)]
    speed, mean = np.linspace(-0.2, 0.3, n_rows), np.zeros(n_rows)
    for v, single in enumerate(singles):
        single.reset(float(speed[v]))
    ones = np.ones((n_rows, model.n_fins))
    rng = np.random.default_rng(8)
    active = np.ones(n_rows, dtype=np.bool_)
    for k in range(100):
        commands = [random_commands(rng, model.n_fins, k + 7 * v) for v in range(n_rows)]
        thrust, lift, bias = (np.array([c[i] for c in commands]) for i in range(3))
        active[3] = k % 3 != 0  # row 3 skips every third cycle
        before = speed[3], mean[3]
        fin_model_speed_batch(
            model.library.tables, thrust, lift, bias, ones, model.composition, model.library.speed_grid,
            model.cycle_s, model.substeps, model.surge_mass_kg, model.x_u, model.x_uu, active, speed, mean,
        )  # fmt: skip
        for v, single in enumerate(singles):
            if active[v]:
                assert mean[v] == single.step_cycle(thrust[v], lift[v], bias[v])
                assert speed[v] == single.speed_mps
            else:
                assert (speed[v], mean[v]) == before
