"""Residual policy learning on top of the membership controller.

The learner's action is a correction added to the paper controller's action: ``a = clip(a_controller + scale·a_rl)``.
Training wraps a single environment with ``ResidualActionWrapper`` or any SB3 ``VecEnv`` (the native vector env
included) with ``ResidualVecEnv``, whose one controller runs batched over every vehicle (the controller runs inside the
wrapper on the raw observation; the policy sees the same observation, normalised when ``VecNormalize`` wraps it);
deployment uses ``ResidualPolicy``, a ``PolicyPredictor`` that combines the trained model
with a fresh controller, so it plugs into ``evaluate_policy`` like any other policy. With ``a_rl = 0`` it *is* the
controller, which gives the learner the controller's nominal performance to start from and leaves it free to learn
what the controller lacks (e.g. compensating a weak fin the vehicle's speed estimate does not know about).

A residual can give the learner a memory (``Residual.history``): its observation is the env's followed by the
``history`` observations before it in the episode (``ObservationHistory``; the controller still sees the current one
alone). A fault the current observation cannot show, such as an actuator delay (a command acts cycles after it is
issued), shows in how the vehicle answered the commands of the cycles before.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from agents.asymmetric import critic_width, degradation_features, with_critic_zeros
from agents.gate import FaultGate, GateSwitch
from baselines.membership import MembershipController

__all__ = [
    "MAX_HISTORY",
    "ObservationHistory",
    "Residual",
    "ResidualActionWrapper",
    "ResidualPolicy",
    "ResidualVecEnv",
    "check_scale",
    "residual_space",
    "shrink",
    "spread",
]

FIELDS_PER_FIN = 3  # thrust membership, lift membership, bias: the env's action layout, fin by fin
MAX_HISTORY = 8  # earlier observations a residual's learner may see


def check_scale(scale: float) -> float:
    """The residual's authority, checked: in (0, 2]."""
    if not 0.0 < scale <= 2.0:
        raise ValueError(f"residual scale = {scale!r} must be in (0, 2]")
    return float(scale)


def residual_space(action_space: gym.spaces.Space[Any], common_mode: bool) -> gym.spaces.Box:
    """The learner's action space: the env's, or with ``common_mode`` one (thrust, lift, bias) triple for all fins."""
    if not isinstance(action_space, gym.spaces.Box):
        raise TypeError(f"a residual needs a continuous (Box) action space, got {action_space}")
    if not common_mode:
        return action_space
    return gym.spaces.Box(-1.0, 1.0, shape=(FIELDS_PER_FIN,), dtype=np.float32)


def shrink(action: np.ndarray, deadzone: float) -> np.ndarray:
    """The dead zone on a learner's action (float32): |a| ≤ deadzone gives 0, beyond it (|a| − d)/(1 − d), signed."""
    if deadzone == 0.0:
        return action
    return (np.sign(action) * np.maximum(np.abs(action) - deadzone, 0.0) / (1.0 - deadzone)).astype(np.float32)


