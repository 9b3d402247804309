"""Training-only tracking terms: the benchmark's heading and speed errors priced on a scale of the trainer's choosing.

The robustness grid judges a policy by its true heading and speed errors (``agents.acceptance``: RMS and mean
absolute, against limits of 5 % of the controller's), where a task's own reward prices them on its documentation's
scales (Hover has no speed term at all, and its heading term is −w·min((e_ψ/5°)², 4)). ``TrackingTerms`` adds

    −heading_weight·min((e_ψ / heading_scale_deg)², 4) − speed_weight·min((e_u / speed_scale_mps)², 4)

(the tasks' own ``fin_env.envs.rewards.bounded_square``) to each step's reward, from the step's
``info["heading_error_deg"]`` and ``info["speed_error_mps"]`` (the true errors every FinUUV env reports). It wraps one
env (rl-zoo3 form, which needs ``--vec-env dummy`` or a task without a native vector env): ``env_wrapper:
[agents.shaping.TrackingTerms: {speed_weight: 1.0}]``. The env's own reward, its terms in the info and its version are
unchanged, so evaluation and the grid do not see it.
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym

from fin_env.config import ConfigError
from fin_env.envs.rewards import bounded_square

__all__ = ["TrackingTerms"]


def _check(name: str, value: float, positive: bool) -> float:
    value = float(value)
    if not (math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)):
        allowed = "a finite number > 0" if positive else "a finite number ≥ 0"
        raise ConfigError(f"TrackingTerms {name} = {value!r}: must be {allowed}")
    return value


class TrackingTerms(gym.Wrapper[Any, Any, Any, Any]):
    """Add the heading and speed tracking terms (module docstring) to the wrapped env's reward.

    Args:
        env: a FinUUV env (its step info carries ``heading_error_deg`` and ``speed_error_mps``).
        heading_weight: w of the heading term (≥ 0; 0 leaves heading to the env's reward).
        heading_scale_deg: the heading error that costs w (> 0, degrees).
        speed_weight: w of the speed term (≥ 0).
        speed_scale_mps: the speed error that costs w (> 0, m/s).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        heading_weight: float = 0.0,
        heading_scale_deg: float = 1.0,
        speed_weight: float = 0.0,
        speed_scale_mps: float = 0.05,
    ) -> None:
        super().__init__(env)
        self.heading_weight = _check("heading_weight", heading_weight, positive=False)
        self.heading_scale_deg = _check("heading_scale_deg", heading_scale_deg, positive=True)
        self.speed_weight = _check("speed_weight", speed_weight, positive=False)
        self.speed_scale_mps = _check("speed_scale_mps", speed_scale_mps, positive=True)

    def terms(self, info: dict[str, Any]) -> tuple[float, float]:
        """The heading and speed terms (each ≤ 0) of a step's ``info``; a step without the errors costs nothing."""
        heading = bounded_square(float(info.get("heading_error_deg", 0.0)), self.heading_scale_deg)
        speed = bounded_square(float(info.get("speed_error_mps", 0.0)), self.speed_scale_mps)
        return -self.heading_weight * heading, -self.speed_weight * speed

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """The env's step with the tracking terms added to its reward."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        heading, speed = self.terms(info)
        return obs, float(reward) + heading + speed, terminated, truncated, info
