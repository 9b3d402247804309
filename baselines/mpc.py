"""Sampling-based model-predictive control over the per-cycle fin actions: the reference every fin policy is held to.

Each step, the planner refines a plan of H fin cycles (each fin's thrust membership, lift membership and bias, the
env's continuous action) by MPPI: K action sequences are sampled around the current plan (Gaussian noise, clipped to
[−1, 1]; sequence 0 is the plan itself, sequence 1 the best so far), rolled out together on the package's batched
plant and scored with the task's own reward (``baselines.rollout.RolloutModel``, one call per iteration), and the
plan moves to their exponentially weighted mean (temperature × the spread of the returns). After ``iterations``
refinements the best sequence seen is the plan: its first action is applied, and the rest, shifted by one cycle,
warm-starts the next step. A rollout that fails is charged, besides the env's −10, the worst per-cycle reward of the
task for each cycle of the horizon it no longer flies (so ending early is never the cheap way out).

Two variants, both stateful SB3 ``PolicyPredictor``s that read their env's snapshot (``get_state``) each step:

- ``mpc``: plans on the nominal vehicle from the vehicle's own estimate (what an on-board planner could do);
- ``mpc-oracle``: plans on the true model, the active degradation included, from the true state: the reference.

Each solve draws its noise from a generator seeded by (``seed``, the episode's seed, the step): the same env state
and seed give the same action, whatever ran before.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from pydantic import Field, ValidationError

from baselines.membership import MembershipController
from baselines.rollout import PlanningStart, RolloutModel, nominal_start, oracle_start, scratch_env, start_snapshot
from fin_env.config import ConfigError, StrictModel, format_validation_error
from fin_env.envs.base import FinUUVEnv

__all__ = [
    "HOOK_TASK_BUDGET",
    "MPC_POLICIES",
    "MPCConfig",
    "MPCPolicy",
    "PlanResult",
    "SamplingPlanner",
    "TASK_BUDGETS",
    "make_mpc_policy",
]

MPC_POLICIES = ("mpc", "mpc-oracle")  # the policy names ``load_policy`` and the robustness benchmark accept


# The sampling budget where the task's reward runs in Python hooks (Hover, Waypoint: about 30 µs per rollout cycle,
# ten times the compiled tasks'): half the samples and one iteration fewer keep a solve within one fin cycle.
HOOK_TASK_BUDGET: dict[str, int] = {"samples": 96, "iterations": 3}

# Tasks whose manoeuvre outlasts the default horizon (H = 8 cycles, 3.2 s) plan twice as far ahead. Measured on the
# grid's episodes (README, "Model-predictive reference"): Turn with the left fin at 0.2 needs most of its 180° turn in
# view (episode 14 timed out at H = 8 and succeeded at H = 16; more samples or iterations also rescued it, at a higher
# return cost), Waypoint with a buoyancy error needs the climb back to its waypoint's depth (success 0.2 → 0.6 on
# seeds 0–4 at +0.1 N; K = 192 × 4 at H = 8 did not help). Both stay within one fin cycle (``fin-env bench --mpc``).
TASK_BUDGETS: dict[str, dict[str, int]] = {
    "TurnEnv": {"horizon": 16},
    "HoverEnv": HOOK_TASK_BUDGET,
    "WaypointEnv": {**HOOK_TASK_BUDGET, "horizon": 16},
}


class MPCConfig(StrictModel):
    """The planner's settings (the defaults solve a step within one fin cycle on 2 cores: ``fin-env bench --mpc``).

    ``for_env`` gives each task its budget (``TASK_BUDGETS``; a task scored in Python hooks that is not listed gets
    the smaller ``HOOK_TASK_BUDGET``) unless the caller sets it.
    """

    samples: int = Field(default=192, ge=2, le=8192, description="K, action sequences per iteration, in [2, 8192].")
    horizon: int = Field(default=8, ge=1, le=100, description="H, fin cycles planned ahead, in [1, 100].")
    iterations: int = Field(default=4, ge=1, le=50, description="Refinements per step, in [1, 50].")
    noise_std: float = Field(default=0.35, gt=0.0, le=2.0, description="Std of the first iteration's noise, (0, 2].")
    noise_decay: float = Field(default=0.6, gt=0.0, le=1.0, description="Noise std factor per iteration, (0, 1].")
    temperature: float = Field(
        default=0.1, gt=0.0, le=100.0, description="MPPI temperature as a fraction of the returns' spread, (0, 100]."
    )
    held_fraction: float = Field(
        default=0.5, ge=0.0, le=1.0, description="Share of the samples whose noise is held over the horizon, [0, 1]."
    )
    success_bonus: float = Field(
        default=1.0,
        ge=0.0,
        le=100.0,
        description="Planning value per planned cycle that meets the task's success condition, [0, 100].",
    )
    prior: Literal["membership", "none"] = Field(
        default="membership",
        description="A proposal sampled every iteration: the membership controller flown closed loop (or none).",
    )
    seed: int = Field(default=0, ge=0, le=2**32 - 1, description="Seed of the sampling noise, in [0, 2**32 - 1].")

    @classmethod
    def for_env(cls, env: gym.Env[Any, Any], source: str = "MPCConfig", **kwargs: Any) -> MPCConfig:
        """``from_kwargs`` with the budget defaults of ``env``'s task (``TASK_BUDGETS``, see the class docstring)."""
        base = env.unwrapped
        hooks = isinstance(base, FinUUVEnv) and not base._scores_in_kernel
        budget = TASK_BUDGETS.get(type(base).__name__, HOOK_TASK_BUDGET if hooks else {})
        return cls.from_kwargs(source, **{**budget, **kwargs})

    @classmethod
    def from_kwargs(cls, source: str = "MPCConfig", **kwargs: Any) -> MPCConfig:
        """Validate keyword settings, raising ``ConfigError`` naming each bad field, its value and the allowed range."""
        try:
            return cls(**kwargs)
        except ValidationError as exc:
            raise ConfigError(format_validation_error(source, exc)) from None


