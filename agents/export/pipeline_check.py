"""The C pipeline and membership controller against the Python env and controller, step by step.

Per env step the harness reads what the Python env's INS consumed — the cycle's sensor samples
(``InertialNavigation.last_samples``, turned back into the ADC counts and compass updates the vehicle reads), the
position fix it fused, the command row and the applied action — feeds them to the compiled pipeline
(``agents.export.pipeline_c.CPipeline``) and compares the observations. Read-only: the env is stepped exactly as
without the harness.

The env is made with the pipeline's vehicle and ``sensors=`` configuration. ``compare_episode`` flies one seeded
episode with the Python membership controller (or a fixed action sequence) and reports the largest observation and
action differences; ``closed_loop_episode`` flies the Python plant with the C pipeline and the C controller in the
loop instead, and ``episode_metrics`` summarises an episode for both.
"""

from __future__ import annotations

import ctypes
import math
from typing import Any

import gymnasium as gym
import numpy as np

from agents.export.pipeline_c import CMembership, CPipeline
from baselines.membership import MembershipController
from fin_env.dynamics.packing import I_NU
from fin_env.envs.rows import CMD_DEPTH, CMD_HEADING, CMD_PITCH, CMD_SPEED, CMD_TARGET
from fin_env.sensing.suite import CycleSamples

__all__ = [
    "METRIC_KEYS",
    "agreement",
    "closed_loop_episode",
    "commands_struct",
    "compare_episode",
    "episode_metrics",
    "samples_struct",
]


def _counts(values: np.ndarray, to_counts: Any, from_counts: Any, what: str) -> np.ndarray:
    """Integer counts of sample ``values``, checked to convert back to exactly the same values."""
    counts = np.rint(to_counts(values))
    back = from_counts(counts)
    if not np.array_equal(back, values):
        raise ValueError(f"{what} samples are not whole ADC counts (max deviation {np.max(np.abs(back - values))})")
    return counts.astype(np.int64)


def samples_struct(cp: CPipeline, samples: CycleSamples, fix: tuple[float, float] | None) -> ctypes.Structure:
    """The ``fin_samples`` of one cycle of the Python sensor suite (and the fix the INS fused at its end, if any)."""
    s = cp.Samples()
    h = cp.header_constants
    lsb, k, d_lsb, zero = h["accel_lsb"], h["gyro_k"], h["depth_lsb"], h["depth_zero"]
    acc = _counts(samples.accel_m_s2, lambda v: v / lsb, lambda c: lsb * c, "accelerometer")
    gyro = _counts(
        samples.rate_rad_s,
        lambda v: np.sign(v) * np.sqrt(np.abs(v) / k),
        lambda c: k * c * np.abs(c),
        "gyro",
    )
    depth = _counts(samples.depth_m, lambda v: v / d_lsb + zero, lambda c: d_lsb * (c - zero), "depth")
    for j in range(cp.n_samples):
        for c in range(3):
            s.accel_counts[j][c] = int(acc[j, c])
        for c in range(2):
            s.gyro_counts[j][c] = int(gyro[j, c])
        s.depth_counts[j] = int(depth[j])
    for i in range(1, cp.n_compass + 1):  # update i is the heading of the first sample that holds it
        held = np.flatnonzero(cp.compass_hold == i)
        if held.size == 0:
            raise ValueError(f"compass update {i} is held by no sample: the harness cannot read it back")
        s.compass_rad[i - 1] = float(samples.heading_rad[held[0]])
    s.has_fix = 0 if fix is None else 1
    if fix is not None:
        s.fix_north_m, s.fix_east_m = fix
    return s


