"""Stable-Baselines3 ``VecEnv`` adapter of the native vector env: N vehicles in one process, batched kernels.

``FinUUVSB3VecEnv`` gives SB3 (PPO, SAC, ``VecNormalize``, ``VecMonitor``, ``EvalCallback``) the native
``FinUUVVectorEnv`` in SB3's conventions: ``reset()`` returns observations only (seeds and options set beforehand
with ``seed()`` / ``set_options()`` as for every SB3 ``VecEnv``), a finished sub-env is reset in the same step with
its last observation in ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` set when the
time limit (not a failure or success) ended it, and ``infos`` is a list of per-env dicts carrying the env's scalar
info keys (``reward_<term>``, ``is_success``, ``attitude_error_deg``, ...). Wrap it in ``VecMonitor`` for episode
statistics. ``make_sb3_vec_env(ID, n_envs, seed)`` builds it the way ``make_vec_env`` builds a ``DummyVecEnv``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from fin_env.envs.vector import FinUUVVectorEnv

__all__ = ["FinUUVSB3VecEnv", "make_sb3_vec_env"]


class FinUUVSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over a ``FinUUVVectorEnv`` (built here in ``SAME_STEP`` autoreset mode).

    Args:
        env_id: a FinUUV ID with a native vector env (Straight, Turn, Climb).
        n_envs: number of vehicles.
        info_keys: which per-env info keys to copy into ``infos`` (default: every array key of the vector env).
        **env_kwargs: the single env's keyword arguments (``degradation``, ``obs_mode``, ...).
    """

    def __init__(self, env_id: str, n_envs: int, info_keys: Sequence[str] | None = None, **env_kwargs: Any) -> None:
        self.venv = FinUUVVectorEnv(env_id, num_envs=n_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
        self.render_mode = None
        super().__init__(n_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._info_keys = None if info_keys is None else frozenset(info_keys)
        dense = self.venv.dense_info_keys  # present for every vehicle at every step: copied without masks
        self._dense_keys = tuple(k for k in dense if self._info_keys is None or k in self._info_keys)
        self._sparse_keys = tuple(
            k for k in self.venv.sparse_info_keys if self._info_keys is None or k in self._info_keys
        )
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        """Reset every vehicle with the seeds of the last ``seed()`` call (then forgotten) and the stored options."""
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, _ = self.venv.reset(seed=seeds, options=self._options[0] if self._options else None)
        self._seeds = [None] * self.num_envs
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions for ``step_wait``."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """Step every vehicle; finished ones are reset in the same step (SB3's convention)."""
        assert self._actions is not None, "step_async first"
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        dense = self._dense_keys
        # every dense column has num_envs entries, so the zips need no strict check (2 µs of an 8-env step)
        infos: list[dict[str, Any]] = (
            [dict(zip(dense, row)) for row in zip(*[info[k].tolist() for k in dense])]  # noqa: B905
            if dense
            else [{} for _ in range(self.num_envs)]
        )
        for key in self._sparse_keys:  # keys set for some sub-envs only (``termination_reason``), by their masks
            if key in info:
                for i in np.flatnonzero(info[f"_{key}"]).tolist():
                    infos[i][key] = info[key][i]
        if dones.any():
            for i in np.flatnonzero(dones).tolist():  # the info arrays are the ending step's (reset comes after)
                infos[i]["terminal_observation"] = info["final_obs"][i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Close the vector env."""
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The template env's attribute, once per selected index (the vehicles share one configuration)."""
        if attr_name == "render_mode":
            return [None for _ in self._get_indices(indices)]
        value = getattr(self.venv.template, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the shared template env (every index at once)."""
        setattr(self.venv.template, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """``set_degradation`` applies to every vehicle; other methods run on the template env."""
        if method_name == "set_degradation":
            self.venv.set_degradation(*method_args, **method_kwargs)
            return [None for _ in self._get_indices(indices)]
        result = getattr(self.venv.template, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No sub-env is wrapped."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """The native vector env does not render."""
        return [None for _ in range(self.num_envs)]


def make_sb3_vec_env(
    env_id: str, n_envs: int = 1, seed: int | None = None, env_kwargs: dict[str, Any] | None = None
) -> FinUUVSB3VecEnv:
    """The native counterpart of SB3's ``make_vec_env(env_id, n_envs, seed, env_kwargs=...)``: seeds seed…seed+n−1."""
    venv = FinUUVSB3VecEnv(env_id, n_envs, **(env_kwargs or {}))
    if seed is not None:
        venv.seed(seed)
    return venv
