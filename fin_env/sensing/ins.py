"""The onboard INS as the environment uses it: sensors → cycle averages → attitude EKF, compass, depth, dead reckoning.

``InertialNavigation`` turns each fin cycle of the plant's substep record into the navigation row (or ``Estimate``)
the observation is built from, using only what the vehicle can know: sensor samples, its own fin commands (for the
fin-model speed estimate, which assumes healthy fins) and its launch point. At ``reset`` the vehicle is sampled for
one cycle held at its initial state (a pre-launch calibration cycle) so the EKF starts from the accelerometer like
the paper's. Per cycle: the compiled sensor kernel, filterpy's EKF (staged by ``AttitudeEstimator``), the
fin-model speed and, in one compiled call, dead reckoning and the row (``navigation.navigation_row``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import ValidationError

from fin_env.config import ConfigError, InsConfig, VehicleConfig, format_validation_error
from fin_env.dynamics.packing import I_NU
from fin_env.dynamics.plant import Plant
from fin_env.sensing.attitude import AttitudeEstimator
from fin_env.sensing.estimate import N_NAV, Estimate, estimate_from_row
from fin_env.sensing.navigation import DeadReckoning, FinModelSpeed, navigation_row
from fin_env.sensing.suite import CycleSamples, SensorSuite

__all__ = ["InertialNavigation", "parse_ins_config", "scale_sensor_noise"]


def parse_ins_config(overrides: dict[str, Any] | InsConfig | None) -> InsConfig:
    """Validate the env's ``sensors=`` argument (keys ``sensors``, ``ekf``, ``dead_reckoning``)."""
    if isinstance(overrides, InsConfig):
        return overrides
    try:
        return InsConfig.model_validate(overrides or {})
    except ValidationError as exc:
        raise ConfigError(format_validation_error("sensors", exc)) from None


def scale_sensor_noise(config: InsConfig, scale: float) -> InsConfig:
    """The same INS with every white-noise level and compass error bound multiplied by ``scale``."""
    if scale == 1.0:
        return config
    s = config.sensors
    sensors = s.model_copy(
        update={
            "accelerometer": s.accelerometer.model_copy(
                update={
                    "noise_density_ug_per_rthz": tuple(v * scale for v in s.accelerometer.noise_density_ug_per_rthz)
                }
            ),
            "gyro": s.gyro.model_copy(
                update={
                    "noise_density_dps_per_rthz": s.gyro.noise_density_dps_per_rthz * scale,
                    "count_noise_std": s.gyro.count_noise_std * scale,
                }
            ),
            "depth": s.depth.model_copy(update={"noise_std_m": s.depth.noise_std_m * scale}),
            "compass": s.compass.model_copy(
                update={
                    "accuracy_deg": s.compass.accuracy_deg * scale,
                    "accuracy_max_deg": s.compass.accuracy_max_deg * scale,
                    "correlated_std_deg": s.compass.correlated_std_deg * scale,
                }
            ),
        }
    )
    return config.model_copy(update={"sensors": sensors})


