"""The paper's acceptance table (docs/model.md §8): every row run closed loop, with its band and verdict.

``paper_table`` runs the 11 targets with sensors and the EKF in the loop and the membership controller acting on
what the vehicle knows; ``write_report`` turns the result into a Markdown report with every figure.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.maneuvers import ManeuverResult, run_maneuver
from fin_env.config import VehicleConfig, load_vehicle

__all__ = ["Target", "paper_table", "thrust_variant", "write_report"]


@dataclass
class Target:
    """One row of the acceptance table."""

    id: int
    name: str
    value: float
    band: str
    passed: bool
    details: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The JSON row (``id, name, value, band, pass`` plus ``details``)."""
        return {
            "id": self.id,
            "name": self.name,
            "value": self.value,
            "band": self.band,
            "pass": self.passed,
            "details": self.details,
        }


def _within(value: float, centre: float, tol: float) -> bool:
    return math.isfinite(value) and abs(value - centre) <= tol


def thrust_variant(vehicle: VehicleConfig, scale: float) -> VehicleConfig:
    """The vehicle with every thrust-producing set's mean thrust scaled (the ±50 % actuator variation of row 9)."""
    sets = vehicle.fin_model.kinematics_sets
    overrides = {
        name: {"mean_thrust_n": getattr(sets, name).mean_thrust_n * scale}
        for name in ("max_thrust", "reverse", "up_lift", "down_lift")
        if getattr(getattr(sets, name), "kind", "") == "analytic"
    }
    return load_vehicle(vehicle, name=f"{vehicle.name}_thrust_x{scale:g}", fin_model={"kinematics_sets": overrides})


