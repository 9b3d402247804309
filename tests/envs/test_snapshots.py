"""Snapshots: deepcopy, pickle and get_state/set_state of a mid-episode env continue it bit for bit."""

from __future__ import annotations

import copy
import io
import pickle
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import fin_env
from fin_env.snapshot import FORMAT_VERSION, SnapshotError, generator_from_state, generator_state

# every degradation that carries state into the step: a delay queue, a stuck fin, a current, more sensor noise
DEGRADED = [
    {"kind": "actuator_delay", "cycles": 2},
    {"kind": "stuck_fin", "fin": "random", "thrust": 0.5},
    {"kind": "water_current", "speed_mps": {"uniform": [0.02, 0.05]}, "direction_deg": 30.0},
    {"kind": "sensor_noise", "scale": {"uniform": [1.5, 2.0]}},
]
# position fixes every 2 s, so the dead reckoning's fix generator is drawn from mid-episode
FIXES = {"dead_reckoning": {"fix_interval_s": 2.0}}


def _rest(env: gym.Env, actions: list[np.ndarray]) -> list[tuple[Any, ...]]:
    """Step through ``actions`` until the episode ends, then reset (no seed) and take two more steps."""
    out: list[tuple[Any, ...]] = []
    for a in actions:
        out.append(env.step(a))
        if out[-1][2] or out[-1][3]:
            break
    out.append(env.reset())
    out += [env.step(a) for a in actions[:2]]
    return out


def _mid_episode(env_id: str, steps: int = 4, **kwargs: Any) -> tuple[gym.Env, list[np.ndarray]]:
    env = gym.make(env_id, degradation=DEGRADED, sensors=FIXES, **kwargs)
    env.reset(seed=5)
    env.action_space.seed(1)
    for _ in range(steps):
        env.step(env.action_space.sample())
    return env, [env.action_space.sample() for _ in range(12)]


def _assert_same(expected: list[tuple[Any, ...]], got: list[tuple[Any, ...]]) -> None:
    assert len(got) == len(expected)
    for i, (a, b) in enumerate(zip(expected, got)):
        assert data_equivalence(a, b, exact=True), f"step {i} differs"


COPIES: dict[str, Callable[[gym.Env], gym.Env]] = {
    "deepcopy": copy.deepcopy,
    "pickle": lambda env: pickle.loads(pickle.dumps(env)),
}


@pytest.mark.parametrize("how", sorted(COPIES))
@pytest.mark.parametrize("env_id", fin_env.ENV_IDS)
def test_copy_of_a_mid_episode_env_continues_bit_for_bit(env_id: str, how: str) -> None:
    env, actions = _mid_episode(env_id)
    clone = COPIES[how](env)
    expected = _rest(env, actions)  # the original first: a clone sharing buffers with it would then diverge
    _assert_same(expected, _rest(clone, actions))


@pytest.mark.parametrize("env_id", fin_env.ENV_IDS)
def test_set_state_continues_bit_for_bit_in_another_env(env_id: str) -> None:
    env, actions = _mid_episode(env_id)
    other = gym.make(env_id, degradation=DEGRADED, sensors=FIXES).unwrapped
    other.reset(seed=999)
    other.step(other.action_space.sample())
    other.set_state(env.unwrapped.get_state())
    _assert_same(_rest(env.unwrapped, actions), _rest(other, actions))


@pytest.mark.parametrize(
    "kwargs",
    [{"obs_mode": "truth"}, {"obs_mode": "raw_sensors", "action_mode": "discrete"}, {"render_mode": "rgb_array"}],
    ids=["truth", "raw_sensors-discrete", "rendering"],
)
def test_snapshots_in_other_modes(kwargs: dict[str, Any]) -> None:
    env, actions = _mid_episode("FinUUV-Waypoint-v0", **kwargs)
    state = env.unwrapped.get_state()
    clone = pickle.loads(pickle.dumps(env))
    expected = _rest(env, actions)
    _assert_same(expected, _rest(clone, actions))
    env.unwrapped.set_state(state)  # rewinding the env itself
    again: list[tuple[Any, ...]] = []
    for a in actions:
        again.append(env.unwrapped.step(a))
        if again[-1][2]:
            break
    _assert_same(expected[: len(again)], again)


def test_rewinding_replays_the_same_steps() -> None:
    env, actions = _mid_episode("FinUUV-Hover-v0")
    state = env.unwrapped.get_state()
    first = [env.unwrapped.step(a) for a in actions]
    env.unwrapped.set_state(state)
    env.unwrapped.set_state(state)  # twice from one dict: set_state must not alias the snapshot
    _assert_same(first, [env.unwrapped.step(a) for a in actions])


