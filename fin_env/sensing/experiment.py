"""The scripted INS run behind ``fin-env ekf``: the paper's Fig. 5 (EKF vs gyro-integrated pitch) and dead reckoning.

Open-loop fin commands (``ExcitationConfig``) swing the vehicle through about ±10° of pitch and a few degrees of roll
while it swims forward and turns gently. Every fin cycle: the plant integrates the cycle, the sensor suite samples it,
the attitude EKF and the gyro-only integrator take the cycle's samples, and two dead reckoners (without and with
periodic position fixes) advance. Errors are taken at the cycle ends, where the EKF produces its output.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from filterpy.stats import NEES

from fin_env.config import ExcitationConfig, InsConfig, VehicleConfig
from fin_env.dynamics.plant import Plant
from fin_env.sensing.attitude import AttitudeEstimator
from fin_env.sensing.ins_run import InsRun
from fin_env.sensing.navigation import DeadReckoning, FinModelSpeed
from fin_env.sensing.suite import T_PHI, T_PSI, SensorSuite

__all__ = ["InsRun", "excitation_memberships", "plot_ins_run", "run_ins_experiment"]


def excitation_memberships(
    excitation: ExcitationConfig, fin_positions_m: np.ndarray, t_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-fin (thrust, lift) memberships of the scripted excitation at time ``t_s``, clipped to [−1, 1].

    Port fins (y < 0) get +differential, starboard fins −. The pitch lift acts with the sign of a fin's x when the
    fins sit both fore and aft of the CG (four fins: fore/aft differential lift pitches), else on every fin. Both
    lift amplitudes are scaled by the reference moment arms (see ``ExcitationConfig``).
    """
    x, y = fin_positions_m[:, 0], fin_positions_m[:, 1]
    side = np.where(y < 0.0, 1.0, -1.0)
    pitch_sign = np.sign(x) if (x.min() < 0.0 < x.max()) else np.ones_like(x)
    pitch_arm = max(float(np.abs(x).sum()), 1e-9)
    roll_arm = max(float(np.abs(y).sum()), 1e-9)
    pitch = excitation.pitch_lift_amplitude * excitation.pitch_reference_arm_m / pitch_arm
    pitch *= math.sin(2.0 * math.pi * t_s / excitation.pitch_period_s)
    roll = excitation.roll_lift_amplitude * excitation.roll_reference_arm_m / roll_arm
    roll *= math.sin(2.0 * math.pi * t_s / excitation.roll_period_s)
    thrust = np.clip(excitation.thrust_membership + side * excitation.thrust_differential, -1.0, 1.0)
    lift = np.clip(pitch * pitch_sign + side * roll, -1.0, 1.0)
    return thrust, lift


def _rms_deg(error_rad: np.ndarray) -> float:
    return float(np.degrees(np.sqrt(np.mean(error_rad**2))))


def _metrics(run: InsRun, fix_count: int) -> dict[str, float]:
    """Summary numbers of a run (angles in degrees: this is the report boundary)."""
    err = run.ekf_rad - run.true_euler_rad[:, :2]
    gyro_err = run.gyro_rad - run.true_euler_rad[:, :2]
    dr_err = np.linalg.norm(run.dr_position_m - run.true_position_m, axis=1)
    fix_err = np.linalg.norm(run.dr_fix_position_m - run.true_position_m, axis=1)
    travelled = float(np.linalg.norm(np.diff(run.true_position_m, axis=0), axis=1).sum())
    return {
        "ekf_pitch_rms_deg": _rms_deg(err[:, 1]),
        "ekf_roll_rms_deg": _rms_deg(err[:, 0]),
        "gyro_pitch_error_final_deg": float(np.degrees(abs(gyro_err[-1, 1]))),
        "gyro_roll_error_final_deg": float(np.degrees(abs(gyro_err[-1, 0]))),
        "dead_reckoning_error_final_m": float(dr_err[-1]),
        "ekf_pitch_max_error_deg": float(np.degrees(np.abs(err[:, 1]).max())),
        "ekf_roll_max_error_deg": float(np.degrees(np.abs(err[:, 0]).max())),
        "gyro_pitch_rms_deg": _rms_deg(gyro_err[:, 1]),
        "gyro_roll_rms_deg": _rms_deg(gyro_err[:, 0]),
        "ekf_nees_mean": float(np.mean(run.nees)),
        "true_pitch_peak_deg": float(np.degrees(np.abs(run.substep_euler_rad[:, 1]).max())),
        "true_roll_peak_deg": float(np.degrees(np.abs(run.substep_euler_rad[:, 0]).max())),
        "dead_reckoning_error_max_m": float(dr_err.max()),
        "dead_reckoning_error_final_with_fixes_m": float(fix_err[-1]),
        "dead_reckoning_error_max_with_fixes_m": float(fix_err.max()),
        "dead_reckoning_fixes": float(fix_count),
        "distance_travelled_m": travelled,
        "speed_estimate_rms_error_mps": float(np.sqrt(np.mean((run.est_speed_mps - run.true_speed_mps) ** 2))),
    }


