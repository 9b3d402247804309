"""SB3 callbacks: reward terms and estimation error as TensorBoard scalars, VecNormalize statistics of best models."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["RewardTermsCallback", "SaveBestVecNormalize"]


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
