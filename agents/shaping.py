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

import copy
import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from baselines.membership import MembershipController
from fin_env.config import ConfigError
from fin_env.envs.rewards import bounded_square

__all__ = ["PairedTerms", "TrackingTerms"]


def _check(owner: str, name: str, value: float, positive: bool) -> float:
    value = float(value)
    if not (math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)):
        allowed = "a finite number > 0" if positive else "a finite number ≥ 0"
        raise ConfigError(f"{owner} {name} = {value!r}: must be {allowed}")
    return value


class _Weighted(gym.Wrapper[Any, Any, Any, Any]):
    """A shaping wrapper's heading and speed weights (≥ 0) and scales (> 0), checked with the wrapper's name."""

    def __init__(
        self,
        env: gym.Env[Any, Any],
        heading_weight: float = 0.0,
        heading_scale_deg: float = 1.0,
        speed_weight: float = 0.0,
        speed_scale_mps: float = 0.05,
    ) -> None:
        super().__init__(env)
        owner = type(self).__name__
        self.heading_weight = _check(owner, "heading_weight", heading_weight, positive=False)
        self.heading_scale_deg = _check(owner, "heading_scale_deg", heading_scale_deg, positive=True)
        self.speed_weight = _check(owner, "speed_weight", speed_weight, positive=False)
        self.speed_scale_mps = _check(owner, "speed_scale_mps", speed_scale_mps, positive=True)


class TrackingTerms(_Weighted):
    """Add the heading and speed tracking terms (module docstring) to the wrapped env's reward.

    Args:
        env: a FinUUV env (its step info carries ``heading_error_deg`` and ``speed_error_mps``).
        heading_weight: w of the heading term (≥ 0; 0 leaves heading to the env's reward).
        heading_scale_deg: the heading error that costs w (> 0, degrees).
        speed_weight: w of the speed term (≥ 0).
        speed_scale_mps: the speed error that costs w (> 0, m/s).
    """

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


class PairedTerms(_Weighted):
    """Price, each step, how much worse the learner tracks than the paper's controller on the same episode.

    The robustness grid asks a policy to be no worse than the controller in every cell, where the training reward
    averages over a fault mixture: a learner that gains on a weak fin may lose a little under currents or noise and
    still raise its return. This wrapper flies a shadow copy of the episode (``get_state`` / ``set_state`` at each
    reset, so the same degradation, start and random streams) with the membership controller alone, and adds

        −heading_weight·max(0, |e_ψ| − |e_ψ,c|)/heading_scale_deg − speed_weight·max(0, |e_u| − |e_u,c|)/speed_scale_mps

    to each step's reward (e: the learner's true errors, e_c the controller's at the same step), and −failure_weight
    at the step where the learner loses its success while the controller still holds its own. Being better earns
    nothing here (the task's reward pays for it); being worse costs, so where a correction does not pay reliably the
    learner is pushed back to the controller's commands. The shadow stops at its own termination. Training only: the
    env's reward terms, info and version are unchanged. rl-zoo3 form: ``env_wrapper: [agents.shaping.PairedTerms:
    {heading_weight: 1.0}]`` (a task without a native vector env, or ``--vec-env dummy``).

    Args:
        env: a FinUUV env (raw observations: the controller reads them).
        heading_weight, heading_scale_deg: the cost of heading error in excess of the controller's (≥ 0; > 0 degrees).
        speed_weight, speed_scale_mps: the same for speed (≥ 0; > 0 m/s).
        failure_weight: the cost of losing success where the controller keeps it (≥ 0).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        heading_weight: float = 1.0,
        heading_scale_deg: float = 1.0,
        speed_weight: float = 0.0,
        speed_scale_mps: float = 0.01,
        failure_weight: float = 0.0,
    ) -> None:
        super().__init__(env, heading_weight, heading_scale_deg, speed_weight, speed_scale_mps)
        self.failure_weight = _check("PairedTerms", "failure_weight", failure_weight, positive=False)
        self.controller = MembershipController(env.unwrapped.vehicle)  # type: ignore[attr-defined]
        self._shadow: Any = None
        self._shadow_obs = np.zeros(0, dtype=np.float32)
        self._alive = False
        self._start = True
        self._succeeding = True  # the learner still succeeding at the last step

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the env and start the shadow on the same episode."""
        obs, info = self.env.reset(**kwargs)
        state = self.env.unwrapped.get_state()  # type: ignore[attr-defined]
        if self._shadow is None:
            self._shadow = copy.deepcopy(self.env.unwrapped)
        self._shadow.set_state(state)
        self._shadow_obs = np.asarray(obs, dtype=np.float32).copy()
        self._alive, self._start, self._succeeding = True, True, True
        return obs, info

    def excess(self, info: dict[str, Any], shadow: dict[str, Any]) -> float:
        """The step's cost (≤ 0) of the learner's errors in ``info`` over the controller's in ``shadow``."""
        heading = abs(float(info["heading_error_deg"])) - abs(float(shadow["heading_error_deg"]))
        speed = abs(float(info["speed_error_mps"])) - abs(float(shadow["speed_error_mps"]))
        return -(
            self.heading_weight * max(heading, 0.0) / self.heading_scale_deg
            + self.speed_weight * max(speed, 0.0) / self.speed_scale_mps
        )

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """The env's step, its reward less the excess over the shadow controller's step."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if not self._alive:
            return obs, reward, terminated, truncated, info
        base, _ = self.controller.predict(self._shadow_obs[None], episode_start=np.array([self._start]))
        self._start = False
        self._shadow_obs, _, shadow_done, _, shadow = self._shadow.step(base[0])
        cost = self.excess(info, shadow)
        succeeding = bool(info.get("is_success", True))
        if self._succeeding and not succeeding and shadow.get("is_success", True):
            cost -= self.failure_weight
        self._succeeding = succeeding
        self._alive = not shadow_done
        info["reward_paired"] = cost
        return obs, float(reward) + cost, terminated, truncated, info
