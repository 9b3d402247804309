"""The model-predictive reference: its rollouts against the env itself, the solve, and the PolicyPredictor contract.

The oracle for the rollout model is the env: from the same snapshot, stepping the env through an action sequence
must earn the rewards the model predicts for it (true state, active degradation, delay queue, the task's reward).
Tiny K and H throughout; no timing.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

import fin_env  # noqa: F401  (registers the IDs)
from agents.evaluation import load_policy
from baselines.membership import MembershipController
from baselines.mpc import MPCConfig, MPCPolicy, SamplingPlanner, make_mpc_policy
from baselines.rollout import RolloutModel, nominal_start, oracle_start, state_from_estimate
from fin_env.config import ConfigError
from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT

TINY = {"samples": 6, "horizon": 3, "iterations": 2}
DEGRADED = [
    {"kind": "fin_efficiency", "fin": "left", "efficiency": 0.6},
    {"kind": "stuck_fin", "fin": "right", "thrust": 0.4, "lift": 0.1, "bias": -0.2},
    {"kind": "actuator_delay", "cycles": 2},
    {"kind": "bias_offset", "fin": "left", "offset_deg": 10.0},
    {"kind": "drag_scale", "scale": 1.4},
]


def started(env_id: str, seed: int = 3, steps: int = 2, degradation: object = None) -> gym.Env:
    """An env a few random steps into a seeded episode (so the delay queue and previous action are not zero)."""
    env = gym.make(env_id)
    env.reset(seed=seed, options={} if degradation is None else {"degradation": degradation})
    env.action_space.seed(seed)
    for _ in range(steps):
        env.step(env.action_space.sample())
    return env


def env_rewards(env: gym.Env, actions: np.ndarray) -> list[float]:
    """The env's own rewards for an action sequence from its current state (on a copy; the env is untouched)."""
    twin = copy.deepcopy(env.unwrapped)
    out = []
    for a in actions:
        _, reward, terminated, _, _ = twin.step(a)
        out.append(float(reward))
        if terminated:
            break
    return out


@pytest.mark.parametrize(
    ("env_id", "degradation"),
    [
        ("FinUUV-Straight-v0", None),
        ("FinUUV-Straight-v0", DEGRADED),
        ("FinUUV-Turn-v0", DEGRADED),
        ("FinUUV-Hover-v0", [{"kind": "stuck_fin", "fin": "front_left", "thrust": 0.3}]),
        ("FinUUV-Waypoint-v0", [{"kind": "actuator_delay", "cycles": 1}]),
    ],
)
def test_oracle_rollouts_earn_what_the_env_pays(env_id: str, degradation: object) -> None:
    """From the env's snapshot, each rollout's predicted rewards are the env's rewards for the same actions."""
    env = started(env_id, degradation=degradation)
    base = env.unwrapped
    model = RolloutModel(base, n_rollouts=3, horizon=4)
    actions = np.random.default_rng(0).uniform(-1.2, 1.2, (3, 4, base.action_space.shape[0]))  # some clipped
    rewards, ended = model.rewards(oracle_start(base), actions)
    for k in range(3):
        paid = env_rewards(env, actions[k])
        assert rewards[k, : len(paid)] == pytest.approx(paid, rel=1e-7, abs=1e-9)
        assert np.all(rewards[k, len(paid) :] == 0.0)  # nothing after the episode ended
        assert ended[k] in ((len(paid) - 1, -len(paid)) if len(paid) < 4 else (3, -4, 4))


