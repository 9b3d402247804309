"""Every registered FinUUV environment against Gymnasium's and SB3's conventions."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import fin_env
from fin_env.config import ConfigError
from fin_env.envs import register_envs

ENV_IDS = fin_env.ENV_IDS
# Warnings the checkers may raise that we accept, with the reason. Empty: every env passes without warnings.
ALLOWED_WARNINGS: tuple[str, ...] = ()


def rollout(env: gym.Env, seed: int, steps: int, action_seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for _ in range(steps):
        action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            obs, _ = env.reset()
            observations.append(obs)
    return np.array(observations), np.array(rewards)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_checkers_pass_without_unexpected_warnings(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
        sb3_check_env(env)
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED_WARNINGS)]
    assert unexpected == []
    assert env.observation_space.dtype == np.float32 and np.all(np.isfinite(env.observation_space.high))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_round_trip_steps_identically(env_id: str) -> None:
    env = gym.make(env_id)
    clone = pickle.loads(pickle.dumps(env))
    a = rollout(env, seed=3, steps=10)
    b = rollout(clone, seed=3, steps=10)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_bytes_different_seed_differs(env_id: str) -> None:
    randomised = [
        {"kind": "fin_efficiency", "fin": "random", "efficiency": {"uniform": [0.3, 1.0]}},
        {"kind": "sensor_noise", "scale": {"uniform": [0.5, 2.0]}},
    ]
    env = gym.make(env_id, degradation=randomised)
    obs1, rew1 = rollout(env, seed=11, steps=30)
    obs2, rew2 = rollout(env, seed=11, steps=30)
    obs3, _ = rollout(env, seed=12, steps=30)
    assert obs1.tobytes() == obs2.tobytes() and rew1.tobytes() == rew2.tobytes()
    assert not np.array_equal(obs1[:5], obs3[:5])


def test_registration_is_idempotent_and_module_prefix_works() -> None:
    before = {k: v for k, v in gym.registry.items() if k.startswith("FinUUV")}
    register_envs()
    register_envs()
    assert {k: v for k, v in gym.registry.items() if k.startswith("FinUUV")} == before
    env = gym.make("fin_env:FinUUV-Straight-v0")
    assert env.spec is not None and env.spec.max_episode_steps == env.unwrapped.max_episode_steps


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_step_limit_matches_the_task(env_id: str) -> None:
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == type(env.unwrapped).max_episode_steps
    doc = type(env.unwrapped).__doc__
    for section in (
        "## Description",
        "## Action Space",
        "## Observation Space",
        "## Rewards",
        "## Starting State",
        "## Episode End",
        "## Arguments",
        "## Version History",
    ):
        assert section in doc


def test_reward_terms_sum_to_the_reward_and_info_reports_state() -> None:
    env = gym.make("FinUUV-Straight-v0")
    env.reset(seed=0)
    _, reward, _, _, info = env.step(env.action_space.sample())
    terms = {k: v for k, v in info.items() if k.startswith("reward_")}
    assert set(terms) == {"reward_heading", "reward_speed", "reward_attitude", "reward_effort", "reward_action_rate"}
    assert terms["reward_action_rate"] == 0.0  # the shared term is off by default
    assert reward == pytest.approx(sum(terms.values()))
    for key in ("is_success", "true_roll_deg", "est_roll_deg", "true_pitch_deg", "est_pitch_deg", "degradation"):
        assert key in info
    assert info["degradation"]["efficiency_left"] == 1.0


@pytest.mark.parametrize("env_id", ["FinUUV-Straight-v0", "FinUUV-Hover-v0"])
def test_action_rate_term_penalises_the_change_of_the_applied_action(env_id: str) -> None:
    env = gym.make(env_id, reward_weights={"action_rate": 0.5})
    env.reset(seed=0)
    n = env.action_space.shape[0]
    # not constant: with a constant first action and a symmetric second one, (a − b)² and (a + b)² have equal means,
    # and a sign flip in the term went unseen
    first = np.linspace(0.1, 0.7, n).astype(np.float32)
    second = np.linspace(-2.0, 2.0, n).astype(np.float32)  # partly out of range: the clipped action counts
    _, reward, _, _, info = env.step(first)
    assert info["reward_action_rate"] == pytest.approx(-0.5 * np.mean(first.astype(float) ** 2))  # from a_{-1} = 0
    _, reward, _, _, info = env.step(second)
    change = np.clip(second, -1.0, 1.0).astype(float) - first
    assert info["reward_action_rate"] == pytest.approx(-0.5 * np.mean(change**2))
    assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")))
    env.reset(seed=1)
    _, _, _, _, info = env.step(first)  # reset forgets the previous action
    assert info["reward_action_rate"] == pytest.approx(-0.5 * np.mean(first.astype(float) ** 2))
    with pytest.raises(ConfigError, match=r"unknown term\(s\) \['action_rat'\]; known: .*'action_rate'"):
        gym.make(env_id, reward_weights={"action_rat": 0.5})


def test_bad_actions_raise_and_out_of_range_is_clipped() -> None:
    env = gym.make("FinUUV-Straight-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action\[3\] \(thrust of fin 1\) is nan"):
        env.step(np.array([0, 0, 0, np.nan, 0, 0]))
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        env.step(np.zeros(4))
    big = rollout_with(env, np.array([5.0, 0, 0, 5.0, 0, 0]))
    one = rollout_with(env, np.array([1.0, 0, 0, 1.0, 0, 0]))
    assert np.array_equal(big, one)


def rollout_with(env: gym.Env, action: np.ndarray) -> np.ndarray:
    env.reset(seed=5)
    return np.array([env.step(action)[0] for _ in range(3)])


def test_degradation_errors_name_the_problem() -> None:
    with pytest.raises(ConfigError, match=r"unknown fin 'middle'.*\['left', 'right'\]"):
        gym.make("FinUUV-Straight-v0", degradation=[{"kind": "dead_fin", "fin": "middle"}])
    with pytest.raises(ConfigError, match=r"fin_efficiency\.colour: unknown field"):
        gym.make(
            "FinUUV-Straight-v0",
            degradation=[{"kind": "fin_efficiency", "fin": "left", "efficiency": 1, "colour": "red"}],
        )
    env = gym.make("FinUUV-Straight-v0")
    with pytest.raises(ConfigError, match="kind"):
        env.reset(options={"degradation": [{"kind": "gremlins"}]})


def test_degradation_per_episode_persistent_and_reported() -> None:
    env = gym.make("FinUUV-Straight-v0")
    _, info = env.reset(seed=0, options={"degradation": [{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.5}]})
    assert info["degradation"]["efficiency_left"] == 0.5
    _, info = env.reset(seed=0)
    assert info["degradation"]["efficiency_left"] == 1.0  # options act for one episode only
    env.unwrapped.set_degradation([{"kind": "drag_scale", "scale": 1.85}, {"kind": "actuator_delay"}])
    _, info = env.reset(seed=0)
    assert info["degradation"]["drag_scale"] == 1.85 and info["degradation"]["delay_cycles"] == 1


def test_an_empty_degradation_spec_draws_nothing_and_shares_a_read_only_nominal_episode() -> None:
    from fin_env.degradation import ActiveDegradation, nominal_degradation, sample_degradation

    rng = np.random.default_rng(4)
    state = rng.bit_generator.state
    nominal = sample_degradation([], ("left", "right"), rng)
    assert rng.bit_generator.state == state  # no draw, so the episode's later draws are unchanged
    assert nominal is nominal_degradation(("left", "right")) and nominal.is_nominal
    assert nominal.as_dict() == ActiveDegradation.nominal(("left", "right")).as_dict()
    with pytest.raises(ValueError, match="read-only"):
        nominal.efficiency[0] = 0.5
    one_item = [{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.5, "probability": 0.0}]
    from fin_env.degradation import parse_degradation

    drawn = sample_degradation(parse_degradation(one_item, ("left", "right")), ("left", "right"), rng)
    assert drawn is not nominal and drawn.is_nominal and rng.bit_generator.state != state


def test_an_episode_on_a_used_env_matches_the_same_episode_on_a_fresh_env() -> None:
    """Resets restart the sensors, estimator and packed plant of the last episode; nothing of it may leak."""
    changed = {"degradation": [{"kind": "drag_scale", "scale": 1.85}, {"kind": "sensor_noise", "scale": 2.0}]}

    def episode(env: gym.Env, seed: int, options: dict | None = None) -> bytes:
        rng = np.random.default_rng(seed)
        out = [env.reset(seed=seed, options=options)[0]]
        for _ in range(25):
            out.append(env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))[0])
        return np.array(out).tobytes()

    used = gym.make("FinUUV-Straight-v0")
    fresh_nominal = episode(gym.make("FinUUV-Straight-v0"), 9)
    fresh_changed = episode(gym.make("FinUUV-Straight-v0"), 9, changed)
    assert fresh_nominal != fresh_changed
    episode(used, 5)
    assert episode(used, 9) == fresh_nominal  # the same configuration again: restarted, not rebuilt
    assert episode(used, 9, changed) == fresh_changed  # a new noise scale and drag: rebuilt and repacked
    assert episode(used, 9) == fresh_nominal  # and back


@pytest.mark.parametrize("env_id", ["FinUUV-Straight-v0", "FinUUV-Turn-v0", "FinUUV-Climb-v0"])
def test_the_compiled_scoring_of_a_step_equals_the_task_kernels_called_one_by_one(env_id: str) -> None:
    """``task_kernels.task_row`` (the task's branch by code) against its reward and status kernels called apart."""
    from fin_env.envs import task_kernels

    status = {"Straight": task_kernels.straight_status, "Turn": task_kernels.turn_status}
    status_kernel = status.get(env_id.split("-")[1], task_kernels.climb_status)
    weights = {"action_rate": 0.5}
    fused, apart = gym.make(env_id, reward_weights=weights), gym.make(env_id, reward_weights=weights)
    base = apart.unwrapped
    assert fused.unwrapped._scores_in_kernel

    def score_apart(action: np.ndarray, failed: bool) -> tuple[bool, bool]:
        if failed:
            return False, False
        base._store_terms(base._reward_terms(action))
        base._streak = int(status_kernel(base._truth_row, base._cmd_row, base._streak))
        return base._streak >= base.success_window, base.terminate_on_success

    base._score_task = score_apart
    rng = np.random.default_rng(2)
    for env in (fused, apart):
        env.reset(seed=4)
    ends = 0
    for _ in range(120):
        action = rng.uniform(-1, 1, fused.action_space.shape).astype(np.float32)
        a, b = fused.step(action), apart.step(action)
        assert a[0].tobytes() == b[0].tobytes() and a[1:4] == b[1:4]
        assert fused.unwrapped._streak == apart.unwrapped._streak
        assert {k: v for k, v in a[4].items() if k != "position_ned_m"} == {
            k: v for k, v in b[4].items() if k != "position_ned_m"
        }
        if a[2] or a[3]:
            ends += 1
            assert fused.reset()[0].tobytes() == apart.reset()[0].tobytes()
    assert ends > 0  # failures (zero terms, the streak kept) are exercised


def test_stuck_and_dead_fins_change_the_motion() -> None:
    def heading_after(degradation: list) -> float:
        env = gym.make("FinUUV-Straight-v0", obs_mode="truth")
        env.reset(seed=0, options={"heading_deg": 0.0, "heading_command_deg": 0.0, "degradation": degradation})
        for _ in range(10):
            *_, info = env.step(np.array([1, 0, 0, 1, 0, 0], dtype=np.float32))
        return info["true_heading_deg"]

    assert abs(heading_after([])) < 0.5
    assert heading_after([{"kind": "dead_fin", "fin": "right"}]) > 20  # only the left fin pushes: nose to starboard
    assert heading_after([{"kind": "stuck_fin", "fin": "left", "thrust": 0.0}]) < -20  # only the right one: to port


def test_physical_failure_terminates_with_a_reason() -> None:
    env = gym.make("FinUUV-Straight-v0", obs_mode="truth")
    env.reset(seed=0, options={"degradation": [{"kind": "mass_error", "buoyancy_offset_n": 1.0}]})
    for _ in range(75):
        _, reward, terminated, truncated, info = env.step(np.zeros(6, dtype=np.float32))
        if terminated:
            break
    assert terminated and info["termination_reason"] == "surfaced" and reward < -5


def test_rgb_array_render() -> None:
    env = gym.make("FinUUV-Hover-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 5
    assert len(env.unwrapped._history["t"]) == 2  # reset and one step drawn
    env.close()
    quiet = gym.make("FinUUV-Hover-v0")  # without a render mode no step keeps a history
    quiet.reset(seed=0)
    quiet.step(quiet.action_space.sample())
    assert all(len(v) == 0 for v in quiet.unwrapped._history.values())


def test_discrete_action_mode() -> None:
    env = gym.make("FinUUV-Straight-v0", action_mode="discrete", obs_mode="truth")
    assert isinstance(env.action_space, gym.spaces.MultiDiscrete) and list(env.action_space.nvec) == [5, 5, 5, 5]
    env.reset(seed=0, options={"heading_deg": 0.0})
    for _ in range(10):
        *_, info = env.step(np.array([0, 2, 0, 2]))  # max-thrust set, zero bias, both fins
    assert info["speed_mps"] > 0.15
    with pytest.raises(ValueError, match="discrete action"):
        env.step(np.array([7, 0, 0, 0]))


def test_observation_modes_differ_only_by_the_estimate() -> None:
    obs = {}
    for mode in ("ekf", "truth", "raw_sensors"):
        env = gym.make("FinUUV-Climb-v0", obs_mode=mode)
        env.reset(seed=0, options={"pitch_command_deg": 15.0})
        for _ in range(8):
            o, *_ = env.step(np.array([1, 0.8, 0, 1, 0.8, 0], dtype=np.float32))
        obs[mode] = o
    assert not np.allclose(obs["ekf"], obs["truth"])  # sensors are noisy
    assert abs(obs["ekf"][1] - obs["truth"][1]) < np.radians(2.0)  # but the EKF pitch is close to the truth
    assert not np.allclose(obs["ekf"][:2], obs["raw_sensors"][:2])
    assert np.array_equal(obs["ekf"][14], obs["truth"][14])  # same task command


def test_the_true_navigation_row_s_specific_force_is_the_cycle_mean_of_the_textbook_one() -> None:
    """``rows.mean_specific_force`` against f_b = ν̇₁ + ω × ν₁ − Rᵀ(q)·[0, 0, g] written here with scipy's rotation,
    averaged over a record of random states; the row's other columns are left alone."""
    from scipy.spatial.transform import Rotation

    from fin_env.dynamics.packing import I_NU, I_QUAT, STATE_DIM
    from fin_env.envs.rows import N_NAV, NAV_ACCEL, mean_specific_force

    rng = np.random.default_rng(3)
    n_sub, gravity = 7, 9.81
    record_x, record_xdot = rng.normal(size=(n_sub, STATE_DIM)), rng.normal(size=(n_sub, STATE_DIM))
    quats = record_x[:, I_QUAT : I_QUAT + 4]
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    out = np.full(N_NAV, 7.0)
    mean_specific_force(record_x, record_xdot, gravity, out)
    body_to_ned = Rotation.from_quat(quats[:, [1, 2, 3, 0]])  # scipy: scalar last
    nu1, omega = record_x[:, I_NU : I_NU + 3], record_x[:, I_NU + 3 : I_NU + 6]
    textbook = record_xdot[:, I_NU : I_NU + 3] + np.cross(omega, nu1) - body_to_ned.inv().apply([0.0, 0.0, gravity])
    np.testing.assert_allclose(out[NAV_ACCEL : NAV_ACCEL + 3], textbook.mean(axis=0), rtol=0, atol=1e-12)
    others = np.delete(out, np.arange(NAV_ACCEL, NAV_ACCEL + 3))
    assert np.all(others == 7.0)
