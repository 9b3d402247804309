"""The native vector env against N single envs, its Gymnasium semantics, and the SB3 adapter."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import fin_env  # noqa: F401
from fin_env._compile import JIT_ENABLED
from fin_env.config import ConfigError
from fin_env.envs.hover import HoverEnv
from fin_env.envs.vector import FinUUVVectorEnv, NativeUnsupported

MIXED_DEGRADATION = [
    {"kind": "fin_efficiency", "fin": "random", "efficiency": {"uniform": [0.2, 1.0]}, "probability": 0.7},
    {"kind": "stuck_fin", "fin": "random", "thrust": 0.5, "bias": -0.3, "probability": 0.3},
    {"kind": "drag_scale", "scale": {"uniform": [1.0, 1.85]}, "probability": 0.5},
    {"kind": "water_current", "speed_mps": {"uniform": [0.0, 0.05]}, "probability": 0.3},
    {"kind": "sensor_noise", "scale": {"uniform": [0.5, 2.0]}, "probability": 0.5},
    {"kind": "bias_offset", "fin": "random", "offset_deg": {"uniform": [-5.0, 5.0]}, "probability": 0.3},
]


def _rollout_pair(env_id: str, n: int, steps: int, seed: int = 7, rows: list[int] | None = None, **kwargs):
    """Step a native vector env and gym.make envs (NEXT_STEP autoreset by hand) with the same random actions.

    ``rows``: the sub-envs that get a single env to compare with (default all n); sub-env i's has seed ``seed + i``.
    """
    venv = gym.make_vec(env_id, num_envs=n, **kwargs)
    rows = list(range(n)) if rows is None else rows
    singles = [gym.make(env_id, **kwargs) for _ in rows]
    obs_v, _ = venv.reset(seed=seed)
    obs_s = np.stack([e.reset(seed=seed + i)[0] for i, e in zip(rows, singles, strict=True)])
    records = [(obs_v[rows], obs_s)]
    rng = np.random.default_rng(seed)
    done = [False] * len(rows)
    rewards_v, rewards_s, flags_v, flags_s, success_v, success_s = [], [], [], [], [], []
    for _ in range(steps):
        actions = rng.uniform(-1.0, 1.0, venv.action_space.shape).astype(np.float32)
        actions[:, 0::3] = np.abs(actions[:, 0::3])  # mostly forward thrust, so episodes move and end variously
        o, r, te, tr, info = venv.step(actions)
        o, r, te, tr = o[rows], r[rows], te[rows], tr[rows]
        row_obs, row_r, row_flags, row_success = [], [], [], []
        for i, env in enumerate(singles):
            if done[i]:
                oi, _ = env.reset()
                ri, tei, tri, succ = 0.0, False, False, False
            else:
                oi, ri, tei, tri, inf = env.step(actions[rows[i]])
                succ = inf["is_success"]
            done[i] = tei or tri
            row_obs.append(oi)
            row_r.append(ri)
            row_flags.append((tei, tri))
            row_success.append(succ)
        records.append((o, np.stack(row_obs)))
        rewards_v.append(r)
        rewards_s.append(row_r)
        flags_v.append(list(zip(te.tolist(), tr.tolist(), strict=True)))
        flags_s.append(row_flags)
        success_v.append(info["is_success"][rows].tolist())
        success_s.append(row_success)
    venv.close()
    return records, np.array(rewards_v), np.array(rewards_s), flags_v, flags_s, success_v, success_s


def _assert_reproduces(result) -> None:
    records, rewards_v, rewards_s, flags_v, flags_s, success_v, success_s = result
    for k, (ov, os_) in enumerate(records):
        np.testing.assert_allclose(ov, os_, rtol=1e-5, atol=1e-5, err_msg=f"observation of step {k}")
    np.testing.assert_allclose(rewards_v, rewards_s, rtol=0, atol=1e-9)
    assert flags_v == flags_s
    assert success_v == success_s


@pytest.mark.parametrize("env_id", ["FinUUV-Straight-v0", "FinUUV-Turn-v0", "FinUUV-Climb-v0"])
def test_vector_env_reproduces_single_envs_with_seeds_s_to_s_plus_n(env_id):
    result = _rollout_pair(env_id, n=3, steps=90, degradation=MIXED_DEGRADATION)
    _assert_reproduces(result)
    flags = [f for step in result[3] for f in step]
    assert any(te or tr for te, tr in flags), "the rollout must cross at least one autoreset"


@pytest.mark.parametrize(("n", "rows"), [(1, [0]), (130, [0, 15, 16, 129])])
def test_vector_env_reproduces_single_envs_at_one_env_and_across_parallel_lane_blocks(n, rows):
    """N = 1 takes the plant's per-vehicle kernel; 130 envs run the fused plant + INS kernel in parallel over blocks
    of 16 vehicles (rows 15/16 straddle a block edge, 129 is alone in the last, partly idle block)."""
    result = _rollout_pair("FinUUV-Straight-v0", n=n, steps=25, rows=rows, degradation=MIXED_DEGRADATION)
    _assert_reproduces(result)


@pytest.mark.parametrize(("obs_mode", "n", "rows"), [("truth", 18, [1, 17]), ("raw_sensors", 2, None)])
def test_vector_env_reproduces_single_envs_in_other_observation_modes(obs_mode, n, rows):
    """Truth observations are a flag of the fused step: 18 envs put row 17 in a second block of vehicles."""
    _assert_reproduces(_rollout_pair("FinUUV-Straight-v0", n=n, steps=20, rows=rows, obs_mode=obs_mode))


def test_vector_env_reproduces_the_shared_action_rate_term():
    result = _rollout_pair(
        "FinUUV-Straight-v0", 3, 80, degradation=MIXED_DEGRADATION, reward_weights={"action_rate": 0.5}
    )
    _assert_reproduces(result)


def test_vector_env_reproduces_actuator_delay():
    delayed = [  # a stuck fin holds its command before the delay: the two together in some rows
        {"kind": "actuator_delay", "cycles": 2, "probability": 0.5},
        {"kind": "stuck_fin", "fin": "random", "thrust": 0.5, "bias": -0.3, "probability": 0.5},
    ]
    _assert_reproduces(_rollout_pair("FinUUV-Straight-v0", n=3, steps=12, degradation=delayed))


def test_the_sensor_rate_ekf_has_no_native_env_and_make_vec_warns_once_and_returns_single_envs():
    sensor_rate = {"ekf": {"mode": "sensor_rate"}}
    with pytest.raises(NativeUnsupported, match=r"sensors\.ekf\.mode = 'sensor_rate'.*vectorization_mode='sync'"):
        FinUUVVectorEnv("FinUUV-Straight-v0", num_envs=2, sensors=sensor_rate)
    with pytest.warns(UserWarning, match="SyncVectorEnv") as warned:
        venv = gym.make_vec("FinUUV-Straight-v0", num_envs=2, sensors=sensor_rate, autoreset_mode="SameStep")
    assert len(warned) == 1
    assert isinstance(venv, gym.vector.SyncVectorEnv) and venv.autoreset_mode == AutoresetMode.SAME_STEP
    obs, _ = venv.reset(seed=3)
    single = gym.make("FinUUV-Straight-v0", sensors=sensor_rate)
    first, _ = single.reset(seed=4)
    np.testing.assert_array_equal(obs[1], first)  # sub-env i is gym.make(ID) seeded with seed + i
    assert venv.envs[0].spec.max_episode_steps == 75
    venv.close()
    single.close()
    # the truth observation never runs the INS, so any INS configuration has the native env there
    truth = gym.make_vec("FinUUV-Straight-v0", num_envs=2, sensors=sensor_rate, obs_mode="truth")
    assert isinstance(truth, FinUUVVectorEnv)
    truth.close()


def test_make_vec_returns_the_native_env_with_batched_spaces_and_metadata():
    venv = gym.make_vec("FinUUV-Straight-v0", num_envs=4)
    assert isinstance(venv, FinUUVVectorEnv)
    assert venv.observation_space.shape == (4, 26) and venv.action_space.shape == (4, 6)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.max_episode_steps == 75
    obs, _ = venv.reset(seed=0)
    assert obs.dtype == np.float32 and venv.observation_space.contains(obs)
    venv.close()


def test_tasks_without_kernels_have_no_native_vector_env():
    with pytest.raises(ConfigError, match="no compiled task kernels"):
        FinUUVVectorEnv(HoverEnv, num_envs=2)
    venv = gym.make_vec("FinUUV-Hover-v0", num_envs=2)
    assert isinstance(venv, gym.vector.SyncVectorEnv)
    venv.close()


def test_bad_actions_and_arguments_raise_errors_that_name_them():
    venv = FinUUVVectorEnv("FinUUV-Straight-v0", num_envs=2)
    venv.reset(seed=0)
    actions = np.zeros((2, 6), dtype=np.float32)
    actions[1, 4] = np.nan
    before = venv.plant.states.copy(), venv.plant.time_s.copy(), venv._steps.copy()
    with pytest.raises(ValueError, match=r"action\[4\] \(lift of fin 1\)"):
        venv.step(actions)
    after = venv.plant.states, venv.plant.time_s, venv._steps
    assert all(np.array_equal(b, a) for b, a in zip(before, after, strict=True))  # raised before anything moved
    huge = np.full((2, 6), 1e308)  # finite entries whose sum overflows: clipped to 1, not refused
    obs, *_ = venv.step(huge)
    np.testing.assert_array_equal(obs[:, -6:], 1.0)
    one = FinUUVVectorEnv("FinUUV-Straight-v0", num_envs=1)  # one vehicle: the path outside the fused kernel
    one.reset(seed=0)
    with pytest.raises(ValueError, match=r"action\[0\] \(thrust of fin 0\)"):
        one.step(np.full((1, 6), np.inf))
    assert one._steps[0] == 0 and one.plant.time_s[0] == 0.0
    many = FinUUVVectorEnv("FinUUV-Straight-v0", num_envs=130)  # at least SERIAL_BELOW: the parallel kernel
    many.reset(seed=0)
    bad = np.zeros((130, 6))
    bad[129, 2] = -np.inf
    with pytest.raises(ValueError, match=r"action\[2\] \(bias of fin 0\)"):
        many.step(bad)
    assert not many._steps.any() and not many.plant.time_s.any()
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 6)))
    with pytest.raises(ConfigError, match="num_envs"):
        FinUUVVectorEnv("FinUUV-Straight-v0", num_envs=0)
    with pytest.raises(ConfigError, match="action_mode"):
        FinUUVVectorEnv("FinUUV-Straight-v0", num_envs=2, action_mode="discrete")
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.ones(3, bool)})


def test_same_step_autoreset_reports_the_final_observation_and_resets_at_once():
    venv = FinUUVVectorEnv("FinUUV-Straight-v0", num_envs=2, max_episode_steps=3, autoreset_mode="SameStep")
    first, _ = venv.reset(seed=3)
    actions = np.tile(np.array([0.8, 0, 0, 0.8, 0, 0], np.float32), (2, 1))
    for _ in range(2):
        _, _, _, truncated, info = venv.step(actions)
        assert not truncated.any() and "final_obs" not in info
    obs, _, _, truncated, info = venv.step(actions)
    assert truncated.all() and info["_final_obs"].all()
    assert not np.allclose(info["final_obs"][0], obs[0])  # obs is already the next episode's first observation
    np.testing.assert_array_equal(obs[:, -6:], 0.0)  # a fresh episode has no previous action
    assert np.all(venv._steps == 0)


def test_reset_mask_resets_only_the_masked_sub_envs():
    venv = FinUUVVectorEnv("FinUUV-Straight-v0", num_envs=3)
    venv.reset(seed=0)
    actions = np.tile(np.array([0.8, 0, 0, 0.8, 0, 0], np.float32), (3, 1))
    for _ in range(4):
        venv.step(actions)
    before = venv.plant.states.copy()
    venv.reset(options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(venv.plant.states[[0, 2]], before[[0, 2]])
    assert venv._steps.tolist() == [4, 0, 4]


def test_sb3_adapter_trains_ppo_and_follows_sb3_conventions():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.callbacks import RewardTermsCallback
    from fin_env.envs.sb3 import make_sb3_vec_env

    env = VecMonitor(make_sb3_vec_env("FinUUV-Straight-v0", n_envs=4, seed=0, env_kwargs={"degradation": None}))
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256, callback=RewardTermsCallback())
    assert model.num_timesteps >= 256
    raw = make_sb3_vec_env("FinUUV-Straight-v0", n_envs=2, seed=5)
    obs = raw.reset()
    assert obs.shape == (2, 26)
    ended = None
    for _ in range(80):
        obs, rewards, dones, infos = raw.step(np.tile(np.array([0.8, 0, 0, 0.8, 0, 0], np.float32), (2, 1)))
        assert rewards.shape == (2,) and len(infos) == 2 and "reward_heading" in infos[0]
        if dones.any():
            ended = infos[int(np.flatnonzero(dones)[0])]
            break
    assert ended is not None and "terminal_observation" in ended and ended["TimeLimit.truncated"]
    again = make_sb3_vec_env("FinUUV-Straight-v0", n_envs=2, seed=5)
    first = again.reset()
    np.testing.assert_array_equal(first, make_sb3_vec_env("FinUUV-Straight-v0", n_envs=2, seed=5).reset())


def _sub_env_info(info: dict, i: int) -> dict:
    """Sub-env i's entries of a batched info (the keys its ``_key`` masks mark; nested dicts likewise)."""
    return {
        k: _sub_env_info(v, i) if isinstance(v, dict) else v[i]
        for k, v in info.items()
        if not k.startswith(("_", "final")) and info[f"_{k}"][i]
    }