class InertialNavigation:
    """Sensors, attitude EKF, compass heading, depth and dead reckoning, stepped once per fin cycle.

    Args:
        vehicle: the vehicle (its nominal model is what the fin-model speed estimate assumes).
        overrides: INS configuration overrides (``InsConfig`` fields).
        raw_attitude: report the accelerometer tilt of the cycle mean instead of the EKF (the ``raw_sensors``
            observation ablation).
    """

    def __init__(
        self, vehicle: VehicleConfig, overrides: dict[str, Any] | InsConfig | None = None, raw_attitude: bool = False
    ) -> None:
        self.vehicle = vehicle
        self.config = parse_ins_config(overrides)
        self.raw_attitude = raw_attitude
        self.speed_model = FinModelSpeed(vehicle)
        self.suite: SensorSuite | None = None
        self.attitude: AttitudeEstimator | None = None
        self.navigation: DeadReckoning | None = None
        self._depth_prev = np.zeros(1)  # the last cycle's mean depth (m), as navigation_row keeps it
        self.last_samples: CycleSamples | None = None
        self._built_for: tuple[InsConfig, float] | None = None  # (config, noise scale) of the suite and estimator

    def reset_row(
        self,
        plant: Plant,
        sensor_rng: np.random.Generator,
        fix_rng: np.random.Generator,
        noise_scale: float,
        out: np.ndarray,
    ) -> np.ndarray:
        """Start an episode: sensor keys from ``sensor_rng``, fix noise from ``fix_rng``, a pre-launch cycle.

        Writes the navigation row of the pre-launch cycle into ``out`` (``N_NAV``,) and returns it.

        The sensor suite and the attitude estimator of the last episode are restarted rather than rebuilt when the
        configuration and the noise scale are the same (the same state either way; a rebuild repacks both).
        """
        if self.suite is None or self.attitude is None or (self.config, noise_scale) != self._built_for:
            self.suite, self.attitude = self._build(noise_scale, sensor_rng)
        else:
            self.suite.restart(sensor_rng)
            self.attitude.reset()
        self.navigation = DeadReckoning(self.config.dead_reckoning, fix_rng)  # the noise scale leaves it unchanged
        self.navigation.reset(plant.position_ned_m)
        self.speed_model.reset(float(plant.state[I_NU]))
        held = np.repeat(plant.state[None, :], plant.n_sub, axis=0)
        samples = self.suite.measure_cycle(held, np.zeros_like(held), -plant.cycle_s)
        self.attitude.step_cycle(samples)
        return self._navigation_row(samples, float(plant.state[I_NU]), plant, True, out)

    def get_state(self) -> dict[str, Any] | None:
        """The INS mid-episode as plain data (``None`` before the first ``reset_row``)."""
        if self.suite is None or self.attitude is None or self.navigation is None or self._built_for is None:
            return None
        return {
            "noise_scale": float(self._built_for[1]),
            "sensor_rows": self.suite.get_rows(),
            "attitude": self.attitude.get_state(),
            "navigation": self.navigation.get_state(),
            "speed_mps": float(self.speed_model.speed_mps),
            "depth_prev": self._depth_prev.copy(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue from ``get_state``'s dict: the suite and estimator for its noise scale, then every row.

        The suite is built with a throwaway generator when this INS has none for that noise scale yet: its stream
        keys are overwritten by the snapshot's before anything is drawn.
        """
        scale = float(state["noise_scale"])
        if self.suite is None or self.attitude is None or (self.config, scale) != self._built_for:
            self.suite, self.attitude = self._build(scale, np.random.Generator(np.random.PCG64(0)))
        self.suite.set_rows(state["sensor_rows"])
        self.attitude.set_state(state["attitude"])
        self.navigation = DeadReckoning(self.config.dead_reckoning, np.random.Generator(np.random.PCG64(0)))
        self.navigation.set_state(state["navigation"])
        self.speed_model.speed_mps = float(state["speed_mps"])
        self._depth_prev[:] = state["depth_prev"]
        self.last_samples = self.suite.samples

    def _build(self, noise_scale: float, sensor_rng: np.random.Generator) -> tuple[SensorSuite, AttitudeEstimator]:
        """A new sensor suite (keys from ``sensor_rng``) and attitude estimator for ``noise_scale``."""
        config = scale_sensor_noise(self.config, noise_scale)
        suite = SensorSuite(config.sensors, self.vehicle, sensor_rng)
        g = self.vehicle.water.gravity_m_s2
        cycle_s = self.vehicle.fin_model.cycle_s
        dt_s = (suite.sample_dt_s, suite.compass.update_dt_s)
        attitude = AttitudeEstimator(config.ekf, config.sensors, g, cycle_s, *dt_s)
        self._built_for = (self.config, noise_scale)
        return suite, attitude

    def update_row(
        self, plant: Plant, thrust: np.ndarray, lift: np.ndarray, bias_rad: np.ndarray, out: np.ndarray
    ) -> np.ndarray:
        """After ``plant.step_cycle`` with the command the vehicle issued (it does not know its degradation).

        Writes the navigation row (``fin_env.sensing.estimate`` layout) into ``out`` (``N_NAV``,) and returns it.
        """
        assert self.suite is not None and self.attitude is not None and self.navigation is not None, "reset first"
        samples = self.suite.measure_cycle(plant.record_x, plant.record_xdot, plant.time_s - plant.cycle_s)
        self.attitude.step_cycle(samples)
        speed = self.speed_model.step_cycle(thrust, lift, bias_rad)
        self.navigation.draw_due_fix(samples.t_end_s)
        return self._navigation_row(samples, speed, plant, False, out)

    def reset(
        self, plant: Plant, sensor_rng: np.random.Generator, fix_rng: np.random.Generator, noise_scale: float = 1.0
    ) -> Estimate:
        """``reset_row`` as an ``Estimate``."""
        return estimate_from_row(self.reset_row(plant, sensor_rng, fix_rng, noise_scale, np.zeros(N_NAV)))

    def update(self, plant: Plant, thrust: np.ndarray, lift: np.ndarray, bias_rad: np.ndarray) -> Estimate:
        """``update_row`` as an ``Estimate``."""
        return estimate_from_row(self.update_row(plant, thrust, lift, bias_rad, np.zeros(N_NAV)))

    def _navigation_row(
        self, samples: CycleSamples, speed: float, plant: Plant, first: bool, out: np.ndarray
    ) -> np.ndarray:
        """Dead reckoning (not at the pre-launch cycle) and the row, in one compiled call (``navigation_row``)."""
        assert self.attitude is not None and self.navigation is not None
        nav = self.navigation
        self.last_samples = samples
        navigation_row(
            samples.aggregates, self.attitude.estimate, self.raw_attitude, speed, plant.cycle_s, first, nav.dr,
            samples.t_end_s, plant.state, nav.fix_noise, nav.fix_count, self._depth_prev, nav.position,
            nav.variance, nav.next_fix_s, 0, out,
        )  # fmt: skip
        return out
