"""The fused sensor kernel against the per-sensor reference classes, and the batched kernel against ``SensorSuite``."""

from __future__ import annotations

import numpy as np
import pytest

from fin_env.config import (
    AccelerometerConfig,
    CompassConfig,
    DepthSensorConfig,
    GyroConfig,
    SensorsConfig,
    VehicleConfig,
)
from fin_env.dynamics.plant import Plant
from fin_env.sensing.layout import (
    A_ACCEL_MEAN,
    A_DEPTH_LAST,
    A_DEPTH_MEAN,
    A_HEADING_LAST,
    A_HEADING_MEAN,
    A_RATE_HALF0,
    A_RATE_HALF1,
    A_RATE_MEAN,
    A_YAW_RATE_CYCLE,
    N_AGGREGATES,
)
from fin_env.sensing.noise import CounterStream
from fin_env.sensing.sensors import Accelerometer, Compass, DepthSensor, Gyro
from fin_env.sensing.suite import (
    K_ACCEL,
    K_COMPASS,
    K_DEPTH,
    K_GYRO,
    N_KEYS,
    N_PARAMS,
    N_STATE,
    T_FX,
    T_P,
    T_PHI,
    T_PSI,
    T_Q,
    T_THETA,
    T_Z,
    SensorSuite,
    init_sensor_row,
    sense_cycle,
    sense_cycles_batch,
    substep_truth,
)

CYCLES = 24
HARDWARE = SensorsConfig(
    accelerometer=AccelerometerConfig(bias_std_m_s2=0.05, bias_m_s2=(0.1, 0.0, -0.2)),
    gyro=GyroConfig(count_noise_std=0.3, zero_count_error_std=0.2, rate_bias_dps=(0.5, -0.3)),
    depth=DepthSensorConfig(noise_std_m=0.01, bias_m=0.02),
    compass=CompassConfig(correlated_std_deg=0.5),
)
DEFAULTS = SensorsConfig()  # no count noise, no depth noise, no Gauss-Markov compass error: the skipped draws


def switched(**switch: bool) -> SensorsConfig:
    return SensorsConfig(
        accelerometer=HARDWARE.accelerometer.model_copy(update=switch),
        gyro=HARDWARE.gyro.model_copy(update=switch),
        depth=HARDWARE.depth.model_copy(update=switch),
        compass=HARDWARE.compass.model_copy(update=switch),
    )


MIXED = SensorsConfig(
    accelerometer=HARDWARE.accelerometer,
    gyro=HARDWARE.gyro.model_copy(update={"gaussian_only": True}),
    depth=HARDWARE.depth.model_copy(update={"ideal": True}),
    compass=HARDWARE.compass.model_copy(update={"gaussian_only": True}),
)
MODES = {
    "hardware": HARDWARE,
    "defaults": DEFAULTS,
    "gaussian_only": switched(gaussian_only=True),
    "ideal": switched(ideal=True),
    "mixed": MIXED,
}