def paper_table(seed: int = 0, progress: Callable[[str], None] | None = None) -> tuple[list[Target], dict[str, Any]]:
    """Run every §8 target. Returns the rows and the runs behind them (maneuver results and the EKF run)."""
    from fin_env.characterisation import thrust_drag_curve
    from fin_env.sensing.experiment import run_ins_experiment

    say = progress or (lambda _: None)
    two_fin = load_vehicle("two_fin")
    runs: dict[str, Any] = {}

    def maneuver(key: str, name: str, **kwargs: Any) -> ManeuverResult:
        say(key)
        runs[key] = run_maneuver(name, seed=seed, **kwargs)
        return runs[key]

    straight = maneuver("straight", "straight").metrics
    heavy = maneuver("straight_drag_1.85", "straight", drag_scale=1.85).metrics
    say("thrust-drag")
    crossing = thrust_drag_curve(two_fin).crossing_speed_mps
    yaw = maneuver("yaw", "yaw").metrics
    climb = maneuver("climb", "climb").metrics
    weak = maneuver(
        "straight_left_0.667",
        "straight",
        degradation=[{"kind": "fin_efficiency", "fin": "left", "efficiency": 2.0 / 3.0}],
        duration_s=30.0,
    ).metrics
    low = maneuver("straight_thrust_x0.5", "straight", vehicle=thrust_variant(two_fin, 0.5)).metrics
    high = maneuver("straight_thrust_x1.5", "straight", vehicle=thrust_variant(two_fin, 1.5)).metrics
    say("ekf")
    ekf_run = run_ins_experiment(two_fin, duration_s=30.0, seed=seed)
    runs["ekf"] = ekf_run
    ekf = ekf_run.metrics
    hover4 = maneuver("hover", "hover").metrics
    hover2 = maneuver("hover_two_fin", "hover", vehicle="two_fin").metrics

    rows: list[Target] = []
    u5, top, mean15 = straight["speed_at_5s"], straight["top_speed"], straight["mean_speed_15s"]
    rows.append(
        Target(
            1,
            "straight line from hover: speed",
            top,
            "u(5 s) ≥ 0.31; top 0.35 ± 0.02; mean15 0.30 ± 0.02",
            u5 >= 0.31 and _within(top, 0.35, 0.02) and _within(mean15, 0.30, 0.02),
            {"speed_at_5s": u5, "top_speed": top, "mean_speed_15s": mean15},
        )
    )
    att = max(straight["max_abs_roll_deg_after_5s"], straight["max_abs_pitch_deg_after_5s"])
    rows.append(
        Target(
            2,
            "straight line: attitude after 5 s (deg)",
            att,
            "< 2",
            att < 2.0,
            {k: straight[k] for k in ("max_abs_roll_deg_after_5s", "max_abs_pitch_deg_after_5s")},
        )
    )
    m10, m10_heavy = straight["mean_speed_10s"], heavy["mean_speed_10s"]
    rows.append(
        Target(
            3,
            "mean speed 0–10 s; drag × 1.85",
            m10,
            "0.28 ± 0.015; drag × 1.85: 0.24 ± 0.015",
            _within(m10, 0.28, 0.015) and _within(m10_heavy, 0.24, 0.015),
            {"mean_speed_10s": m10, "mean_speed_10s_drag_1.85": m10_heavy},
        )
    )
    rows.append(Target(4, "thrust = drag crossing (m/s)", crossing, "0.35 ± 0.01", _within(crossing, 0.35, 0.01)))
    yaw_att = max(yaw["max_abs_roll_deg"], yaw["max_abs_pitch_deg"])
    rows.append(
        Target(
            5,
            "yaw 0 → 180° from hover: time (s)",
            yaw["time_to_180_s"],
            "t180 10 ± 1.5 s; radius 0.3 ± 0.1 m; |φ|, |θ| < 2°",
            _within(yaw["time_to_180_s"], 10.0, 1.5) and _within(yaw["mean_turn_radius_m"], 0.3, 0.1) and yaw_att < 2.0,
            yaw,
        )
    )
    rows.append(Target(6, "yaw: time to 90° (s)", yaw["time_to_90_s"], "5 ± 1", _within(yaw["time_to_90_s"], 5.0, 1.0)))
    rows.append(
        Target(
            7,
            "climb to 20°: time to 18° (s)",
            climb["time_to_18deg_s"],
            "≤ 3 s; steady lift membership ≥ 0.85",
            climb["time_to_18deg_s"] <= 3.0 and climb["steady_lift_membership"] >= 0.85,
            climb,
        )
    )
    ratio = weak["thrust_membership_ratio_right_to_left"]
    heading = weak["max_abs_heading_error_deg_after_10s"]
    rows.append(
        Target(
            8,
            "left fin at 2/3 thrust: μ_R/μ_L",
            ratio,
            "|ψ| < 3° after 10 s; μ_R/μ_L 0.6–0.75 (≈ 0.67)",
            heading < 3.0 and 0.6 <= ratio <= 0.75,
            weak,
        )
    )
    base = straight["steady_speed"]
    changes = {
        "speed_change_x0.5": low["steady_speed"] / base - 1.0,
        "speed_change_x1.5": high["steady_speed"] / base - 1.0,
    }
    att9 = max(m[k] for m in (low, high) for k in ("max_abs_roll_deg_after_5s", "max_abs_pitch_deg_after_5s"))
    rows.append(
        Target(
            9,
            "±50 % thrust: largest speed change",
            max(abs(c) for c in changes.values()),
            "stable; attitude < 2°; speed change about 10–20 % (each within 8–22 %)",
            att9 < 2.0 and all(0.08 <= abs(c) <= 0.22 for c in changes.values()),
            {**changes, "max_attitude_deg": att9},
        )
    )
    ekf_rms = max(ekf["ekf_pitch_rms_deg"], ekf["ekf_roll_rms_deg"])
    gyro = max(ekf["gyro_pitch_error_final_deg"], ekf["gyro_roll_error_final_deg"])
    rows.append(
        Target(
            10,
            "EKF vs gyro integration: EKF RMS (deg)",
            ekf_rms,
            "EKF RMS < 1.5°; gyro-only error > 5° in 30 s",
            ekf_rms < 1.5 and gyro > 5.0,
            {
                k: ekf[k]
                for k in (
                    "ekf_pitch_rms_deg",
                    "ekf_roll_rms_deg",
                    "gyro_pitch_error_final_deg",
                    "gyro_roll_error_final_deg",
                )
            },
        )
    )
    att11 = max(hover4["max_abs_roll_deg"], hover4["max_abs_pitch_deg"])
    worse = (
        hover2["position_drift_m"] > 2.0 * hover4["position_drift_m"]
        or max(hover2["max_abs_roll_deg"], hover2["max_abs_pitch_deg"]) >= 2.0
    )
    rows.append(
        Target(
            11,
            "four-fin hover 30 s: drift (m)",
            hover4["position_drift_m"],
            "< 0.1 m, |φ|, |θ| < 2°; two-fin visibly worse",
            hover4["position_drift_m"] < 0.1 and att11 < 2.0 and worse,
            {
                "four_fin_drift_m": hover4["position_drift_m"],
                "four_fin_max_attitude_deg": att11,
                "two_fin_drift_m": hover2["position_drift_m"],
                "two_fin_max_pitch_deg": hover2["max_abs_pitch_deg"],
            },
        )
    )
    return rows, runs


def write_report(rows: list[Target], runs: dict[str, Any], out: Path) -> Path:
    """Markdown report with the table and every figure (trajectory PNGs, the EKF figure), written atomically."""
    from fin_env.rendering import plot_trajectory
    from fin_env.sensing.experiment import plot_ins_run
    from fin_env.trajectory import atomic_write_text

    out.mkdir(parents=True, exist_ok=True)
    passed = sum(r.passed for r in rows)
    lines = [
        "# fin-env: the paper's acceptance table",
        "",
        f"{passed} of {len(rows)} targets pass (docs/model.md §8; closed loop with sensors and the EKF).",
        "",
        "| # | target | value | band | pass |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| {r.id} | {r.name} | {r.value:.3f} | {r.band} | {'✅' if r.passed else '❌'} |" for r in rows]
    lines += ["", "## Figures", ""]
    for key, run in runs.items():
        png = out / f"{key}.png"
        if isinstance(run, ManeuverResult):
            plot_trajectory(run.trajectory, png, f"{key} ({run.vehicle})")
        else:
            plot_ins_run(run, png)
        lines += [f"### {key}", "", f"![{key}]({png.name})", ""]
    report = out / "paper_report.md"
    atomic_write_text(report, "\n".join(lines) + "\n")
    return report