def commands_struct(
    cp: CPipeline, cmd_row: np.ndarray, previous: np.ndarray, actuated: np.ndarray | None = None
) -> ctypes.Structure:
    """The ``fin_commands`` of a command row (``fin_env.envs.rows`` ``CMD_*``) and the applied action.

    ``actuated`` is the command the fins ran (default: the applied action).
    """
    c = cp.Commands()
    c.speed_mps, c.heading_rad, c.pitch_rad = (float(cmd_row[i]) for i in (CMD_SPEED, CMD_HEADING, CMD_PITCH))
    c.has_depth = 0 if math.isnan(cmd_row[CMD_DEPTH]) else 1
    c.depth_m = 0.0 if not c.has_depth else float(cmd_row[CMD_DEPTH])
    c.has_target = 0 if math.isnan(cmd_row[CMD_TARGET]) else 1
    for i in range(3):
        c.target_ned_m[i] = float(cmd_row[CMD_TARGET + i]) if c.has_target else 0.0
    ran = previous if actuated is None else actuated
    for f in range(cp.n_fins):
        c.previous[f].thrust, c.previous[f].lift, c.previous[f].bias = (float(v) for v in previous[3 * f : 3 * f + 3])
        c.actuated[f].thrust, c.actuated[f].lift, c.actuated[f].bias = (float(v) for v in ran[3 * f : 3 * f + 3])
    return c


class _Tap:
    """What the Python env's INS used in its last cycle, read off the env after ``reset``/``step``."""

    def __init__(self, env: gym.Env[Any, Any], cp: CPipeline) -> None:
        self.base: Any = env.unwrapped
        self.cp = cp
        self.fixes = 0
        self.first = True

    def start(self) -> None:
        base = self.base
        self.fixes = int(base._ins.navigation.fix_count[0])
        self.first = True
        scale = float(base.active_degradation.sensor_noise_scale)
        if scale != self.cp.noise_scale:
            raise ValueError(
                f"the episode's sensor-noise scale is {scale}, the C pipeline was built for {self.cp.noise_scale}: "
                "build it with CPipeline.build(..., noise_scale=...) of the episode"
            )
        self.cp.reset(np.asarray(base.plant.position_ned_m), float(base.plant.state[I_NU]))

    def observe(self) -> np.ndarray:
        """The C observation of the cycle the env just ran."""
        return self.cp.observe(*self.inputs())

    def inputs(self) -> tuple[ctypes.Structure, ctypes.Structure]:
        """The ``fin_samples`` and ``fin_commands`` of the cycle the env just ran."""
        base = self.base
        nav = base._ins.navigation
        fix = None
        if int(nav.fix_count[0]) > self.fixes:  # the row fused fix k = the previous count: true + σ·noise
            k, sigma = self.fixes, float(nav.dr[2])
            state = base.plant.state
            fix = (float(state[0] + sigma * nav.fix_noise[0, k, 0]), float(state[1] + sigma * nav.fix_noise[0, k, 1]))
            self.fixes = int(nav.fix_count[0])
        samples = samples_struct(self.cp, base._ins.last_samples, fix)
        actuated = base._prev_action if self.first else self._actuated()
        self.first = False
        return samples, commands_struct(self.cp, base._cmd_row, base._prev_action, actuated)

    def _actuated(self) -> np.ndarray:
        """The command the fins ran in the step just taken (``FinUUVEnv.step``'s, after stuck fins and delay)."""
        return np.array(self.base._command)


def episode_metrics(infos: list[dict[str, Any]], rewards: list[float]) -> dict[str, float]:
    """Success, return and the tracking metrics of ``agents.evaluation.evaluate`` for one episode."""
    return {
        "success": float(bool(infos[-1].get("is_success", False))),
        "return": float(np.sum(rewards)),
        "mean_heading_error_deg": float(np.mean([abs(i["heading_error_deg"]) for i in infos])),
        "mean_speed_error_mps": float(np.mean([abs(i["speed_error_mps"]) for i in infos])),
        "max_attitude_deg": float(np.max([max(abs(i["true_roll_deg"]), abs(i["true_pitch_deg"])) for i in infos])),
        "length": float(len(infos)),
    }