def test_sb3_adapter_infos_carry_every_info_key_of_the_vector_env_per_sub_env():
    from fin_env.envs.sb3 import FinUUVSB3VecEnv

    kwargs = {"degradation": [{"kind": "mass_error", "buoyancy_offset_n": 1.0, "probability": 0.5}]}
    adapter = FinUUVSB3VecEnv("FinUUV-Straight-v0", 6, **kwargs)
    picked = FinUUVSB3VecEnv("FinUUV-Straight-v0", 6, info_keys=["is_success", "termination_reason"], **kwargs)
    venv = FinUUVVectorEnv("FinUUV-Straight-v0", num_envs=6, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    adapter.seed(3)
    picked.seed(3)
    adapter.reset()
    picked.reset()
    venv.reset(seed=3)
    actions = np.zeros((6, 6), dtype=np.float32)
    reasons = set()
    for _ in range(40):
        _, _, dones, infos = adapter.step(actions)
        _, _, _, picked_infos = picked.step(actions)
        _, _, terminated, truncated, info = venv.step(actions)
        np.testing.assert_array_equal(dones, terminated | truncated)
        for i in range(6):
            expected = _sub_env_info(info, i)
            got = {k: v for k, v in infos[i].items() if k not in ("terminal_observation", "TimeLimit.truncated")}
            assert got.keys() == expected.keys()
            assert all(np.array_equal(got[k], expected[k]) for k in got if k != "degradation")
            assert got["degradation"] == expected["degradation"]
            assert picked_infos[i].keys() - {"terminal_observation", "TimeLimit.truncated"} == {
                k for k in ("is_success", "termination_reason") if k in expected
            }
            if dones[i]:
                np.testing.assert_array_equal(infos[i]["terminal_observation"], info["final_obs"][i])
                assert infos[i]["TimeLimit.truncated"] == bool(truncated[i] and not terminated[i])
        reasons |= {x.get("termination_reason") for x in infos} - {None}
    assert reasons == {"surfaced"}  # some vehicles failed, so the sparse key was exercised


_ONE_ENV = """
import numpy as np, gymnasium as gym, fin_env
venv = gym.make_vec("FinUUV-Straight-v0", num_envs=1)
venv.reset(seed=0)
for _ in range(3):
    venv.step(np.zeros(venv.action_space.shape, dtype=np.float32))
print("stepped")
"""


@pytest.mark.skipif(not JIT_ENABLED, reason="the on-disk cache belongs to the compiled path")
def test_a_vector_env_of_one_steps_on_kernels_loaded_from_the_cache() -> None:
    """One env takes the fused step, whose kernel reads numba's threading layer; its plant starts no threads, and code
    loaded from the on-disk cache does not start the layer either (this crashed with a segmentation fault). Run twice
    in fresh processes of this session's cache: the second loads what the first (or an earlier test) compiled."""
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", _ONE_ENV], capture_output=True, text=True, timeout=600)
        assert done.returncode == 0 and done.stdout.strip() == "stepped", (done.returncode, done.stderr[-2000:])
