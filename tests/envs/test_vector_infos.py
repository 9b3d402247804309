"""The native vector env's and the SB3 adapter's infos against the single env's, key by key, on every ending."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import fin_env  # noqa: F401
from fin_env.envs.sb3 import FinUUVSB3VecEnv

SURFACING = [{"kind": "mass_error", "buoyancy_offset_n": 1.0, "probability": 0.5}]  # some vehicles float up
CASES = {
    # Turn asked for 2°: holding still settles within 5° at once, a success ending after 3 cycles
    "success": ("FinUUV-Turn-v0", {}, {"turn_deg": 2.0}, 6),
    "failure": ("FinUUV-Straight-v0", {"degradation": SURFACING}, None, 40),
    "truncation": ("FinUUV-Climb-v0", {"degradation": [{"kind": "stuck_fin", "fin": "left"}]}, None, 42),
}


def _vector_row(info: dict[str, Any], i: int) -> dict[str, Any]:
    """Sub-env i's info from a batched info, as ``SyncVectorEnv`` batched it (masks say which keys it has)."""
    out = {}
    for key, value in info.items():
        if key.startswith("_") or key.startswith("final") or not info[f"_{key}"][i]:
            continue
        out[key] = _vector_row(value, i) if isinstance(value, dict) else value[i]
    return out


def _assert_info_equal(single: dict[str, Any], got: dict[str, Any], where: str) -> None:
    assert got.keys() == single.keys(), f"{where}: keys differ: {sorted(got.keys() ^ single.keys())}"
    for key, expected in single.items():
        value = got[key]
        if isinstance(expected, dict):
            _assert_info_equal(expected, value, f"{where}.{key}")
        elif isinstance(expected, str | bool | list) and (not isinstance(expected, list) or _strings(expected)):
            assert value == expected, f"{where}.{key}: {value!r} != {expected!r}"
        else:  # numbers: the vector env's EKF is a compiled copy of filterpy's, held to it within 1e-9
            np.testing.assert_allclose(np.asarray(value, float), np.asarray(expected, float), atol=1e-6, err_msg=where)


def _strings(values: list[Any]) -> bool:
    return all(isinstance(v, str) for v in values)


@pytest.mark.parametrize("case", sorted(CASES))
def test_vector_infos_equal_the_single_envs_key_by_key(case: str) -> None:
    env_id, kwargs, options, steps = CASES[case]
    n, seed = 3, 4
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    singles = [gym.make(env_id, **kwargs) for _ in range(n)]
    venv.reset(seed=seed, options=options)
    for i, env in enumerate(singles):
        env.reset(seed=seed + i, options=options)
    done = np.zeros(n, dtype=bool)
    endings: set[str] = set()
    actions = np.zeros(venv.action_space.shape, dtype=np.float32)
    for step in range(steps):
        _, _, terminated, truncated, info = venv.step(actions)
        for i, env in enumerate(singles):
            if done[i]:  # NEXT_STEP: this step reset sub-env i (compared by the vector-env tests); keep in step
                env.reset()
                continue
            _, _, te, tr, single_info = env.step(actions[i])
            assert (te, tr) == (bool(terminated[i]), bool(truncated[i]))
            _assert_info_equal(single_info, _vector_row(info, i), f"step {step} sub-env {i}")
            if te or tr:
                endings.add(single_info.get("termination_reason", "truncated"))
        done = terminated | truncated
    expected = {"success": {"success"}, "failure": {"surfaced"}, "truncation": {"truncated"}}[case]
    assert expected <= endings


@pytest.mark.parametrize("case", sorted(CASES))
def test_sb3_adapter_infos_are_the_single_envs(case: str) -> None:
    env_id, kwargs, options, steps = CASES[case]
    n, seed = 3, 4
    adapter = FinUUVSB3VecEnv(env_id, n, **kwargs)
    adapter.seed(seed)
    adapter.set_options(options)
    adapter.reset()
    singles = [gym.make(env_id, **kwargs) for _ in range(n)]
    for i, env in enumerate(singles):
        env.reset(seed=seed + i, options=options)
    actions = np.zeros((n, *adapter.action_space.shape), dtype=np.float32)
    ended = 0
    for step in range(steps):
        _, _, dones, infos = adapter.step(actions)
        for i, env in enumerate(singles):
            _, _, te, tr, single_info = env.step(actions[i])
            got = {k: v for k, v in infos[i].items() if k not in ("terminal_observation", "TimeLimit.truncated")}
            _assert_info_equal(single_info, got, f"step {step} sub-env {i}")
            assert type(got["position_ned_m"]) is list and type(got["degradation"]) is dict  # the single env's types
            assert dones[i] == (te or tr)
            if te or tr:  # SB3 resets in the same step
                ended += 1
                env.reset()
    assert ended > 0