def spread(residual: np.ndarray, n_actions: int) -> np.ndarray:
    """The learner's (batch of) residual actions as fin commands: a common-mode triple is repeated on every fin.

    With ``common_mode`` the correction is the same on every fin, so the controller keeps the fins' differential:
    heading and roll stay the controller's, and the learner shapes thrust, lift and pitch only.
    """
    width = residual.shape[-1]
    if width == n_actions:
        return residual
    if width != FIELDS_PER_FIN or n_actions % FIELDS_PER_FIN:
        raise ValueError(f"residual of width {width} does not fit an action of {n_actions} values")
    return np.tile(residual, n_actions // FIELDS_PER_FIN)


@dataclass(frozen=True)
class Residual:
    """How the learner's action becomes a fin command on top of the controller's: ``clip(base + scale·r)``.

    ``r`` is the learner's action clipped to [−1, 1], with ``deadzone`` shrunk towards zero (|a| ≤ deadzone gives
    0; beyond it the correction grows linearly to full authority at |a| = 1), then spread over the fins
    (``common_mode``: one triple for every fin). With a dead zone the policy *is* the controller wherever the
    learner's correction is small, so a residual that only needs to act under a fault leaves nominal flight exactly
    as the controller flies it.

    Attributes:
        scale: the residual's authority, in (0, 2]: a learner's action moves each command by at most ``scale``.
        common_mode: one (thrust, lift, bias) correction for every fin (see ``spread``).
        deadzone: in [0, 1): the learner's actions of at most this magnitude correct nothing.
        history: in [0, ``MAX_HISTORY``]: the earlier observations of the episode the learner sees after the current
            one (``ObservationHistory``); 0: the current one alone.
        critic_degradation: the learner's observation ends in the episode's degradation for its critic alone
            (``agents.asymmetric``); deployed, ``ResidualPolicy`` fills those values with zeros.
    """

    scale: float = 0.3
    common_mode: bool = False
    deadzone: float = 0.0
    history: int = 0
    critic_degradation: bool = False

    def __post_init__(self) -> None:
        check_scale(self.scale)
        if not 0.0 <= self.deadzone < 1.0:
            raise ValueError(f"residual deadzone = {self.deadzone!r} must be in [0, 1)")
        if isinstance(self.history, bool) or not isinstance(self.history, int) or not 0 <= self.history <= MAX_HISTORY:
            raise ValueError(f"residual history = {self.history!r} must be an integer in [0, {MAX_HISTORY}]")
        if not isinstance(self.critic_degradation, bool):
            raise ValueError(f"residual critic_degradation = {self.critic_degradation!r} must be true or false")

    def command(self, base: np.ndarray, action: np.ndarray) -> np.ndarray:
        """The fin commands (float32, like ``base``) for the controller's ``base`` and the learner's ``action``."""
        r = shrink(np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0), self.deadzone)
        return np.clip(base + self.scale * spread(r, base.shape[-1]), -1.0, 1.0).astype(np.float32)

    def meta(self) -> dict[str, Any]:
        """What ``residual.yml`` records beyond the env: the scale, and the options that differ from the default."""
        out: dict[str, Any] = {"scale": float(self.scale)}
        if self.common_mode:
            out["common_mode"] = True
        if self.deadzone:
            out["deadzone"] = float(self.deadzone)
        if self.history:
            out["history"] = int(self.history)
        if self.critic_degradation:
            out["critic_degradation"] = True
        return out