def _walk(value: Any) -> list[type]:
    if isinstance(value, dict):
        assert all(isinstance(k, str) for k in value)
        return [t for v in value.values() for t in _walk(v)]
    if isinstance(value, list):
        return [t for v in value for t in _walk(v)]
    return [type(value)]


@pytest.mark.parametrize("env_id", fin_env.ENV_IDS)
def test_snapshot_is_plain_and_versioned(env_id: str) -> None:
    env, _ = _mid_episode(env_id, render_mode="rgb_array")
    state = env.unwrapped.get_state()
    assert set(_walk(state)) <= {np.ndarray, bool, int, float, str, type(None)}
    assert all(a.dtype != object for a in _walk_arrays(state))
    assert _pickled_globals(state) <= {"numpy", "_codecs", "copyreg", "builtins"}  # no code of ours: data only
    assert state["format_version"] == FORMAT_VERSION
    assert state["task"].endswith(type(env.unwrapped).__name__)
    assert state["vehicle"] == env.unwrapped.vehicle.name


def _pickled_globals(value: Any) -> set[str]:
    """The top-level modules of every class or function a pickle of ``value`` refers to."""
    found: set[str] = set()

    class Recorder(pickle.Unpickler):
        def find_class(self, module: str, name: str) -> Any:
            found.add(module.split(".")[0])
            return super().find_class(module, name)

    Recorder(io.BytesIO(pickle.dumps(value))).load()
    return found


def _walk_arrays(value: Any) -> list[np.ndarray]:
    if isinstance(value, dict):
        return [a for v in value.values() for a in _walk_arrays(v)]
    if isinstance(value, list):
        return [a for v in value for a in _walk_arrays(v)]
    return [value] if isinstance(value, np.ndarray) else []


def test_set_state_refuses_another_task_vehicle_or_version() -> None:
    straight, _ = _mid_episode("FinUUV-Straight-v0")
    state = straight.unwrapped.get_state()
    turn = gym.make("FinUUV-Turn-v0").unwrapped
    with pytest.raises(SnapshotError, match=r"task = 'fin_env.envs.straight:StraightEnv'.*TurnEnv"):
        turn.set_state(state)
    four_fin = gym.make("FinUUV-Straight-v0", vehicle="four_fin").unwrapped
    with pytest.raises(SnapshotError, match=r"vehicle = 'two_fin'.*four_fin"):
        four_fin.set_state(state)
    with pytest.raises(SnapshotError, match=rf"format_version = 0 \(this env: {FORMAT_VERSION}\)"):
        straight.unwrapped.set_state({**state, "format_version": 0})
    truth = gym.make("FinUUV-Straight-v0", obs_mode="truth").unwrapped
    with pytest.raises(ValueError, match="obs_mode = 'ekf'"):  # SnapshotError is a ValueError (ConfigError)
        truth.set_state(state)


def test_get_state_before_reset_is_refused_but_a_fresh_env_pickles() -> None:
    env = gym.make("FinUUV-Turn-v0", degradation=DEGRADED)
    with pytest.raises(SnapshotError, match="reset the env first"):
        env.unwrapped.get_state()
    env.unwrapped.set_degradation([{"kind": "drag_scale", "scale": 1.5}])
    clone = pickle.loads(pickle.dumps(env))
    assert clone.unwrapped._degradation_spec == env.unwrapped._degradation_spec  # set_degradation survives
    _assert_same([env.reset(seed=2)], [clone.reset(seed=2)])


def test_generator_state_round_trip_keeps_draws_and_spawns() -> None:
    parent = np.random.default_rng(7)
    child = parent.spawn(2)[1]
    child.random(3)
    for rng in (parent, child):
        copy_ = generator_from_state(generator_state(rng))
        assert np.array_equal(copy_.random(5), rng.random(5))
        assert np.array_equal(copy_.spawn(1)[0].random(3), rng.spawn(1)[0].random(3))


@pytest.mark.parametrize("how", sorted(COPIES))
def test_native_vector_env_copy_continues_bit_for_bit(how: str) -> None:
    vec = gym.make_vec(
        "FinUUV-Turn-v0", num_envs=3, vectorization_mode="vector_entry_point", degradation=DEGRADED[:1] + DEGRADED[3:]
    )
    vec.reset(seed=3)
    vec.action_space.seed(0)
    for _ in range(4):
        vec.step(vec.action_space.sample())
    actions = [vec.action_space.sample() for _ in range(55)]  # past the 50-step limit: every sub-env autoresets
    clone = COPIES[how](vec)
    expected = [vec.step(a) for a in actions]
    _assert_same(expected, [clone.step(a) for a in actions])