def run_ins_experiment(
    vehicle: VehicleConfig,
    ins: InsConfig | None = None,
    excitation: ExcitationConfig | None = None,
    duration_s: float = 30.0,
    seed: int = 0,
    record_samples: bool = False,
) -> InsRun:
    """Run the scripted excitation with sensors, EKF, gyro integrator and dead reckoning in the loop.

    Args:
        vehicle: the vehicle.
        ins: sensors, EKF and dead-reckoning configuration (defaults: the paper's).
        excitation: the scripted fin commands (defaults: about ±10° pitch, a few degrees of roll).
        duration_s: simulated time (s), rounded up to whole fin cycles.
        seed: seeds every random draw (sensor noise, random biases, position-fix noise).
        record_samples: also keep every raw sensor sample (``InsRun.samples``).

    Returns:
        The run. Its ``metrics`` hold ``ekf_pitch_rms_deg``, ``ekf_roll_rms_deg`` (RMS of the cycle-end EKF error),
        ``gyro_pitch_error_final_deg``, ``gyro_roll_error_final_deg`` (|gyro-only error| at the end),
        ``dead_reckoning_error_final_m`` (3-D error without fixes at the end) and further diagnostics.
    """
    ins = ins or InsConfig()
    excitation = excitation or ExcitationConfig()
    if duration_s <= 0:
        raise ValueError(f"duration_s = {duration_s!r} must be > 0 s")
    plant = Plant(vehicle)
    sensor_rng, fix_rng = np.random.default_rng(seed).spawn(2)
    suite = SensorSuite(ins.sensors, vehicle, sensor_rng)
    g = vehicle.water.gravity_m_s2
    estimator = AttitudeEstimator(ins.ekf, ins.sensors, g, plant.cycle_s, suite.sample_dt_s, suite.compass.update_dt_s)
    speed_model = FinModelSpeed(vehicle)
    dr = DeadReckoning(ins.dead_reckoning, fix_rng, use_fixes=False)
    dr_fix = DeadReckoning(ins.dead_reckoning, fix_rng, use_fixes=True)
    for nav in (dr, dr_fix):
        nav.reset(plant.position_ned_m)
    fin_positions = np.array([fin.position_m for fin in vehicle.fin_model.fins])
    zeros, ones = np.zeros(plant.n_fins), np.ones(plant.n_fins)
    n_cycles = int(math.ceil(duration_s / plant.cycle_s - 1e-9))
    rec = {k: np.zeros((n_cycles, 3)) for k in ("euler", "pos", "dr", "drfix")}
    ekf_x, ekf_p, gyro_x = np.zeros((n_cycles, 2)), np.zeros((n_cycles, 2, 2)), np.zeros((n_cycles, 2))
    speed_true, speed_est, t_end = np.zeros(n_cycles), np.zeros(n_cycles), np.zeros(n_cycles)
    substeps: list[np.ndarray] = []
    raw: dict[str, list[np.ndarray]] = {}
    accel_speed = 0.0
    for k in range(n_cycles):
        t0 = plant.time_s
        thrust, lift = excitation_memberships(excitation, fin_positions, t0)
        plant.step_cycle(thrust, lift, zeros, ones)
        s = suite.measure_cycle(plant.record_x, plant.record_xdot, t0)
        estimator.step_cycle(s)
        if ins.dead_reckoning.speed_source == "fin_model":
            speed = speed_model.step_cycle(thrust, lift, zeros)
        else:
            accel_speed += plant.cycle_s * (s.accel_mean[0] - g * math.sin(estimator.posterior[1]))
            speed = accel_speed
        pitch, depth = float(estimator.estimate[1]), float(s.depth_m[-1])
        truth_pos = plant.position_ned_m
        for nav, key in ((dr, "dr"), (dr_fix, "drfix")):
            rec[key][k] = nav.step_cycle(speed, s.heading_mean_rad, pitch, depth, plant.cycle_s, s.t_end_s, truth_pos)
        rec["euler"][k] = plant.euler_rad
        rec["pos"][k] = truth_pos
        ekf_x[k], ekf_p[k], gyro_x[k] = estimator.estimate, estimator.covariance, estimator.gyro_estimate
        speed_true[k], speed_est[k], t_end[k] = plant.nu[0], speed, s.t_end_s
        substeps.append(suite.substep_truth[:, T_PHI : T_PSI + 1].copy())
        if record_samples:
            for name in ("t_s", "accel_m_s2", "rate_rad_s", "depth_m", "heading_rad", "truth"):
                raw.setdefault(name, []).append(getattr(s, name).copy())
    substep_euler = np.concatenate([*substeps, np.array(plant.euler_rad)[None, :]])
    nees = np.asarray(NEES(rec["euler"][:, :2], ekf_x, ekf_p), dtype=float)
    run = InsRun(
        cycle_t_s=t_end,
        true_euler_rad=rec["euler"],
        ekf_rad=ekf_x,
        ekf_cov_rad2=ekf_p,
        ekf_std_rad=np.sqrt(np.stack([ekf_p[:, 0, 0], ekf_p[:, 1, 1]], axis=1)),
        gyro_rad=gyro_x,
        true_position_m=rec["pos"],
        dr_position_m=rec["dr"],
        dr_fix_position_m=rec["drfix"],
        true_speed_mps=speed_true,
        est_speed_mps=speed_est,
        nees=nees,
        substep_t_s=np.arange(len(substep_euler)) * plant.dt_s,
        substep_euler_rad=substep_euler,
        metrics={},
        samples={name: np.concatenate(parts) for name, parts in raw.items()},
    )
    run.metrics = _metrics(run, dr_fix.fixes)
    return run


def plot_ins_run(run: InsRun, path: Path, title: str = "") -> Path:
    """The Fig. 5 analogue of a run as PNG (see ``fin_env.sensing.figures``; matplotlib is imported only here)."""
    from fin_env.sensing.figures import plot_ins_run as _plot

    return _plot(run, path, title)