@pytest.mark.parametrize("env_id", ["FinUUV-Turn-v0", "FinUUV-Hover-v0"])
def test_one_rollout_call_flies_what_a_cycle_by_cycle_batched_plant_flies_bit_for_bit(env_id: str) -> None:
    """The horizon in one plant call (``_rollout_cycles``) against ``BatchPlant.step_cycle`` once per cycle."""
    from fin_env.dynamics.batch import BatchPlant
    from fin_env.dynamics.lanes import LANES
    from fin_env.envs.rows import N_NAV, physical_failure, truth_row

    fin = "front_left" if env_id == "FinUUV-Hover-v0" else "left"
    env = started(env_id, degradation=[{"kind": "fin_efficiency", "fin": fin, "efficiency": 0.5}])
    base = env.unwrapped
    k, horizon = 2 * LANES + 3, 5  # two full lane blocks and a partial one
    model = RolloutModel(base, n_rollouts=k, horizon=horizon)
    start = oracle_start(base)
    actions = np.random.default_rng(1).uniform(-1.5, 1.5, (k, horizon, base.action_space.shape[0]))
    actions[3, 2:] = 1.0  # one rollout pushed hard (towards a failure code)
    truth, failure, _ = model.simulate(start, actions)

    reference = BatchPlant(base.vehicle, k)
    reference.params = np.tile(start.params, (k, 1))
    reference.states[:] = start.state
    thrust, lift, bias = (a.reshape(horizon, k, -1) for a in (model._thrust, model._lift, model._bias))
    efficiency = np.tile(start.degradation.efficiency, (k, 1))
    row = np.zeros(N_NAV)  # truth_row leaves the specific-force columns (truth mode fills them): 0, as the model's
    for h in range(horizon):
        reference.step_cycle(thrust[h], lift[h], bias[h], efficiency)
        for v in range(k):
            truth_row(reference.states[v], reference.record_x[v], reference.cycle_s, row)
            assert np.array_equal(row, truth[h, v], equal_nan=True), (h, v)
            code = physical_failure(reference.states[v], row, base.max_attitude_rad, base.max_depth_m)
            assert code == failure[h, v], (h, v)
    assert np.array_equal(reference.states, model.plant.states)
    assert np.allclose(model.plant.time_s, reference.time_s)


def test_the_nominal_model_ignores_the_degradation_the_oracle_knows() -> None:
    env = started("FinUUV-Straight-v0", degradation=DEGRADED)
    base = env.unwrapped
    nominal, oracle = nominal_start(base), oracle_start(base)
    assert nominal.degradation.is_nominal and not oracle.degradation.is_nominal
    assert oracle.queue.shape == (2, 6) and nominal.queue.shape == (0, 6)
    assert np.array_equal(oracle.state, base.plant.state)
    assert not np.array_equal(nominal.params, oracle.params)  # drag 1.4 is packed into the oracle's plant only


def test_state_from_estimate_reproduces_the_plant_state_from_the_truth() -> None:
    env = started("FinUUV-Straight-v0", steps=6)
    base = env.unwrapped
    state = state_from_estimate(base._truth_row)
    true = base.plant.state
    assert state[I_POS : I_POS + 3] == pytest.approx(true[I_POS : I_POS + 3], abs=1e-12)
    assert state[I_QUAT : I_QUAT + 4] == pytest.approx(true[I_QUAT : I_QUAT + 4], abs=1e-9)
    # the row holds the cycle-mean u (random actions accelerate the vehicle: about 0.01 m/s from the end value)
    assert state[I_NU] == pytest.approx(true[I_NU], abs=0.02)


def test_solve_is_deterministic_for_a_seed_and_depends_on_it() -> None:
    env = started("FinUUV-Straight-v0")
    obs = env.unwrapped._observation()
    first = make_mpc_policy("mpc-oracle", env, seed=4, **TINY).solve(0, obs)
    again = make_mpc_policy("mpc-oracle", env, seed=4, **TINY).solve(0, obs)
    other = make_mpc_policy("mpc-oracle", env, seed=5, **TINY).solve(0, obs)
    assert first.plan.tobytes() == again.plan.tobytes() and first.value == again.value
    assert first.plan.tobytes() != other.plan.tobytes()


def test_the_refined_plan_earns_more_than_the_initial_one_in_the_env() -> None:
    """On the true model a solve from an idle plan finds one the env itself pays more for."""
    env = started("FinUUV-Straight-v0", steps=0)
    base = env.unwrapped
    config = MPCConfig(samples=16, horizon=4, iterations=3, seed=1)
    model = RolloutModel(base, config.samples, config.horizon)
    planner = SamplingPlanner(model, config)
    initial = np.zeros((4, 6))
    result = planner.solve(oracle_start(base), initial, np.random.default_rng(0))
    assert result.value > result.initial_value
    assert list(result.values) == sorted(result.values)  # the best value never drops between iterations
    assert sum(env_rewards(env, result.plan)) > sum(env_rewards(env, initial))
    assert sum(env_rewards(env, result.plan)) == pytest.approx(result.value, rel=1e-9)  # no failure: value = return


