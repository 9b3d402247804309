"""The Gymnasium-style Markdown docstring of every task, with the sections all tasks share written once."""

from __future__ import annotations

from fin_env.envs.rewards import SHARED_REWARD_WEIGHTS

__all__ = ["task_docstring"]

_ACTION = """## Action Space

`Box(-1, 1, (3·n_fins,), float32)`, per fin in the vehicle's fin order (two-fin: left, right; four-fin:
front_left, front_right, rear_left, rear_right):

| Num     | Action                                                      | Min | Max |
|---------|-------------------------------------------------------------|-----|-----|
| 3i      | signed thrust membership (> 0 max-thrust set, < 0 reverse)  | -1  | 1   |
| 3i + 1  | signed lift membership (> 0 up-lift set, < 0 down-lift)     | -1  | 1   |
| 3i + 2  | fin rotation bias, × `bias_limit_deg` (30°)                  | -1  | 1   |

Out-of-range values are clipped to [-1, 1]; NaN/inf or a wrong shape raises `ValueError`. With
`action_mode="discrete"`: `MultiDiscrete([5, 5] * n_fins)`, per fin a kinematics set (max thrust, up-lift,
down-lift, reverse, idle) at full membership and a bias bin (−30°, −15°, 0, 15°, 30°).
"""

_OBSERVATION = """## Observation Space

`Box(-1000, 1000, (20 + 3·n_fins,), float32)`, slots named by `fin_env.envs.spaces.Obs`:

| Num   | Observation                                         | Unit   |
|-------|-----------------------------------------------------|--------|
| 0–1   | roll φ̂, pitch θ̂ (attitude EKF)                     | rad    |
| 2–3   | sin, cos of the heading error ψ_d − ψ (compass)      | -      |
| 4–6   | p̂, q̂ (gyro, cycle mean), r̂ (compass derivative)    | rad/s  |
| 7–8   | depth error d_d − d (0 if not held), depth rate      | m, m/s |
| 9–10  | speed error u_d − û, speed û (dead reckoning)        | m/s    |
| 11–13 | cycle-averaged body specific force                   | m/s²   |
| 14    | pitch command θ_d                                    | rad    |
| 15–17 | position error in body axes (0 if not held)          | m      |
| 18–19 | leaky (10 s) integrals of the heading and speed errors | rad·s, m |
| 20–   | previous (clipped) action                            | -      |

`obs_mode="truth"` fills the same slots from the true state; `"raw_sensors"` replaces the EKF attitude by the
accelerometer tilt of the cycle-averaged specific force.
"""

_ARGUMENTS = """## Arguments

| Argument | Default | Meaning |
|---|---|---|
| `vehicle` | `"{vehicle}"` | built-in name, YAML path or `VehicleConfig` |
| `obs_mode` | `"ekf"` | `"ekf"`, `"truth"` or `"raw_sensors"` |
| `action_mode` | `"continuous"` | or `"discrete"` |
| `degradation` | `None` | degradation / randomisation spec (`fin_env.degradation`), sampled at every reset |
| `sensors` | `None` | sensor and EKF overrides (`fin_env.config.sensing`) |
| `reward_weights` | {weights} | per-term weights |
| `render_mode` | `None` | `"rgb_array"` or `"human"` |

Per episode, `reset(options={{"degradation": [...], ...}})` overrides the degradation; persistently,
`env.unwrapped.set_degradation([...])` (SB3: `vec_env.env_method("set_degradation", [...])`).
"""

_EPISODE_END = """## Episode End

Termination: {termination} A physical failure ends the episode with `info["termination_reason"]`: `attitude`
(|φ| or |θ| beyond 60°), `surfaced`, `too_deep` (beyond 10 m) or `numerical`. Truncation: {steps} steps
({seconds:g} s) through `TimeLimit`. `info["is_success"]`: {success}
"""


def task_docstring(
    *,
    description: str,
    rewards: str,
    starting_state: str,
    termination: str,
    success: str,
    max_episode_steps: int,
    vehicle: str,
    weights: dict[str, float],
    history: str = "- v0: initial release.",
) -> str:
    """Assemble a task's Markdown docstring (Description … Version History)."""
    shown = ", ".join(f"{k} {v:g}" for k, v in {**weights, **SHARED_REWARD_WEIGHTS}.items())
    rewards_text = (
        f"{rewards} Every task also has `action_rate` = −w·mean((a_t − a_{{t−1}})²) over the applied (clipped) "
        "actions, a_{−1} = 0 at reset, which smooths fin chatter (weight 0 by default)."
        '\n\nEach named term is reported in `info["reward_<name>"]` and they are summed; they are '
        "computed on the true state. A physical failure costs −10."
    )
    return "\n".join(
        [
            f"## Description\n\n{description}\n",
            _ACTION,
            _OBSERVATION,
            f"## Rewards\n\n{rewards_text}\n",
            f"## Starting State\n\n{starting_state}\n",
            _EPISODE_END.format(
                termination=termination, steps=max_episode_steps, seconds=max_episode_steps * 0.4, success=success
            ),
            _ARGUMENTS.format(vehicle=vehicle, weights=shown),
            f"## Version History\n\n{history}\n",
        ]
    )