@dataclass(frozen=True)
class PlanResult:
    """A solve: the plan (H, 3·n_fins), its planning value, the initial plan's value, the best value per iteration."""

    plan: np.ndarray
    value: float
    initial_value: float
    values: tuple[float, ...]


class SamplingPlanner:
    """MPPI over a ``RolloutModel`` (see the module docstring)."""

    def __init__(self, model: RolloutModel, config: MPCConfig) -> None:
        if model.n_rollouts != config.samples or model.horizon != config.horizon:
            raise ConfigError(
                f"model: K = {model.n_rollouts}, H = {model.horizon} must equal the config's samples = "
                f"{config.samples}, horizon = {config.horizon}"
            )
        self.model, self.config = model, config
        env = model.env
        # the worst reward of a cycle: every bounded term at its cap (4), effort and action rate at theirs
        self.worst_cycle_reward = -4.0 * float(np.sum(np.abs(env._weights)))

    def values(self, start: PlanningStart, actions: np.ndarray) -> np.ndarray:
        """The planning value of each sequence (K,): the env's return over the horizon plus bonus, less failures.

        A failure is charged extra (see the module docstring); ``success_bonus`` is added for each cycle that meets
        the task's success condition (the reward prices errors on its own scales; the bonus makes the plan hold the
        success tolerances the benchmark counts).
        """
        rewards, ended = self.model.rewards(start, actions)
        failed_in = np.where(ended < 0, -ended - 1, self.model.horizon)
        lost = np.where(ended < 0, self.model.horizon - 1 - failed_in, 0)
        # a rollout whose episode ended in success (a task that ends on success) meets the condition from then on:
        # without those cycles the bonus would pay for staying near the target instead of settling on it
        succeeded = (ended >= 0) & (ended < self.model.horizon)
        settled = np.where(succeeded, self.model.horizon - 1 - ended, 0)
        bonus = self.config.success_bonus * (self.model.met.sum(axis=1) + settled)
        return rewards.sum(axis=1) + self.worst_cycle_reward * lost + bonus

    def solve(
        self,
        start: PlanningStart,
        initial_plan: np.ndarray,
        rng: np.random.Generator,
        proposal: np.ndarray | None = None,
    ) -> PlanResult:
        """Refine ``initial_plan`` (H, 3·n_fins) from ``start``; returns the best plan seen and its value.

        ``proposal`` (H, 3·n_fins), if given, is one more sequence evaluated in every iteration (the prior's).
        """
        c, k = self.config, self.model.n_rollouts
        shape = (self.model.horizon, self.model.action_dim)
        if initial_plan.shape != shape or (proposal is not None and proposal.shape != shape):
            raise ValueError(f"initial_plan and proposal: expected shape {shape}")
        mean = np.clip(np.asarray(initial_plan, dtype=np.float64), -1.0, 1.0)
        best, best_value, initial_value = mean.copy(), -np.inf, 0.0
        history = []
        std = c.noise_std
        held = int(round(c.held_fraction * k))
        for i in range(c.iterations):
            noise = rng.standard_normal((k, *shape))
            noise[:held] = noise[:held, :1]  # one noise vector per sequence, held over the horizon
            samples = np.clip(mean + std * noise, -1.0, 1.0)
            samples[0] = mean
            if i > 0:
                samples[1] = best
            if proposal is not None:
                samples[k - 1] = proposal
            values = self.values(start, samples)
            if i == 0:
                initial_value = float(values[0])
            top = int(np.argmax(values))
            if values[top] > best_value:
                best, best_value = samples[top].copy(), float(values[top])
            history.append(best_value)
            spread = float(values.max() - values.min())
            weights = np.exp((values - values.max()) / (c.temperature * spread + 1e-12))
            mean = np.tensordot(weights / weights.sum(), samples, axes=1)
            std *= c.noise_decay
        return PlanResult(best, best_value, initial_value, tuple(history))