def test_predictor_batches_rows_and_resets_on_episode_start() -> None:
    envs = [started("FinUUV-Climb-v0", seed=s) for s in (1, 2)]
    both = MPCPolicy(envs, oracle=True, config=MPCConfig(**TINY))
    singles = [MPCPolicy(e, oracle=True, config=MPCConfig(**TINY)) for e in envs]
    obs = np.stack([e.unwrapped._observation() for e in envs])
    actions, state = both.predict(obs, episode_start=np.array([True, True]))
    assert actions.shape == (2, 6) and actions.dtype == np.float32 and state is None
    for i, single in enumerate(singles):
        one, _ = single.predict(obs[i], episode_start=np.array([True]))
        assert one.shape == (6,) and np.array_equal(one, actions[i])
    # a warm-started solve differs from a fresh one; episode_start drops the warm start
    warm, _ = both.predict(obs)
    fresh, _ = both.predict(obs, episode_start=np.array([True, False]))
    assert np.array_equal(fresh[0], actions[0])
    assert not np.array_equal(warm[1], actions[1])
    with pytest.raises(ValueError, match="3 rows for 2 envs"):
        both.predict(np.zeros((3, obs.shape[1]), dtype=np.float32))


def test_the_prior_proposal_is_the_controller_flying_the_env() -> None:
    """The oracle's proposal: the membership controller's actions, closed loop, on a copy of the env itself."""
    env = started("FinUUV-Straight-v0", degradation=DEGRADED)
    base = env.unwrapped
    policy = make_mpc_policy("mpc-oracle", env, samples=4, horizon=5, iterations=1)
    plan = policy.prior_plan(0, policy.start(0), base._observation(), episode_start=True)
    controller, twin = MembershipController(base.vehicle), copy.deepcopy(base)
    obs, flown = base._observation(), []
    for h in range(5):
        action, _ = controller.predict(obs[None], episode_start=np.array([h == 0]))
        flown.append(np.clip(action[0], -1.0, 1.0))
        obs, *_ = twin.step(action[0])
    assert np.array_equal(plan, np.array(flown))


def test_load_policy_builds_both_variants_and_the_nominal_one_plans_the_four_fin_hover() -> None:
    env = started("FinUUV-Hover-v0")
    assert not load_policy("mpc", env).oracle and load_policy("mpc-oracle", env).oracle
    policy = make_mpc_policy("mpc", env, samples=4, horizon=2, iterations=1)
    action, _ = policy.predict(env.unwrapped._observation()[None], episode_start=np.array([True]))
    assert action.shape == (1, 12) and np.all(np.abs(action) <= 1.0)
    assert policy.last[0] is not None and np.isfinite(policy.last[0].value)