def plant_records(vehicle: VehicleConfig, cycles: int, phase: float = 0.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Records of a manoeuvring plant run (pitch and roll excitation, a turn)."""
    plant = Plant(vehicle)
    out = []
    for k in range(cycles):
        t0 = plant.time_s
        lift = 0.4 * np.sin(2 * np.pi * t0 / 4.0 + phase)
        plant.step_cycle(np.array([0.8, 0.5]), np.array([lift, -lift + 0.1]), np.zeros(2), np.ones(2))
        out.append((plant.record_x.copy(), plant.record_xdot.copy()))
        assert k < 3 or np.ptp(plant.record_x[:, 3:7]) > 0
    return out


class Reference:
    """The four reference classes, each driven by its sensor's counter stream from counter 0."""

    def __init__(self, config: SensorsConfig, suite: SensorSuite) -> None:
        dt, stride, offset = suite.dt_s, suite.stride, suite.offset
        keys = suite.keys
        self.acc = Accelerometer(config.accelerometer, CounterStream(keys[K_ACCEL]), dt, stride, offset)
        self.gyro = Gyro(config.gyro, CounterStream(keys[K_GYRO]), dt, stride, offset)
        self.depth = DepthSensor(config.depth, CounterStream(keys[K_DEPTH]), stride, offset)
        n_upd = round(suite.cycle_s * config.compass.update_rate_hz)
        self.compass = Compass(
            config.compass, CounterStream(keys[K_COMPASS]), dt, stride, offset, update_stride=suite.n_sub // n_upd
        )
        self.gravity = suite.gravity_m_s2
        self.truth = np.zeros((suite.n_sub, 9))

    def measure(self, rx: np.ndarray, rxd: np.ndarray) -> dict[str, np.ndarray]:
        truth = self.truth
        substep_truth(rx, rxd, self.gravity, truth)
        heading, yaw = self.compass.measure(truth[:, T_PSI], truth[:, T_PHI], truth[:, T_THETA])
        return {
            "accel": self.acc.measure(truth[:, T_FX : T_FX + 3]).copy(),
            "rate": self.gyro.measure(truth[:, T_P : T_Q + 1]).copy(),
            "depth": self.depth.measure(truth[:, T_Z]).copy(),
            "heading": heading.copy(),
            "yaw_rate": yaw.copy(),
            "yaw_rate_cycle": np.array([self.compass.block_rate_rad_s]),
            "substep_truth": truth.copy(),
        }


@pytest.mark.parametrize("mode", list(MODES))
def test_fused_kernel_equals_reference_classes(two_fin: VehicleConfig, mode: str) -> None:
    config = MODES[mode]
    suite = SensorSuite(config, two_fin, np.random.default_rng(31))
    ref = Reference(config, suite)
    records = plant_records(two_fin, CYCLES)
    # the pre-launch held cycle first, as the env does at reset
    held = np.repeat(records[0][0][:1], suite.n_sub, axis=0)
    for rx, rxd in [(held, np.zeros_like(held)), *records]:
        s = suite.measure_cycle(rx, rxd, 0.0)
        expected = ref.measure(rx, rxd)
        got = {
            "accel": s.accel_m_s2,
            "rate": s.rate_rad_s,
            "depth": s.depth_m,
            "heading": s.heading_rad,
            "yaw_rate": s.yaw_rate_rad_s,
            "yaw_rate_cycle": np.array([s.yaw_rate_cycle]),
            "substep_truth": suite.substep_truth,
        }
        for name, value in expected.items():
            np.testing.assert_allclose(got[name], value, rtol=0, atol=1e-12, err_msg=name)
        n = s.n
        agg = s.aggregates
        np.testing.assert_allclose(agg[A_ACCEL_MEAN : A_ACCEL_MEAN + 3], expected["accel"].mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(agg[A_RATE_MEAN : A_RATE_MEAN + 2], expected["rate"].mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(agg[A_RATE_HALF0 : A_RATE_HALF0 + 2], expected["rate"][: n // 2].mean(0), atol=1e-12)
        np.testing.assert_allclose(agg[A_RATE_HALF1 : A_RATE_HALF1 + 2], expected["rate"][n // 2 :].mean(0), atol=1e-12)
        h = expected["heading"]
        assert agg[A_HEADING_MEAN] == pytest.approx(np.arctan2(np.sin(h).sum(), np.cos(h).sum()), abs=1e-12)
        assert agg[A_HEADING_LAST] == h[-1] and agg[A_DEPTH_LAST] == expected["depth"][-1]
        assert agg[A_DEPTH_MEAN] == pytest.approx(expected["depth"].mean(), abs=1e-12)
        assert agg[A_YAW_RATE_CYCLE] == s.yaw_rate_cycle
        np.testing.assert_array_equal(s.truth, suite.substep_truth[suite.offset :: suite.stride])
    # and the per-run constants were drawn from the same stream positions
    np.testing.assert_allclose(suite.state[9:12], ref.acc.bias_m_s2, atol=0)
    np.testing.assert_allclose(suite.state[19:21], ref.gyro.zero_count_error, atol=0)
    # a reset redraws them from where the streams are, as the classes do
    suite.reset()
    ref.acc.reset()
    ref.gyro.reset()
    ref.compass.reset()
    for rx, rxd in records[:3]:
        s = suite.measure_cycle(rx, rxd, 0.0)
        expected = ref.measure(rx, rxd)
        np.testing.assert_allclose(s.accel_m_s2, expected["accel"], atol=1e-12)
        np.testing.assert_allclose(s.rate_rad_s, expected["rate"], atol=1e-12)
        np.testing.assert_allclose(s.heading_rad, expected["heading"], atol=1e-12)


def test_batch_rows_equal_sensor_suites(two_fin: VehicleConfig) -> None:
    """N = 3 vehicles, different rngs and params (a noise-scaled row, a mixed-mode row): row v == its SensorSuite."""
    configs = [HARDWARE, MIXED, switched(gaussian_only=True)]
    seeds = [5, 6, 7]
    n_veh = len(configs)
    runs = [plant_records(two_fin, 12, phase=v) for v in range(n_veh)]
    suites = [SensorSuite(c, two_fin, np.random.default_rng(s)) for c, s in zip(configs, seeds, strict=True)]
    params, states = np.zeros((n_veh, N_PARAMS)), np.zeros((n_veh, N_STATE))
    keys = np.zeros((n_veh, N_KEYS), dtype=np.uint64)
    for v in range(n_veh):
        init_sensor_row(configs[v], two_fin, np.random.default_rng(seeds[v]), params[v], states[v], keys[v])
        assert params[v].tobytes() == suites[v].params.tobytes() and keys[v].tobytes() == suites[v].keys.tobytes()
        assert states[v].tobytes() == suites[v].state.tobytes()
    agg = np.zeros((n_veh, N_AGGREGATES))
    # the held pre-launch cycle, one row at a time
    for v in range(n_veh):
        held = np.repeat(runs[v][0][0][:1], two_fin.substeps_per_cycle, axis=0)
        sense_cycle(held, np.zeros_like(held), params[v], states[v], keys[v], agg[v])
        s = suites[v].measure_cycle(held, np.zeros_like(held), 0.0)
        assert agg[v].tobytes() == s.aggregates.tobytes()
    for k in range(12):
        rx = np.stack([runs[v][k][0] for v in range(n_veh)])
        rxd = np.stack([runs[v][k][1] for v in range(n_veh)])
        sense_cycles_batch(rx, rxd, params, states, keys, agg)
        for v in range(n_veh):
            s = suites[v].measure_cycle(rx[v], rxd[v], 0.0)
            assert agg[v].tobytes() == s.aggregates.tobytes(), (k, v)
            assert states[v].tobytes() == suites[v].state.tobytes(), (k, v)
    assert len({agg[v].tobytes() for v in range(n_veh)}) == n_veh


def test_switching_one_sensor_to_ideal_keeps_the_other_streams(two_fin: VehicleConfig) -> None:
    records = plant_records(two_fin, 4)
    base = SensorSuite(HARDWARE, two_fin, np.random.default_rng(2))
    ideal_acc = SensorSuite(
        HARDWARE.model_copy(update={"accelerometer": AccelerometerConfig(ideal=True)}),
        two_fin,
        np.random.default_rng(2),
    )
    for rx, rxd in records:
        a = base.measure_cycle(rx, rxd, 0.0)
        rate, heading, depth = a.rate_rad_s.copy(), a.heading_rad.copy(), a.depth_m.copy()
        b = ideal_acc.measure_cycle(rx, rxd, 0.0)
        assert rate.tobytes() == b.rate_rad_s.tobytes()
        assert heading.tobytes() == b.heading_rad.tobytes() and depth.tobytes() == b.depth_m.tobytes()
        np.testing.assert_array_equal(b.accel_m_s2, b.truth[:, T_FX : T_FX + 3])
