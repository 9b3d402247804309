"""SB3 callbacks: reward terms, VecNormalize statistics of best models, evaluations, the critic's warm-up.

Reward terms and the estimation error go to TensorBoard scalars; evaluations fly the same episodes every time, so
the learning curve follows the policy.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

__all__ = ["CriticWarmup", "RewardTermsCallback", "SameEpisodesEvalCallback", "SaveBestVecNormalize"]


class RewardTermsCallback(BaseCallback):
    """Record the mean of every ``info["reward_<name>"]`` term and of the EKF attitude error per rollout.

    Scalars appear as ``reward_terms/<name>`` and ``ekf/attitude_error_deg`` in every logger output (TensorBoard
    included) at each rollout end.
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self._sums: dict[str, list[float]] = defaultdict(list)

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            for key, value in info.items():
                if key.startswith("reward_"):
                    self._sums[f"reward_terms/{key.removeprefix('reward_')}"].append(float(value))
            if "attitude_error_deg" in info:
                self._sums["ekf/attitude_error_deg"].append(float(info["attitude_error_deg"]))
        return True

    def _on_rollout_end(self) -> None:
        for key, values in self._sums.items():
            if values:
                self.logger.record(key, float(np.mean(values)))
        self._sums.clear()


class SaveBestVecNormalize(BaseCallback):
    """``EvalCallback(callback_on_new_best=...)``: save the training env's VecNormalize beside ``best_model.zip``.

    Writes ``<folder>/best_model_vecnormalize.pkl`` each time the evaluation finds a new best model, so that the best
    model is evaluated on the observation statistics it was trained with, not the run's final ones.
    """

    def __init__(self, folder: str, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.folder = folder

    def _on_step(self) -> bool:
        normalizer = self.model.get_vec_normalize_env()
        if normalizer is not None:
            normalizer.save(f"{self.folder}/best_model_vecnormalize.pkl")
        return True


class SameEpisodesEvalCallback(EvalCallback):
    """SB3's ``EvalCallback`` flying the same seeded episodes at every evaluation.

    The eval env is reseeded with ``eval_seed`` before each evaluation, so every point of ``evaluations.npz`` (the
    learning curve) meets the same starts and the same sampled degradations: the curve moves with the policy, not
    with the draw of faults (SB3's callback continues the eval env's episodes, a new draw each time). The eval env
    is separate from the training env and the policy deterministic, so training is unchanged.
    """

    def __init__(self, eval_env: Any, eval_seed: int, **kwargs: Any) -> None:
        super().__init__(eval_env, **kwargs)
        self.eval_seed = int(eval_seed)

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self.eval_env.seed(self.eval_seed)
        return super()._on_step()


class CriticWarmup(BaseCallback):
    """Hold the actor still for the first ``rollouts`` PPO updates, so that only the value function learns.

    A residual on the controller (or a behaviour-cloned actor) starts from a good policy and an untrained critic;
    PPO's first updates then follow advantages computed from that critic's noise and walk the policy away from
    where it started. With the actor's parameters (its MLP, action head and log-std) frozen for the first updates,
    the critic is fitted to the starting policy's returns before the policy moves (a recurrent policy's actor LSTM
    is held too, unless the actor and critic share it). rl-zoo3 form:
    ``callback: [agents.callbacks.CriticWarmup: {rollouts: 10}]``.
    """

    def __init__(self, rollouts: int = 10, verbose: int = 0) -> None:
        super().__init__(verbose)
        if rollouts < 0:
            raise ValueError(f"CriticWarmup: rollouts = {rollouts!r} must be ≥ 0")
        self.rollouts = int(rollouts)
        self._seen = 0

    def _actor_parameters(self) -> list[Any]:
        policy: Any = self.model.policy
        params = [*policy.action_net.parameters()]
        if getattr(policy, "log_std", None) is not None:
            params.append(policy.log_std)
        params += list(policy.mlp_extractor.policy_net.parameters())
        if getattr(policy, "lstm_actor", None) is not None and not policy.shared_lstm:  # RecurrentPPO's actor LSTM
            params += list(policy.lstm_actor.parameters())
        return params

    def _set_frozen(self, frozen: bool) -> None:
        for param in self._actor_parameters():
            param.requires_grad_(not frozen)

    def _on_training_start(self) -> None:
        model: Any = self.model
        already = model.num_timesteps // max(1, model.n_steps * model.n_envs)
        self._seen = int(already)  # a resumed run counts the updates it already made
        self._set_frozen(self._seen < self.rollouts)

    def _on_rollout_end(self) -> None:
        # runs before the update of the rollout just collected: the first `rollouts` updates train the critic only
        self._seen += 1
        self._set_frozen(self._seen <= self.rollouts)
        self.logger.record("train/actor_frozen", float(self._seen <= self.rollouts))

    def _on_step(self) -> bool:
        return True