def compare_episode(
    env_id: str,
    seed: int,
    cp: CPipeline,
    degradation: Any = None,
    max_steps: int | None = None,
    actions: np.ndarray | None = None,
    options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One seeded episode flown by the Python membership controller (or ``actions``), the C code alongside.

    Returns:
        ``max_obs_diff`` (over every step and slot, the pre-launch observation included), ``max_action_diff``
        (C controller vs Python controller on the Python observation), ``steps``, the per-step ``obs_diff``, the
        last C observation (``last_c_obs``), the last commanded speed and the Python episode's ``metrics``.
    """
    env = gym.make(env_id, vehicle=cp.vehicle, sensors=cp.sensors, degradation=degradation)
    tap = _Tap(env, cp)
    controller = MembershipController(tap.base.vehicle)
    cm = CMembership(cp)
    obs, _ = env.reset(seed=seed, options=options)
    tap.start()
    c_obs = tap.observe()
    obs_diff = [float(np.max(np.abs(c_obs - obs)))]
    action_diff: list[float] = []
    infos: list[dict[str, Any]] = []
    rewards: list[float] = []
    step = 0
    while True:
        py_action, _ = controller.predict(obs, episode_start=np.array([step == 0]))
        c_action = cm.step(obs)
        action_diff.append(float(np.max(np.abs(c_action - py_action))))
        action = py_action if actions is None else actions[step]
        obs, reward, terminated, truncated, info = env.step(action)
        step += 1
        infos.append(info)
        rewards.append(float(reward))
        if "termination_reason" not in info or info["termination_reason"] == "success":  # a failed step has no INS
            c_obs = tap.observe()
            obs_diff.append(float(np.max(np.abs(c_obs - obs))))
        if terminated or truncated or (max_steps is not None and step >= max_steps):
            break
    env.close()
    return {
        "max_obs_diff": max(obs_diff),
        "max_action_diff": max(action_diff),
        "steps": step,
        "obs_diff": obs_diff,
        "last_c_obs": c_obs,
        "speed_command": float(tap.base._cmd_row[CMD_SPEED]),
        "metrics": episode_metrics(infos, rewards),
    }


def closed_loop_episode(env_id: str, seed: int, cp: CPipeline, degradation: Any = None) -> dict[str, float]:
    """One seeded episode of the Python plant flown by the C pipeline and the C membership controller; its metrics.

    Every cycle is one ``fin_membership_cycle`` call (pipeline then controller, what the vehicle runs). The env still
    builds its own observation (ignored here): the controller sees only the C pipeline's.
    """
    env = gym.make(env_id, vehicle=cp.vehicle, sensors=cp.sensors, degradation=degradation)
    tap = _Tap(env, cp)
    cm = CMembership(cp)
    env.reset(seed=seed)
    tap.start()
    infos: list[dict[str, Any]] = []
    rewards: list[float] = []
    while True:
        _, reward, terminated, truncated, info = env.step(cm.cycle(*tap.inputs()))
        infos.append(info)
        rewards.append(float(reward))
        if terminated or truncated:
            break
    env.close()
    return episode_metrics(infos, rewards)


METRIC_KEYS = ("mean_heading_error_deg", "mean_speed_error_mps", "max_attitude_deg", "return", "length")


def agreement(
    env_id: str, cp: CPipeline, seeds: range | list[int], degradation: Any = None, max_steps: int | None = None
) -> dict[str, Any]:
    """The README's agreement row for one task and degradation over ``seeds``.

    Returns:
        ``episodes``, ``steps``, the largest observation and action differences over every step (``max_obs_diff``,
        ``max_action_diff``), and ``closed_loop_equal``: the number of episodes whose closed-loop run (C pipeline
        and controller) has the Python run's success and ``METRIC_KEYS`` to three decimals.
    """
    row: dict[str, Any] = {"episodes": 0, "steps": 0, "max_obs_diff": 0.0, "max_action_diff": 0.0}
    row["closed_loop_equal"] = 0
    for seed in seeds:
        r = compare_episode(env_id, seed, cp, degradation=degradation, max_steps=max_steps)
        row["episodes"] += 1
        row["steps"] += r["steps"]
        row["max_obs_diff"] = max(row["max_obs_diff"], r["max_obs_diff"])
        row["max_action_diff"] = max(row["max_action_diff"], r["max_action_diff"])
        if max_steps is None:
            c, p = closed_loop_episode(env_id, seed, cp, degradation=degradation), r["metrics"]
            same = c["success"] == p["success"] and all(round(c[k], 3) == round(p[k], 3) for k in METRIC_KEYS)
            row["closed_loop_equal"] += int(same)
    return row
