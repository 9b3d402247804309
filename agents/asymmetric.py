"""An asymmetric actor-critic: a critic that sees the episode's degradation, an actor that does not.

Trained on faults, an episode's return is set mostly by its fault, which the vehicle's observation does not show:
a critic that cannot see it predicts the fault-averaged return, and the advantages it gives PPO carry the fault
draw as noise. With ``ResidualVecEnv(critic_degradation=True)`` the learner's observation ends in
``critic_width(n_fins)`` values describing the episode's degradation (``degradation_features``, from
``info["degradation"]``); ``AsymmetricPolicy`` lets its value function read them and its actor not (the actor's
features have them zeroed). The deployed policy is the actor alone, so ``ResidualPolicy`` fills those values with
zeros: a deployed asymmetric policy needs nothing the vehicle does not have.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

__all__ = ["PER_FIN", "AsymmetricPolicy", "ActorView", "critic_width", "degradation_features", "with_critic_zeros"]

PER_FIN = 3  # efficiency, stuck flag, bias offset
SCALARS = ("delay_cycles", "sensor_noise_scale", "drag_scale", "mass_scale", "buoyancy_offset_n")
BIAS_SCALE_DEG = 20.0  # bias offsets in units of the training range's ±20°
TENTHS = 0.1  # current components (m/s) and the buoyancy offset (N) in tenths


def critic_width(n_fins: int) -> int:
    """How many critic-only values describe a degradation of a vehicle with ``n_fins`` fins."""
    return PER_FIN * n_fins + len(SCALARS) + 3


def degradation_features(degradation: dict[str, Any]) -> np.ndarray:
    """The critic's description (float32) of one episode's degradation, as ``info["degradation"]`` reports it.

    Per fin, in the vehicle's order: thrust efficiency, stuck (1) or not (0), bias offset / 20°; then the actuator
    delay in cycles, the sensor-noise, drag and mass scales, the buoyancy offset / 0.1 N and the water current's NED
    components / 0.1 m/s. A nominal episode gives (1, 0, 0, …, 0, 1, 1, 1, 0, 0, 0, 0).
    """
    fins = [key.removeprefix("efficiency_") for key in degradation if key.startswith("efficiency_")]
    stuck = set(degradation["stuck_fins"])
    per_fin = [
        (
            float(degradation[f"efficiency_{fin}"]),
            float(fin in stuck),
            degradation[f"bias_offset_deg_{fin}"] / BIAS_SCALE_DEG,
        )
        for fin in fins
    ]
    scalars = [float(degradation[key]) for key in SCALARS]
    scalars[SCALARS.index("buoyancy_offset_n")] /= TENTHS
    current = [float(c) / TENTHS for c in degradation["current_ned_mps"]]
    out = np.array([v for triple in per_fin for v in triple] + scalars + current, dtype=np.float32)
    if not np.isfinite(out).all():
        raise ValueError(f"degradation {degradation!r} has a value that is not finite")
    return out


def with_critic_zeros(model: Any, obs: np.ndarray) -> np.ndarray:
    """A batch of the vehicle's observations as ``model`` takes them (an asymmetric one: with its critic's zeros).

    An ``AsymmetricPolicy``'s critic-only values are appended as zeros, which its actor ignores; any other model's
    observations are returned unchanged.
    """
    hidden = getattr(getattr(model, "policy", None), "critic_features", 0)
    if not hidden:
        return obs
    return np.concatenate([obs, np.zeros((len(obs), hidden), np.float32)], axis=1)


class ActorView(BaseFeaturesExtractor):
    """The actor's features: the flattened observation with its last ``hidden`` values set to zero."""

    def __init__(self, observation_space: gym.spaces.Box, hidden: int) -> None:
        width = int(np.prod(observation_space.shape))
        super().__init__(observation_space, width)
        if not 0 < hidden < width:
            raise ValueError(f"ActorView: hidden = {hidden!r} must be in (0, {width}) for an observation of {width}")
        self.hidden = int(hidden)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """The observations, flattened, with the critic-only values zeroed."""
        flat = th.flatten(observations, start_dim=1)
        return th.cat([flat[:, : -self.hidden], th.zeros_like(flat[:, -self.hidden :])], dim=1)


class AsymmetricPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` whose actor does not see the observation's last ``critic_features`` values.

    The actor and critic have their own feature extractors (``share_features_extractor`` is False): the critic's is
    the plain flattening, the actor's an ``ActorView`` that zeroes the critic-only values, so no actor weight ever
    gets a gradient from them and the deployed actor's action does not depend on what fills them. rl-zoo3 form:
    ``policy: agents.asymmetric.AsymmetricPolicy`` with ``policy_kwargs: {critic_features: N, ...}``, N being
    ``critic_width`` of the vehicle (the trainer checks it against the residual wrapper's).

    Args:
        critic_features: how many trailing observation values are the critic's alone (> 0).
        **kwargs: ``ActorCriticPolicy``'s (``share_features_extractor`` may only be False).
    """

    def __init__(
        self,
        observation_space: gym.spaces.Space[Any],
        action_space: gym.spaces.Space[Any],
        lr_schedule: Any,
        critic_features: int = 0,
        **kwargs: Any,
    ) -> None:
        if kwargs.get("share_features_extractor", False):
            raise ValueError("AsymmetricPolicy: share_features_extractor must be False (the actor has its own view)")
        if isinstance(critic_features, bool) or not isinstance(critic_features, int) or critic_features <= 0:
            raise ValueError(f"AsymmetricPolicy: critic_features = {critic_features!r} must be an integer > 0")
        kwargs["share_features_extractor"] = False
        self.critic_features = critic_features
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
        assert isinstance(observation_space, gym.spaces.Box)
        self.pi_features_extractor = self.features_extractor = ActorView(observation_space, critic_features)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["critic_features"] = self.critic_features
        return data