class ObservationHistory:
    """The learner's memory: each row's observation followed by the ``depth`` before it in its episode, newest first.

    A row that starts an episode has no earlier observations: its first one stands in for them (the vehicle at rest
    before its first cycle). ``learner`` gives the learner's observation of the current ones; ``advance`` moves the
    window one cycle on (the observations just seen become the newest earlier ones). With ``depth`` 0 the learner's
    observation is the env's, unchanged.

    Args:
        depth: earlier observations per row (``Residual.history``).
    """

    def __init__(self, depth: int) -> None:
        self.depth = int(depth)
        self._frames: np.ndarray | None = None  # (rows, depth, obs_dim), newest first
        self._last: np.ndarray | None = None  # the observations ``learner`` saw last

    def space(self, space: gym.spaces.Space[Any]) -> gym.spaces.Box:
        """The learner's observation space for the env's ``space`` (a Box): its bounds ``1 + depth`` times over."""
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise TypeError(f"an observation history needs a flat Box observation space, got {space}")
        if not self.depth:
            return space
        reps = self.depth + 1
        return gym.spaces.Box(np.tile(space.low, reps), np.tile(space.high, reps), dtype=space.dtype)

    def learner(self, obs: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        """The learner's observations for the rows' current ``obs`` (rows, obs_dim).

        ``episode_start``: the rows whose episode starts at ``obs`` (None: every row, as at a reset). Rows whose
        episode goes on see the observations ``learner`` was given before, after ``advance``.
        """
        obs = np.asarray(obs, dtype=np.float32)
        if not self.depth:
            return obs
        frames = self._frames
        if frames is None or frames.shape[0] != obs.shape[0] or frames.shape[2] != obs.shape[1]:
            frames = self._frames = np.empty((obs.shape[0], self.depth, obs.shape[1]), dtype=np.float32)
            episode_start = None
        starting = np.ones(obs.shape[0], dtype=bool) if episode_start is None else np.asarray(episode_start, bool)
        frames[starting] = obs[starting, None, :]
        self._last = obs.copy()
        return np.concatenate([obs, frames.reshape(obs.shape[0], -1)], axis=1)

    def final(self, obs: np.ndarray, row: int) -> np.ndarray:
        """The learner's view of row ``row``'s last observation ``obs`` of an episode.

        Call it after ``advance`` and before the next episode's ``learner``: what a value function bootstraps from
        at a truncation.
        """
        obs = np.asarray(obs, dtype=np.float32)
        if not self.depth or self._frames is None:
            return obs
        return np.concatenate([obs, self._frames[row].reshape(-1)])

    def advance(self) -> None:
        """One cycle on: the observations ``learner`` saw last become the newest earlier ones."""
        if not self.depth or self._frames is None or self._last is None:
            return
        self._frames[:, 1:] = self._frames[:, :-1].copy()
        self._frames[:, 0] = self._last


class ResidualActionWrapper(gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    """Turn a FinUUV env's action into a residual on the membership controller's action.

    Args:
        env: a FinUUV environment (continuous actions).
        scale: the residual's authority; the learner's [-1, 1] action moves each command by at most ``scale``.
        common_mode: the learner gives one (thrust, lift, bias) correction for every fin (see ``spread``).
        deadzone: the learner's actions of at most this magnitude correct nothing (see ``Residual``).
        history: earlier observations the learner sees after the current one (see ``Residual``); the wrapper's
            observations are the learner's.
    """

    def __init__(
        self,
        env: gym.Env[np.ndarray, np.ndarray],
        scale: float = 0.3,
        common_mode: bool = False,
        deadzone: float = 0.0,
        history: int = 0,
    ) -> None:
        super().__init__(env)
        self.residual = Residual(scale, bool(common_mode), float(deadzone), history)
        self.scale = self.residual.scale
        self.action_space = residual_space(env.action_space, self.residual.common_mode)
        self.memory = ObservationHistory(self.residual.history)
        self.observation_space = self.memory.space(env.observation_space)
        self.controller = MembershipController(env.unwrapped.vehicle)  # type: ignore[attr-defined]
        self._obs = np.zeros(env.observation_space.shape or (0,), dtype=np.float32)
        self._start = True

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env and the controller's integrators."""
        obs, info = self.env.reset(**kwargs)
        self._obs, self._start = obs, True
        return self.memory.learner(obs[None])[0], info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the controller's action corrected by the learner's (``Residual.command``)."""
        base, _ = self.controller.predict(self._obs[None], episode_start=np.array([self._start]))
        self._start = False
        obs, reward, terminated, truncated, info = self.env.step(self.residual.command(base[0], action))
        self._obs = obs
        self.memory.advance()
        return self.memory.learner(obs[None], np.array([False]))[0], float(reward), terminated, truncated, info


class ResidualVecEnv(VecEnvWrapper):
    """``ResidualActionWrapper`` for a whole ``VecEnv``: one controller, batched over every sub-env.

    The wrapped env's observations must be raw (put ``VecNormalize`` outside this wrapper, as rl-zoo3 does with its
    ``vec_env_wrapper``). A sub-env that finished in the last step (SB3 resets it in the same step) starts a new
    episode for the controller too.

    Args:
        venv: a ``VecEnv`` of FinUUV envs of one vehicle (continuous actions).
        scale: the residual's authority (see ``ResidualActionWrapper``).
        penalty: training-only reward term −penalty·mean(a_rl²) on the learner's own action, so that the residual
            stays at zero (the controller) wherever a correction does not pay; reported as ``info["reward_residual"]``.
        common_mode: the learner gives one (thrust, lift, bias) correction for every fin (see ``spread``).
        deadzone: the learner's actions of at most this magnitude correct nothing (see ``Residual``).
        history: earlier observations the learner sees after the current one (see ``Residual``); the wrapper's
            observations are the learner's, a sub-env's terminal observation too.
        critic_degradation: end the learner's observation with the episode's degradation for an asymmetric critic
            (``agents.asymmetric``; ``critic_width`` values, read from each reset's ``info["degradation"]``, so the
            wrapped env must keep its ``reset_infos``, as SB3's ``DummyVecEnv`` does).
    """

    def __init__(
        self,
        venv: VecEnv,
        scale: float = 0.3,
        penalty: float = 0.0,
        common_mode: bool = False,
        deadzone: float = 0.0,
        history: int = 0,
        critic_degradation: bool = False,
    ) -> None:
        self.residual = Residual(scale, bool(common_mode), float(deadzone), history, critic_degradation)
        self.memory = ObservationHistory(self.residual.history)
        learner_space = self.memory.space(venv.observation_space)
        width = critic_width(len(venv.get_attr("fin_names", indices=[0])[0])) if critic_degradation else 0
        self._critic = np.zeros((venv.num_envs, width), dtype=np.float32)
        if critic_degradation:
            extra = np.full(self._critic.shape[1], np.inf, dtype=np.float32)
            learner_space = gym.spaces.Box(
                np.concatenate([learner_space.low, -extra]), np.concatenate([learner_space.high, extra])
            )
        super().__init__(
            venv,
            observation_space=learner_space,
            action_space=residual_space(venv.action_space, self.residual.common_mode),
        )
        self.scale = self.residual.scale
        if not 0.0 <= penalty <= 100.0:
            raise ValueError(f"residual penalty = {penalty!r} must be in [0, 100]")
        self.penalty = float(penalty)
        self._cost = np.zeros(self.num_envs, dtype=np.float32)
        self.controller = MembershipController(venv.get_attr("vehicle", indices=[0])[0])
        self._obs = np.zeros((self.num_envs, *(venv.observation_space.shape or ())), dtype=np.float32)
        self._start = np.ones(self.num_envs, dtype=bool)

    def reset(self) -> VecEnvObs:
        """Reset every sub-env; the controller starts every episode afresh."""
        obs = self.venv.reset()
        self._obs, self._start = np.asarray(obs), np.ones(self.num_envs, dtype=bool)
        self._read_degradation(range(self.num_envs))
        return self._with_critic(self.memory.learner(self._obs) if self.memory.depth else obs)

    def _read_degradation(self, rows: Any) -> None:
        """The critic's degradation features of the episodes the sub-envs ``rows`` just reset into."""
        if not self._critic.shape[1]:
            return
        infos = getattr(self.venv, "reset_infos", None)
        for row in rows:
            if not infos or "degradation" not in infos[row]:
                raise ValueError(
                    "ResidualVecEnv(critic_degradation=True) reads each reset's info['degradation'] from the wrapped "
                    f"env's reset_infos; {type(self.venv).__name__} gave none (use SB3's DummyVecEnv)"
                )
            self._critic[row] = degradation_features(infos[row]["degradation"])

    def _with_critic(self, obs: Any) -> Any:
        """The learner's observations followed by the critic's degradation features (none: unchanged)."""
        if not self._critic.shape[1]:
            return obs
        return np.concatenate([np.asarray(obs, dtype=np.float32), self._critic], axis=1)

    def step_async(self, actions: np.ndarray) -> None:
        """Send the controller's actions corrected by the learner's (``Residual.command``) to the wrapped env."""
        learner = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)
        base, _ = self.controller.predict(self._obs, episode_start=self._start)
        self._cost = (self.penalty * np.mean(learner**2, axis=1)).astype(np.float32)
        self.venv.step_async(self.residual.command(base, learner))

    def step_wait(self) -> VecEnvStepReturn:
        """The wrapped env's step (less the residual penalty); remembers observations and episode starts."""
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs, self._start = np.asarray(obs), np.asarray(dones, dtype=bool).copy()
        if self.penalty > 0.0:
            rewards = rewards - self._cost
            for info, cost in zip(infos, self._cost.tolist(), strict=True):
                info["reward_residual"] = -cost
        done = np.flatnonzero(self._start).tolist()
        if self.memory.depth:
            self.memory.advance()
            for row in done:
                if "terminal_observation" in infos[row]:
                    infos[row]["terminal_observation"] = self.memory.final(infos[row]["terminal_observation"], row)
            obs = self.memory.learner(self._obs, self._start)
        if self._critic.shape[1]:
            for row in done:  # the ending episode's degradation on its last observation, the new one's after
                if "terminal_observation" in infos[row]:
                    last = np.asarray(infos[row]["terminal_observation"], dtype=np.float32)
                    infos[row]["terminal_observation"] = np.concatenate([last, self._critic[row]])
            self._read_degradation(done)
            obs = self._with_critic(obs)
        return obs, rewards, dones, infos


class ResidualPolicy:
    """Controller + trained residual, as one SB3 ``PolicyPredictor``.

    Args:
        model: the trained SB3 model (its ``vec_normalize`` statistics, if any, normalise its input).
        vehicle: the vehicle the controller flies.
        residual: how the model was trained to correct the controller (a ``Residual``, or its scale alone).
        env_id: the environment the model was trained on (the residual file's ``env``), kept for the exporters.
        gate: a fault gate (``agents.gate``): each episode flies the controller's commands until the gate fires, the
            corrected ones from then on (None: always the corrected ones).
    """

    def __init__(
        self,
        model: Any,
        vehicle: Any,
        residual: Residual | float,
        env_id: str | None = None,
        gate: FaultGate | None = None,
    ) -> None:
        self.model = model
        self.gate = gate
        self.switch = GateSwitch(gate) if gate is not None else None
        self.residual = residual if isinstance(residual, Residual) else Residual(float(residual))
        self.scale = self.residual.scale
        self.env_id = env_id
        self.controller = MembershipController(vehicle)
        self.memory = ObservationHistory(self.residual.history)
        self.vec_normalize = None  # normalisation is applied inside predict

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """controller(obs) corrected by model(normalised obs) (``Residual.command``).

        With a ``history`` the policy remembers each row's earlier observations, as the controller remembers its
        integrators: pass ``episode_start`` (None: every row goes on, after the first call). A recurrent model's
        LSTM state goes in as ``state`` and comes back with the action, as SB3's recurrent policies do.
        """
        obs = np.asarray(observation, dtype=np.float32)
        batch = obs[None] if obs.ndim == 1 else obs
        base, _ = self.controller.predict(batch, episode_start=episode_start)
        if self.memory.depth:
            self.memory.advance()
            starts = None if episode_start is None else np.asarray(episode_start, dtype=bool)
            learner_obs = self.memory.learner(batch, starts if starts is not None else np.zeros(len(batch), bool))
        else:
            learner_obs = batch
        learner_obs = with_critic_zeros(self.model, learner_obs)  # an asymmetric critic's values: zeros here
        stats = getattr(self.model, "vec_normalize", None)
        model_obs = stats.normalize_obs(learner_obs) if stats is not None else learner_obs
        # a recurrent model (RecurrentPPO) carries its LSTM state in ``state``; a feed-forward one returns None
        learner, state = self.model.predict(
            model_obs, state=state, episode_start=episode_start, deterministic=deterministic
        )
        action = self.residual.command(base, learner)
        if self.switch is not None:  # the controller's commands until the gate fires in the row's episode
            action = np.where(self.switch.update(batch, episode_start)[:, None], action, base).astype(np.float32)
        return (action[0] if obs.ndim == 1 else action), state