@pytest.mark.parametrize(
    ("settings", "field"),
    [({"samples": 1}, "samples"), ({"horizon": 0}, "horizon"), ({"iterations": 99}, "iterations"), ({"k": 2}, "k")],
)
def test_bad_settings_name_the_field(settings: dict[str, int], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        MPCConfig.from_kwargs(**settings)


def test_unknown_variant_and_discrete_env_are_refused() -> None:
    env = gym.make("FinUUV-Straight-v0")
    with pytest.raises(ConfigError, match="mpc-oracle"):
        make_mpc_policy("mpc-best", env)
    with pytest.raises(ConfigError, match="continuous"):
        MPCPolicy(gym.make("FinUUV-Straight-v0", action_mode="discrete"), oracle=True)


def test_the_robustness_benchmark_flies_both_variants_by_name() -> None:
    """``fin-env robustness --policies mpc,mpc-oracle``: built from the cell's env, one episode each (Turn, short)."""
    from agents.robustness import _Actor, check_policies, run_episode

    check_policies(["mpc", "mpc-oracle"], ["FinUUV-Turn-v0", "FinUUV-Hover-v0"])
    env = gym.make("FinUUV-Turn-v0")
    for name in ("mpc", "mpc-oracle"):
        actor = _Actor(name, env)
        assert isinstance(actor.model, MPCPolicy) and actor.model.oracle == (name == "mpc-oracle")
        metrics, _ = run_episode(env, actor, 10_000_000, [{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.6}])
        assert metrics["steps"] >= 1 and np.isfinite(metrics["return"])
        assert actor.model.last[0] is not None  # it planned every step of the episode it flew


@pytest.mark.parametrize("env_id", ["FinUUV-Straight-v0", "FinUUV-Hover-v0"])
def test_rollouts_flag_the_cycles_that_meet_the_success_condition(env_id: str) -> None:
    """``met`` is 1 exactly where the env's success streak grows (compiled task) or its status holds (hook task)."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=3)
    controller = MembershipController(env.unwrapped.vehicle)
    for k in range(40):  # settle under the controller, so that its next cycles meet the condition
        action, _ = controller.predict(obs[None], episode_start=np.array([k == 0]))
        obs, *_ = env.step(action[0])
    base = env.unwrapped
    twin, flown = copy.deepcopy(base), []
    twin_controller = copy.deepcopy(controller)
    twin_obs, expected = obs, []
    for _ in range(4):
        action, _ = twin_controller.predict(twin_obs[None], episode_start=np.array([False]))
        twin_obs, _, _, _, info = twin.step(action[0])
        flown.append(action[0])
        expected.append(1.0 if twin._streak > 0 or info["is_success"] else 0.0)
    actions = np.stack([np.stack(flown), np.full((4, base.action_space.shape[0]), -1.0)])
    model = RolloutModel(base, n_rollouts=2, horizon=4)
    model.rewards(oracle_start(base), actions)
    assert model.met[0].tolist() == expected and sum(expected) > 0
    planner = SamplingPlanner(model, MPCConfig(samples=2, horizon=4, success_bonus=2.0))
    plain = SamplingPlanner(model, MPCConfig(samples=2, horizon=4, success_bonus=0.0))
    gain = planner.values(oracle_start(base), actions) - plain.values(oracle_start(base), actions)
    assert gain[0] == pytest.approx(2.0 * sum(expected))


def test_hook_scored_tasks_get_the_smaller_budget_unless_set() -> None:
    from baselines.mpc import HOOK_TASK_BUDGET

    straight = MPCConfig.for_env(gym.make("FinUUV-Straight-v0"))
    hover = MPCConfig.for_env(gym.make("FinUUV-Hover-v0"))
    assert (straight.samples, straight.iterations) == (MPCConfig().samples, MPCConfig().iterations)
    assert (hover.samples, hover.iterations) == (HOOK_TASK_BUDGET["samples"], HOOK_TASK_BUDGET["iterations"])
    assert hover.samples < straight.samples
    assert MPCConfig.for_env(gym.make("FinUUV-Waypoint-v0"), samples=12).samples == 12


def test_each_task_gets_its_budget_and_an_unlisted_hook_task_the_hook_budget() -> None:
    from baselines.mpc import HOOK_TASK_BUDGET, TASK_BUDGETS
    from fin_env.envs.waypoint import WaypointEnv

    default = MPCConfig()
    turn = MPCConfig.for_env(gym.make("FinUUV-Turn-v0"))
    waypoint = MPCConfig.for_env(gym.make("FinUUV-Waypoint-v0"))
    climb = MPCConfig.for_env(gym.make("FinUUV-Climb-v0"))
    assert (turn.horizon, turn.samples) == (TASK_BUDGETS["TurnEnv"]["horizon"], default.samples)
    assert turn.horizon > default.horizon == climb.horizon
    assert (waypoint.horizon, waypoint.samples, waypoint.iterations) == (16, 96, 3)
    assert MPCConfig.for_env(gym.make("FinUUV-Turn-v0"), horizon=5).horizon == 5

    class MyWaypoint(WaypointEnv):  # a user's task with Python hooks, not in the table
        pass

    mine = MPCConfig.for_env(MyWaypoint())
    assert (mine.samples, mine.iterations, mine.horizon) == (
        HOOK_TASK_BUDGET["samples"],
        HOOK_TASK_BUDGET["iterations"],
        default.horizon,
    )


def test_a_rollout_that_ends_in_success_keeps_the_bonus_for_the_cycles_it_no_longer_flies() -> None:
    """Turn ends on success: settling must not earn less bonus than hovering near the target without settling."""
    base = gym.make("FinUUV-Turn-v0").unwrapped
    model = RolloutModel(base, n_rollouts=2, horizon=5)
    rewards = np.zeros((2, 5))
    ended = np.array([2, 5])  # rollout 0 succeeds in cycle 2 (streak complete), rollout 1 flies on
    model.met[:] = [[1, 1, 1, 0, 0], [1, 1, 0, 1, 1]]
    model.rewards = lambda start, actions: (rewards, ended)  # type: ignore[method-assign]
    planner = SamplingPlanner(model, MPCConfig(samples=2, horizon=5, success_bonus=1.0))
    values = planner.values(None, np.zeros((2, 5, 6)))  # type: ignore[arg-type]
    assert values.tolist() == [5.0, 4.0]
