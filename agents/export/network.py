"""A trained policy's network as plain arrays: the one description the ONNX and C exporters both read.

``extract_network`` reads an SB3 PPO or SAC ``MlpPolicy`` (and a ``ResidualPolicy`` around one) into a
``PolicyNetwork``: the VecNormalize observation statistics, the dense layers with their activations, how the output
becomes an action (PPO: the Gaussian mean clipped to the action space; SAC: ``tanh`` then scaled to it) and, for a
residual policy, its scale. ``reference_action`` computes the action the way SB3 does (``model.predict`` on
``VecNormalize.normalize_obs``), the oracle every exported form is checked against.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from gymnasium import spaces

from fin_env.config import ConfigError

if TYPE_CHECKING:
    from agents.residual import Residual

__all__ = ["Dense", "PolicyNetwork", "extract_network", "reference_action", "residual_controller", "unwrap_residual"]

Activation = Literal["tanh", "relu", "identity"]


@dataclass(frozen=True)
class Dense:
    """One fully connected layer, ``activation(weight @ x + bias)``; ``weight`` is (outputs, inputs) float32."""

    weight: np.ndarray
    bias: np.ndarray
    activation: Activation

    @property
    def macs(self) -> int:
        """Multiply-accumulates of one pass."""
        return int(self.weight.size)


@dataclass(frozen=True)
class PolicyNetwork:
    """Raw observation in, fin command out, as arrays (see the module docstring).

    ``normalised = clip((obs - obs_mean) * obs_inv_std, -obs_clip, obs_clip)``; the layers map it to ``y``; the
    action is ``clip(y, low, high)`` or, with ``squash``, ``low + (tanh(y) + 1) / 2 * (high - low)``; a residual
    policy's command is ``clip(controller_action + residual_scale * shrink(action), -1, 1)``, where ``shrink`` is
    the residual's dead zone (``agents.residual.Residual``: |a| ≤ d gives 0, beyond it (|a| − d)/(1 − d), signed).
    """

    obs_mean: np.ndarray
    obs_inv_std: np.ndarray
    obs_clip: float
    layers: tuple[Dense, ...]
    action_low: np.ndarray
    action_high: np.ndarray
    squash: bool
    residual_scale: float | None = None
    residual_deadzone: float = 0.0
    env_id: str | None = None
    source: str = ""
    algo: str = "ppo"
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def obs_dim(self) -> int:
        """Length of the raw observation."""
        return int(self.obs_mean.size)

    @property
    def act_dim(self) -> int:
        """Length of the fin command."""
        return int(self.action_low.size)

    @property
    def macs(self) -> int:
        """Multiply-accumulates of the dense layers per step."""
        return sum(layer.macs for layer in self.layers)

    @property
    def parameters(self) -> int:
        """Weights and biases of the dense layers."""
        return sum(layer.weight.size + layer.bias.size for layer in self.layers)

    @property
    def max_width(self) -> int:
        """The widest layer input or output (the activation buffers' length)."""
        return max(max(layer.weight.shape) for layer in self.layers)

    def forward(self, obs: np.ndarray, controller_action: np.ndarray | None = None) -> np.ndarray:
        """The action in float32 NumPy (the exporters' arithmetic; checked against ``reference_action``)."""
        x = np.asarray(obs, dtype=np.float32)
        x = np.clip((x - self.obs_mean) * self.obs_inv_std, -self.obs_clip, self.obs_clip)
        for layer in self.layers:
            x = x @ layer.weight.T + layer.bias
            x = np.tanh(x) if layer.activation == "tanh" else np.maximum(x, 0) if layer.activation == "relu" else x
        if self.squash:
            x = self.action_low + (np.tanh(x) + 1.0) * 0.5 * (self.action_high - self.action_low)
        else:
            x = np.clip(x, self.action_low, self.action_high)
        if self.residual_scale is not None:
            if controller_action is None:
                raise ValueError("a residual policy needs the controller's action")
            x = np.clip(
                np.asarray(controller_action, np.float32) + np.float32(self.residual_scale) * self.shrink(x), -1.0, 1.0
            )
        return np.asarray(x, dtype=np.float32)

    def shrink(self, action: np.ndarray) -> np.ndarray:
        """The residual's dead zone on the learner's action (``agents.residual.shrink``)."""
        from agents.residual import shrink

        return shrink(action, self.residual_deadzone)


def _dense_stack(modules: Any, head: Any, source: str) -> tuple[Dense, ...]:
    """Linear/activation modules then the output Linear, as ``Dense`` layers."""
    import torch.nn as nn

    names: dict[type, Activation] = {nn.Tanh: "tanh", nn.ReLU: "relu"}
    layers: list[Dense] = []
    pending: nn.Linear | None = None
    for module in [*modules, head]:
        if isinstance(module, nn.Linear):
            if pending is not None:
                layers.append(_dense(pending, "identity"))
            pending = module
        elif type(module) in names and pending is not None:
            layers.append(_dense(pending, names[type(module)]))
            pending = None
        else:
            raise ConfigError(f"{source}: layer {type(module).__name__} cannot be exported (Linear, Tanh, ReLU only)")
    if pending is not None:
        layers.append(_dense(pending, "identity"))
    return tuple(layers)


def _dense(linear: Any, activation: Activation) -> Dense:
    weight = linear.weight.detach().cpu().numpy().astype(np.float32)
    bias = linear.bias.detach().cpu().numpy().astype(np.float32)
    return Dense(weight, bias, activation)


def unwrap_residual(policy: Any) -> tuple[Any, Residual | None, str | None]:
    """``(SB3 model, residual shape or None, env ID or None)`` of a loaded policy.

    Raises:
        ConfigError: a common-mode residual (one correction for every fin), one with an observation history or
            with a fault gate, which the exporters do not lay out.
    """
    from agents.residual import ResidualPolicy

    if isinstance(policy, ResidualPolicy):
        if policy.residual.common_mode:
            raise ConfigError("a common-mode residual cannot be exported yet (its one triple is spread over the fins)")
        if policy.residual.history:
            raise ConfigError(
                f"a residual with a history of {policy.residual.history} observations cannot be exported yet (the "
                "exported pipeline keeps no memory of earlier observations)"
            )
        if policy.gate is not None:
            raise ConfigError(
                "a residual with a fault gate cannot be exported yet (the exported pipeline keeps no running "
                "statistics of the episode); export the policy without its gate (drop `gate:` from its residual file)"
            )
        return policy.model, policy.residual, policy.env_id
    return policy, None, None


def extract_network(policy: Any, source: str = "") -> PolicyNetwork:
    """The ``PolicyNetwork`` of a loaded SB3 PPO/SAC model or a ``ResidualPolicy`` around one.

    An asymmetric actor-critic's actor (``agents.asymmetric.ActorView``) is exported on the vehicle's observation
    alone: the critic-only values it zeroes are dropped with the weights that would read them.

    Raises:
        ConfigError: a policy that is not an MLP over a flat Box observation (what fin-env trains), or gSDE.
    """
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.torch_layers import FlattenExtractor

    from agents.asymmetric import ActorView

    model, shape, env_id = unwrap_residual(policy)
    if getattr(getattr(model, "policy", None), "lstm_actor", None) is not None:
        raise ConfigError(
            f"{source}: a recurrent policy ({type(model).__name__}) cannot be exported yet (the exported network is a "
            "feed-forward MLP, with no LSTM state from cycle to cycle)"
        )
    if not isinstance(model, PPO | SAC):
        raise ConfigError(f"{source}: a {type(model).__name__} has no network to export (PPO or SAC only)")
    obs_space, act_space = model.observation_space, model.action_space
    if not isinstance(obs_space, spaces.Box) or not isinstance(act_space, spaces.Box):
        raise ConfigError(f"{source}: only Box observations and actions can be exported")
    if len(obs_space.shape) != 1 or len(act_space.shape) != 1:
        raise ConfigError(f"{source}: only flat Box observations and actions can be exported")
    if getattr(model, "use_sde", False):
        raise ConfigError(f"{source}: a gSDE policy cannot be exported (its deterministic action is not an MLP's)")
    if isinstance(model, PPO):
        net = model.policy
        extractor, modules, head, squash = (
            net.pi_features_extractor,
            net.mlp_extractor.policy_net,
            net.action_net,
            False,
        )
    else:
        actor = model.policy.actor
        extractor, modules, head, squash = actor.features_extractor, actor.latent_pi, actor.mu, True
    if not isinstance(extractor, FlattenExtractor | ActorView):
        raise ConfigError(f"{source}: features extractor {type(extractor).__name__} cannot be exported")
    n = int(obs_space.shape[0]) - (extractor.hidden if isinstance(extractor, ActorView) else 0)
    mean, inv_std, clip = np.zeros(n, np.float32), np.ones(n, np.float32), float(np.inf)
    stats = getattr(model, "vec_normalize", None)
    if stats is not None and stats.norm_obs:
        mean = np.asarray(stats.obs_rms.mean[:n], np.float64).astype(np.float32)
        inv_std = (1.0 / np.sqrt(np.asarray(stats.obs_rms.var[:n], np.float64) + stats.epsilon)).astype(np.float32)
        clip = float(stats.clip_obs)
    first, *rest = _dense_stack(list(modules), head, source)
    return PolicyNetwork(
        obs_mean=mean,
        obs_inv_std=inv_std,
        obs_clip=clip,
        layers=(Dense(np.ascontiguousarray(first.weight[:, :n]), first.bias, first.activation), *rest),
        action_low=np.asarray(act_space.low, np.float32),
        action_high=np.asarray(act_space.high, np.float32),
        squash=squash,
        residual_scale=None if shape is None else float(shape.scale),
        residual_deadzone=0.0 if shape is None else float(shape.deadzone),
        env_id=env_id,
        source=source,
        algo="sac" if squash else "ppo",
    )


def reference_action(policy: Any, obs: np.ndarray, controller_action: np.ndarray | None = None) -> np.ndarray:
    """SB3's own deterministic action for raw ``obs`` (a residual one composed with ``controller_action``)."""
    from agents.asymmetric import with_critic_zeros

    model, shape, _ = unwrap_residual(policy)
    batch = with_critic_zeros(model, np.atleast_2d(np.asarray(obs, dtype=np.float32)))
    stats = getattr(model, "vec_normalize", None)
    action, _ = model.predict(stats.normalize_obs(batch) if stats is not None else batch, deterministic=True)
    if shape is not None:
        if controller_action is None:
            raise ValueError("a residual policy needs the controller's action")
        action = shape.command(np.atleast_2d(np.asarray(controller_action, np.float32)), action)
    out = np.asarray(action, dtype=np.float32)
    return out[0] if np.ndim(obs) == 1 else out


def residual_controller(env_id: str, where: Any, vehicle: Any = None) -> Any:
    """A fresh ``MembershipController`` for an exported residual policy: of ``vehicle``, else ``env_id``'s default."""
    from baselines.membership import MembershipController
    from fin_env.config import load_vehicle
    from fin_env.envs import default_vehicle

    if vehicle is None:
        if not env_id:
            raise ConfigError(f"{where}: a residual export that does not name its env (the controller's vehicle)")
        vehicle = load_vehicle(default_vehicle(env_id))
    return MembershipController(vehicle)
