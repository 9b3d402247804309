"""Stable-Baselines3 ``VecEnv`` adapter of the native vector env: N vehicles in one process, batched kernels.

``FinUUVSB3VecEnv`` gives SB3 (PPO, SAC, ``VecNormalize``, ``VecMonitor``, ``EvalCallback``) the native
``FinUUVVectorEnv`` in SB3's conventions: ``reset()`` returns observations only (seeds and options set beforehand
with ``seed()`` / ``set_options()`` as for every SB3 ``VecEnv``), a finished sub-env is reset in the same step with
its last observation in ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` set when the
time limit (not a failure or success) ended it, and ``infos`` is a list of per-env dicts, each the single env's
step info (``reward_<term>``, ``is_success``, ``attitude_error_deg``, ..., ``position_ned_m``, ``degradation``, and
``termination_reason`` on a failure or success ending). Wrap it in ``VecMonitor`` for episode
statistics. ``make_sb3_vec_env(ID, n_envs, seed)`` builds it the way ``make_vec_env`` builds a ``DummyVecEnv``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from fin_env._compile import threads_for
from fin_env.envs.vector import INFO_COLUMNS, FinUUVVectorEnv
from fin_env.envs.vector_info import NAV_INFO_COLUMNS, nav_info_columns, position_columns, termination_reasons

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
        wanted = [k for k in self.venv.dense_info_keys if self._info_keys is None or k in self._info_keys]
        # the float keys come from one (N, terms + INFO_COLUMNS + NAV_INFO_COLUMNS) table of the step; is_success,
        # position_ned_m and degradation from per-env lists
        table_keys = [*self.venv.dense_info_keys[: len(self.venv._term_names)], *INFO_COLUMNS, *NAV_INFO_COLUMNS]
        self._float_keys = tuple(k for k in wanted if k in table_keys)
        index = [table_keys.index(k) for k in self._float_keys]
        self._float_index = None if index == list(range(len(table_keys))) else np.array(index, dtype=np.intp)
        self._list_keys = tuple(k for k in ("is_success", "position_ned_m", "degradation") if k in wanted)
        self._build_infos = _infos_builder(self._float_keys, self._list_keys)
        self._with_reason = self._info_keys is None or "termination_reason" in self._info_keys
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
        venv = self.venv
        with threads_for(self.num_envs):  # the vector env's step, its infos built here directly from its arrays
            (rewards, terminated, truncated, success, columns), n_failed, n_done = venv._advance(self._actions)
            dones = terminated | truncated
            infos = self._infos(success, columns, terminated)
            if n_done:
                rows, final_obs = venv._reset_done(dones)  # the infos are the ending step's (reset comes after)
                for i, last in zip(rows.tolist(), final_obs, strict=True):
                    infos[i]["terminal_observation"] = last
                    infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return venv._obs.copy(), rewards.astype(np.float32), dones, infos

    def _infos(self, success: np.ndarray, columns: np.ndarray, terminated: np.ndarray) -> list[dict[str, Any]]:
        """Per-env dicts of the step's selected info keys (``info_keys``): a single env's step info each.

        The reward terms, ``is_success``, the ``INFO_COLUMNS`` and ``NAV_INFO_COLUMNS``, ``position_ned_m``,
        ``degradation`` and, for a vehicle that failed or succeeded, ``termination_reason``.
        """
        venv = self.venv
        table = np.concatenate((venv._terms, columns, nav_info_columns(venv._truth, venv._est)), axis=1)
        if self._float_index is not None:
            table = table[:, self._float_index]
        lists = {
            "is_success": success.tolist,
            "position_ned_m": lambda: position_columns(venv._truth).tolist(),
            "degradation": lambda: [venv.degradation(i) for i in range(self.num_envs)],
        }
        infos = self._build_infos(table.tolist(), *(lists[k]() for k in self._list_keys))
        reasons = termination_reasons(venv._failure, terminated) if self._with_reason else None
        if reasons is not None:
            for i in np.flatnonzero(reasons[1]).tolist():
                infos[i]["termination_reason"] = reasons[0][i]
        return infos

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


def _infos_builder(float_keys: Sequence[str], list_keys: Sequence[str]) -> Callable[..., list[Any]]:
    """A function (table rows, one per-env list per ``list_keys``) → per-env info dicts, as one dict display.

    Generated once per adapter, as ``collections.namedtuple`` and ``dataclasses`` generate their methods: a dict
    display with constant keys builds each dict at its final size in one step, 0.65× the time of ``dict(zip(...))``
    (8 envs, 12 keys). The keys are the vector env's own info names (``repr`` quotes them).
    """
    entries = [f"{key!r}: row[{i}]" for i, key in enumerate(float_keys)]
    entries += [f"{key!r}: v{j}" for j, key in enumerate(list_keys)]
    names = "".join(f", v{j}" for j in range(len(list_keys)))
    lists = "".join(f", l{j}" for j in range(len(list_keys)))
    source = f"def build(table{lists}):\n    return [{{{', '.join(entries)}}} for row{names} in zip(table{lists})]\n"
    namespace: dict[str, Any] = {}
    exec(source, namespace)  # noqa: S102  (the source above, built from the env's key names only)
    return cast(Callable[..., list[Any]], namespace["build"])


def make_sb3_vec_env(
    env_id: str, n_envs: int = 1, seed: int | None = None, env_kwargs: dict[str, Any] | None = None
) -> FinUUVSB3VecEnv:
    """The native counterpart of SB3's ``make_vec_env(env_id, n_envs, seed, env_kwargs=...)``: seeds seed…seed+n−1."""
    venv = FinUUVSB3VecEnv(env_id, n_envs, **(env_kwargs or {}))
    if seed is not None:
        venv.seed(seed)
    return venv