class MPCPolicy:
    """The MPC as a stateful SB3 ``PolicyPredictor`` over one env per observation row.

    Args:
        envs: the env (or one env per row of the batched observations) whose snapshot each step plans from; any
            wrapper of a ``FinUUVEnv`` (continuous actions).
        oracle: plan on the true model and state (``mpc-oracle``), or on the nominal model from the estimate (``mpc``).
        config: the planner's settings.

    Raises:
        ConfigError: an env that is not a FinUUV env with continuous actions, or envs of different tasks or vehicles.
    """

    def __init__(
        self, envs: gym.Env[Any, Any] | Sequence[gym.Env[Any, Any]], oracle: bool, config: MPCConfig | None = None
    ) -> None:
        env_list = [envs] if isinstance(envs, gym.Env) else list(envs)
        if not env_list:
            raise ConfigError("envs: pass at least one env")
        bases = [e.unwrapped for e in env_list]
        for base in bases:
            if not isinstance(base, FinUUVEnv) or base.action_mode != "continuous":
                raise ConfigError(f"envs: {base!r} is not a FinUUV env with action_mode 'continuous'")
        first: FinUUVEnv = bases[0]  # type: ignore[assignment]
        if any(type(b) is not type(first) or b.vehicle != first.vehicle for b in bases):
            raise ConfigError("envs: every env must be the same task on the same vehicle")
        self.bases: list[FinUUVEnv] = bases  # type: ignore[assignment]
        self.oracle = oracle
        self.config = config or MPCConfig()
        self.model = RolloutModel(first, self.config.samples, self.config.horizon)
        self.planner = SamplingPlanner(self.model, self.config)
        self.observation_space, self.action_space = first.observation_space, first.action_space
        self._plans: list[np.ndarray | None] = [None] * len(bases)
        self.last: list[PlanResult | None] = [None] * len(bases)
        use_prior = self.config.prior == "membership"
        self.priors = [MembershipController(first.vehicle) for _ in bases] if use_prior else []
        self._twin = scratch_env(first) if use_prior else None  # flies the prior's proposal

    @property
    def name(self) -> str:
        """``mpc-oracle`` or ``mpc``."""
        return "mpc-oracle" if self.oracle else "mpc"

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget the warm-start plans (of the rows where ``mask`` is set; default all): a new episode."""
        for i in range(len(self._plans)):
            if mask is None or bool(mask[i]):
                self._plans[i], self.last[i] = None, None

    def start(self, index: int = 0) -> PlanningStart:
        """Where row ``index``'s next plan starts (its env's snapshot, through the variant's model)."""
        base = self.bases[index]
        return oracle_start(base) if self.oracle else nominal_start(base)

    def solve(self, index: int = 0, observation: np.ndarray | None = None, episode_start: bool = False) -> PlanResult:
        """Plan for row ``index`` from its env's current state (warm-started by the previous step's plan).

        With the ``membership`` prior, ``observation`` (row ``index``'s, required then) drives the controller, which
        runs alongside as if it flew (``episode_start`` resets its integrators); its closed-loop proposal over the
        horizon (``prior_plan``) is sampled in every iteration and starts the plan where there is no previous one.
        """
        start = self.start(index)
        snap = start.snapshot
        shape = (self.config.horizon, self.model.action_dim)
        proposal = None
        if self.priors:
            if observation is None:
                raise ValueError("observation: the membership prior needs row index's observation")
            proposal = self.prior_plan(index, start, observation, episode_start)
        plan = self._plans[index]
        if plan is None or int(snap["steps"]) == 0:
            plan = np.zeros(shape) if proposal is None else proposal
        episode_seed = snap.get("np_random_seed")
        episode_seed = episode_seed if isinstance(episode_seed, int) and episode_seed >= 0 else 0
        rng = np.random.default_rng([self.config.seed, episode_seed, int(snap["steps"])])
        result = self.planner.solve(start, plan, rng, proposal)
        self._plans[index] = np.concatenate((result.plan[1:], result.plan[-1:]), axis=0)
        self.last[index] = result
        return result

    def prior_plan(self, index: int, start: PlanningStart, observation: np.ndarray, episode_start: bool) -> np.ndarray:
        """The controller's action sequence over the horizon, closed loop on a twin env restored to ``start``.

        The live controller of row ``index`` acts on ``observation`` (one step, as if flying); a copy of it then
        flies the twin (the oracle's model, or the nominal vehicle from the estimate) for the rest of the horizon.
        """
        controller = self.priors[index]
        action, _ = controller.predict(observation[None], episode_start=np.array([episode_start]))
        twin, horizon = self._twin, self.config.horizon
        assert twin is not None
        plan = np.empty((horizon, self.model.action_dim))
        plan[0] = action[0]
        if horizon > 1:
            copy_of = copy.deepcopy(controller, {id(controller.vehicle): controller.vehicle})
            twin.set_state(start_snapshot(start))
            for h in range(1, horizon):
                obs, _, terminated, _, _ = twin.step(plan[h - 1])
                if terminated:
                    plan[h:] = plan[h - 1]
                    break
                plan[h] = copy_of.predict(obs[None])[0][0]
        return np.clip(plan, -1.0, 1.0)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """One planned action per observation row (the rows are the envs' current observations, in order).

        ``episode_start`` (or an env at step 0) drops that row's warm start. ``deterministic`` is accepted for the
        interface: a solve is a function of the env state and ``seed`` either way.

        Raises:
            ValueError: a batch of observations whose size is not the number of envs.
        """
        obs = np.asarray(observation)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if batch.shape[0] != len(self.bases):
            raise ValueError(f"observation: {batch.shape[0]} rows for {len(self.bases)} envs (one row per env)")
        if episode_start is not None:
            self.reset(np.asarray(episode_start, dtype=bool).reshape(-1))
        starts = np.array([b._steps == 0 for b in self.bases]) if episode_start is None else episode_start
        starts = np.asarray(starts, dtype=bool).reshape(-1)
        actions = np.stack([self.solve(i, batch[i], bool(starts[i])).plan[0] for i in range(len(self.bases))])
        actions = actions.astype(np.float32)
        return (actions[0] if single else actions), state


def make_mpc_policy(name: str, env: gym.Env[Any, Any], seed: int = 0, **settings: Any) -> MPCPolicy:
    """``mpc`` or ``mpc-oracle`` on ``env`` (``MPCConfig`` settings as keywords).

    Raises:
        ConfigError: an unknown name or a bad setting.
    """
    if name not in MPC_POLICIES:
        raise ConfigError(f"policy = {name!r}: the MPC variants are {list(MPC_POLICIES)}")
    config = MPCConfig.for_env(env, f"policy {name}", **{"seed": seed, **settings})
    return MPCPolicy(env, oracle=name == "mpc-oracle", config=config)
