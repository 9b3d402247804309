"""Batched rollouts of K fin-action sequences on the package's own plant, scored with the task's own reward.

``RolloutModel`` is what a sampling planner (``baselines.mpc``) asks "what would these K action sequences earn from
here?". It owns one ``BatchPlant`` of K vehicles and, per call, runs:

- the env's actuator path on every rollout's action of every cycle (clip to [−1, 1], then ``actuators.actuate``:
  stuck fins hold their command, an actuator delay passes the commands through a copy of the env's queue, per-fin
  memberships and bias β = a·β_max + offset), for all K·H rows in one compiled call;
- one call of the batched plant for the whole horizon (``_rollout_cycles``: each block of vehicles flies its H cycles
  with the plant's own block kernel, ``lanes.lane_block``, that ``BatchPlant.step_cycle`` runs; no second copy of the
  physics), writing the true navigation rows and failure codes (``rows.truth_row``, ``rows.physical_failure``);

then scores every rollout with the task's own reward: the compiled task kernels (``task_kernels.task_step_row``,
Straight, Turn, Climb) or, for the tasks with Python reward hooks (Hover, Waypoint), those hooks on a scratch copy
of the env. A rollout ends where the env's episode would: a physical failure (reward −10, then nothing) or a success
that terminates the task. Where the planner starts (``PlanningStart``) decides the model: ``oracle_start`` is the
env's true state with its active degradation, ``nominal_start`` the vehicle's own estimate on the nominal vehicle.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fin_env._compile import jit, prange, row_view
from fin_env.degradation import ActiveDegradation
from fin_env.dynamics.batch import BatchPlant
from fin_env.dynamics.lanes import LANES, lane_block, n_lane_blocks
from fin_env.dynamics.packing import I_NU, I_POS, I_QUAT, STATE_DIM, pack_params
from fin_env.dynamics.rigid_body import quaternion_from_euler
from fin_env.envs.actuators import actuate, actuator_table
from fin_env.envs.base import Commands, FinUUVEnv
from fin_env.envs.episode_state import restore_episode_state
from fin_env.envs.rewards import action_rate
from fin_env.envs.rows import (
    N_NAV,
    NAV_DEPTH_RATE,
    NAV_HEADING,
    NAV_P,
    NAV_PITCH,
    NAV_POS,
    NAV_ROLL,
    NAV_SPEED,
    physical_failure,
    truth_row,
)
from fin_env.envs.spaces import clip_action
from fin_env.envs.task_kernels import task_step_row
from fin_env.snapshot import plain, restore

__all__ = [
    "FAILURE_REWARD",
    "PlanningStart",
    "RolloutModel",
    "nominal_start",
    "oracle_start",
    "scratch_env",
    "start_snapshot",
    "state_from_estimate",
]

FAILURE_REWARD = -10.0  # the env's reward in the cycle a physical failure ends the episode


@dataclass(frozen=True)
class PlanningStart:
    """What a plan starts from: the vehicle's state and model, and the episode's task state, at this cycle.

    Attributes:
        state: (13,) plant state ``[x, y, z, q0..q3, u, v, w, p, q, r]``.
        params: (P,) packed plant parameters (``packing.pack_params``; the oracle's include the degradation).
        degradation: the actuator side of the model: efficiency, stuck fins, bias offsets, delay.
        queue: (delay_cycles, 3·n_fins) commands issued but not acting yet, oldest first.
        snapshot: the env's ``get_state()`` (commands, task progress, success streak, step count, previous action).
    """

    state: np.ndarray
    params: np.ndarray
    degradation: ActiveDegradation
    queue: np.ndarray
    snapshot: dict[str, Any]

    @property
    def prev_action(self) -> np.ndarray:
        """The action applied in the last cycle (the action-rate term's reference)."""
        return np.asarray(self.snapshot["rows"]["_prev_action"], dtype=np.float64)


def oracle_start(env: FinUUVEnv) -> PlanningStart:
    """The true state, the true (degraded) plant and actuators, and the delay queue of ``env``, from its snapshot."""
    snapshot = env.get_state()
    return PlanningStart(
        state=np.array(snapshot["plant"]["state"], dtype=np.float64),
        params=np.array(snapshot["plant"]["params"], dtype=np.float64),
        degradation=env.active_degradation,
        queue=np.array(snapshot["queue"], dtype=np.float64).reshape(-1, 3 * env.n_fins),
        snapshot=snapshot,
    )


def nominal_start(env: FinUUVEnv) -> PlanningStart:
    """What an on-board planner knows: its own estimate (``env.estimate``'s row) on the nominal, undegraded vehicle."""
    snapshot = env.get_state()
    return PlanningStart(
        state=state_from_estimate(np.asarray(snapshot["rows"]["_est_row"], dtype=np.float64)),
        params=pack_params(env.vehicle, None),
        degradation=ActiveDegradation.nominal(env.fin_names),
        queue=np.zeros((0, 3 * env.n_fins)),
        snapshot=snapshot,
    )


def start_snapshot(start: PlanningStart) -> dict[str, Any]:
    """The env snapshot of ``start`` with the start's plant state, plant model, actuators and delay queue.

    For the oracle this is the env's own snapshot; for the nominal start, a twin env restored from it flies the
    nominal vehicle from the estimated state (its INS, commands and task progress are the env's).
    """
    snap = dict(start.snapshot)
    snap["plant"] = {**snap["plant"], "state": start.state.copy(), "params": start.params.copy()}
    snap["degradation"] = plain(dataclasses.asdict(start.degradation))
    snap["queue"] = start.queue.copy()
    return snap


def scratch_env(env: FinUUVEnv) -> FinUUVEnv:
    """A fresh env of the same task and settings (constructor arguments), for restoring snapshots into."""
    args: Any = env._ezpickle_args
    kwargs: Any = env._ezpickle_kwargs
    return type(env)(*args, **kwargs)


def state_from_estimate(est: np.ndarray) -> np.ndarray:
    """A plant state from a navigation row: position, attitude, rates and speed; sway 0, heave from the depth rate.

    ż = −u·sin θ + v·cos θ·sin φ + w·cos θ·cos φ, solved for w with v = 0.
    """
    state = np.zeros(STATE_DIM)
    phi, theta, psi = float(est[NAV_ROLL]), float(est[NAV_PITCH]), float(est[NAV_HEADING])
    position = est[NAV_POS : NAV_POS + 3]
    state[I_POS : I_POS + 3] = np.where(np.isfinite(position), position, 0.0)
    state[I_QUAT : I_QUAT + 4] = quaternion_from_euler(phi, theta, psi)
    u = float(est[NAV_SPEED])
    w = (float(est[NAV_DEPTH_RATE]) + u * math.sin(theta)) / max(1e-6, math.cos(theta) * math.cos(phi))
    state[I_NU : I_NU + 6] = (u, 0.0, w, est[NAV_P], est[NAV_P + 1], est[NAV_P + 2])
    return state


@jit
def _fin_command_rows(
    actions: np.ndarray,
    n_rollouts: int,
    table: np.ndarray,
    queue: np.ndarray,
    delay: int,
    bias_limit_rad: float,
    applied: np.ndarray,
    command: np.ndarray,
    thrust: np.ndarray,
    lift: np.ndarray,
    bias_rad: np.ndarray,
) -> None:
    """The env's actuator path of every rollout's every cycle (rows in (h, k) order): clip, ``actuators.actuate``.

    Each rollout starts from the start's ``queue`` (the ``delay`` commands in flight, oldest first) and flies its
    cycles through its own copy of it, as the env would.
    """
    in_flight = np.zeros((max(delay, 1), actions.shape[1]))
    for k in range(n_rollouts):
        in_flight[:delay] = queue[:delay]
        head = 0
        for v in range(k, actions.shape[0], n_rollouts):
            clip_action(row_view(actions, v), row_view(applied, v))
            head = actuate(
                row_view(applied, v),
                table,
                in_flight,
                delay,
                head,
                bias_limit_rad,
                row_view(command, v),
                row_view(thrust, v),
                row_view(lift, v),
                row_view(bias_rad, v),
            )


@jit(parallel=True)
def _rollout_cycles(
    plant: tuple[Any, ...],
    thrust: np.ndarray,
    lift: np.ndarray,
    bias: np.ndarray,
    cycle_s: float,
    max_attitude_rad: float,
    max_depth_m: float,
    truth: np.ndarray,
    failure: np.ndarray,
) -> None:
    """H fin cycles of every vehicle of ``plant`` (``BatchPlant.lane_arguments``) in one parallel loop over its blocks.

    Each block of ``LANES`` vehicles flies all H cycles while its state is in cache: per cycle it latches its rows of
    ``thrust``, ``lift``, ``bias`` (H, K, n_fins) into the plant's command arrays, integrates the cycle with
    ``lanes.lane_block`` (what ``BatchPlant.step_cycle`` runs), then writes each vehicle's true navigation row and
    failure code into ``truth`` (H, K, N_NAV) and ``failure`` (H, K). The numbers are those of H ``step_cycle`` calls.
    """
    thrust_now, lift_now, bias_now, states, record_x = plant[1], plant[2], plant[3], plant[7], plant[12]
    per_vehicle = np.empty((0, 0, 0))  # no lane record: the block writes the plant's record_x and record_xdot
    for b in prange(n_lane_blocks(states.shape[0])):
        v0 = b * LANES
        v1 = min(states.shape[0], v0 + LANES)
        for h in range(thrust.shape[0]):
            for v in range(v0, v1):
                thrust_now[v, :] = thrust[h, v]
                lift_now[v, :] = lift[h, v]
                bias_now[v, :] = bias[h, v]
            lane_block(b, plant, per_vehicle)
            for v in range(v0, v1):
                truth_row(states[v], record_x[v], cycle_s, truth[h, v])
                failure[h, v] = physical_failure(states[v], truth[h, v], max_attitude_rad, max_depth_m)


@jit
def _score_kernel_task(
    task: int,
    truth: np.ndarray,
    failure: np.ndarray,
    cmd: np.ndarray,
    applied: np.ndarray,
    prev_action: np.ndarray,
    weights: np.ndarray,
    rate_weight: float,
    streak0: int,
    success_window: int,
    terminate_on_success: bool,
    rewards: np.ndarray,
    ended: np.ndarray,
    met: np.ndarray,
) -> None:
    """The env's step rewards of every rollout: truth (H, K, N_NAV), failure (H, K), applied (H, K, A).

    ``rewards`` (K, H) receives each cycle's reward (0 once the episode has ended), ``ended`` (K,) the cycle the
    episode ended in (H if it did not; negative −(h + 1) when cycle h ended it by a failure), ``met`` (K, H) 1 where
    the cycle met the task's success condition (its streak grew), else 0.
    """
    horizon, n = truth.shape[0], truth.shape[1]
    terms = np.empty(weights.shape[0])
    for k in range(n):
        streak = streak0
        end = horizon
        for h in range(horizon):
            met[k, h] = 0.0
            if end != horizon:
                rewards[k, h] = 0.0
                continue
            if failure[h, k] > 0:
                rewards[k, h] = FAILURE_REWARD
                end = -(h + 1)
                continue
            streak = task_step_row(task, truth[h, k], cmd, applied[h, k], weights, streak, terms)
            met[k, h] = 1.0 if streak > 0 else 0.0
            previous = prev_action if h == 0 else applied[h - 1, k]
            total = -rate_weight * action_rate(applied[h, k], previous)
            for i in range(weights.shape[0] - 1):
                total += terms[i]
            rewards[k, h] = total
            if terminate_on_success and streak >= success_window:
                end = h
        ended[k] = end


class _HookScorer:
    """The rewards of a task that scores its steps in Python (its own ``FinUUVEnv._score_task``).

    The hooks run on a scratch env of the same task, restored to the episode's commands and progress for each
    rollout, with the rollout's true rows in place of the env's, in the order ``FinUUVEnv.step`` calls them.
    """

    def __init__(self, env: FinUUVEnv) -> None:
        self.env = scratch_env(env)

    def score(
        self, start: PlanningStart, truth: np.ndarray, failure: np.ndarray, applied: np.ndarray, met: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        env, snap = self.env, start.snapshot
        restore_episode_state(env, snap)
        horizon, n = truth.shape[0], truth.shape[1]
        rewards, ended = np.zeros((n, horizon)), np.full(n, horizon, dtype=np.int64)
        met[:] = 0.0
        rate_weight = env.reward_weights["action_rate"]
        n_task = len(env._task_term_names)
        fields = type(env).progress_fields
        for k in range(n):
            env.commands = Commands(**{key: _copy(value) for key, value in snap["commands"].items()})
            restore(env, snap["progress"], fields)
            env._streak = int(snap["streak"])
            env._sync_commands()
            previous = start.prev_action
            for h in range(horizon):
                if failure[h, k] > 0:
                    rewards[k, h], ended[k] = FAILURE_REWARD, -(h + 1)
                    break
                env._truth_row[:] = truth[h, k]
                env._est_row[:] = truth[h, k]  # the rollout's prediction is what the vehicle would know
                env._steps = int(snap["steps"]) + h + 1
                success, stop = env._score_task(applied[h, k], False)
                terms = env._step_terms[:n_task].tolist()
                rewards[k, h] = sum(terms) - rate_weight * action_rate(applied[h, k], previous)
                met[k, h] = 1.0 if env._streak > 0 or success else 0.0
                previous = applied[h, k]
                if success and stop:
                    ended[k] = h
                    break
        return rewards, ended


def _copy(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.copy()
    return dict(value) if isinstance(value, dict) else value


class RolloutModel:
    """K rollouts of H fin cycles of one FinUUV task, stepped together (see the module docstring).

    Args:
        env: the task (the unwrapped ``FinUUVEnv``); its vehicle, reward weights and task hooks are used.
        n_rollouts: K, the action sequences evaluated per call.
        horizon: H, fin cycles per rollout.
    """

    def __init__(self, env: FinUUVEnv, n_rollouts: int, horizon: int) -> None:
        self.env = env
        self.n_rollouts, self.horizon = n_rollouts, horizon
        self.n_fins = env.n_fins
        self.action_dim = 3 * env.n_fins
        self.plant = BatchPlant(env.vehicle, n_rollouts)
        self.cycle_s = self.plant.cycle_s
        cls = type(env)
        self._kernel_task = env._scores_in_kernel
        self._hooks = None if self._kernel_task else _HookScorer(env)
        self._task_code = -1 if cls.task_code is None else int(cls.task_code)
        self._params_key: bytes | None = None
        rows, nf = horizon * n_rollouts, self.n_fins
        self._applied = np.zeros((rows, self.action_dim))
        self._command = np.zeros((rows, self.action_dim))
        self._thrust, self._lift, self._bias = np.zeros((rows, nf)), np.zeros((rows, nf)), np.zeros((rows, nf))
        self._buffers = tuple(np.zeros((n_rollouts, nf)) for _ in range(3))  # the plant's per-cycle commands
        self.rollouts = 0  # vehicle rollouts run so far (the bench's rollouts per second)
        self.met = np.zeros((n_rollouts, horizon))  # the last ``rewards`` call's cycles meeting the success condition

    def _set_plant(self, start: PlanningStart) -> None:
        key = start.params.tobytes()
        if key != self._params_key:  # repacking K rows costs K checks of the mass matrices: only on a change
            self.plant.params = np.tile(start.params, (self.n_rollouts, 1))
            self._params_key = key
        self.plant.states[:] = start.state

    def _fin_commands(self, start: PlanningStart, actions: np.ndarray) -> None:
        """Every rollout's fin commands of every cycle, rows in (h, k) order."""
        deg, rows = start.degradation, self.horizon * self.n_rollouts
        if start.queue.shape[0] != deg.delay_cycles:
            raise ValueError(f"start.queue: {start.queue.shape[0]} commands in flight, the delay is {deg.delay_cycles}")
        flat = np.ascontiguousarray(actions.transpose(1, 0, 2).reshape(rows, self.action_dim), dtype=np.float64)
        _fin_command_rows(
            flat,
            self.n_rollouts,
            actuator_table(deg),
            np.ascontiguousarray(start.queue, dtype=np.float64),
            deg.delay_cycles,
            float(self.env.bias_limit_rad),
            self._applied,
            self._command,
            self._thrust,
            self._lift,
            self._bias,
        )

    def simulate(self, start: PlanningStart, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Roll the K action sequences (K, H, 3·n_fins) out from ``start``.

        Returns:
            truth (H, K, N_NAV) true navigation rows, failure (H, K) codes, applied (H, K, 3·n_fins) clipped actions.
        """
        k, horizon, nf = self.n_rollouts, self.horizon, self.n_fins
        if actions.shape != (k, horizon, self.action_dim):
            raise ValueError(f"actions: expected shape ({k}, {horizon}, {self.action_dim}), got {actions.shape}")
        self._set_plant(start)
        self._fin_commands(start, actions)
        thrust = self._thrust.reshape(horizon, k, nf)
        lift = self._lift.reshape(horizon, k, nf)
        bias = self._bias.reshape(horizon, k, nf)
        efficiency = np.ascontiguousarray(np.broadcast_to(start.degradation.efficiency, (k, nf)), dtype=np.float64)
        truth, failure = np.zeros((horizon, k, N_NAV)), np.zeros((horizon, k), dtype=np.int64)
        env, plant = self.env, self.plant
        # one call of the batched plant for the whole horizon; the command buffers it latches each cycle into
        buffers = self._buffers
        plant_tuple = plant.lane_arguments(buffers[0], buffers[1], buffers[2], efficiency)
        _rollout_cycles(
            plant_tuple, thrust, lift, bias, self.cycle_s, env.max_attitude_rad, env.max_depth_m, truth, failure
        )
        for _ in range(horizon):
            plant.advance_clock()
        self.rollouts += k
        return truth, failure, self._applied.reshape(horizon, k, self.action_dim).copy()

    def rewards(self, start: PlanningStart, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The env's reward of every cycle of every rollout, (K, H), and the cycle each ended in, (K,).

        ``ended[k]`` is H for a rollout whose episode goes on, h for one that succeeded (and the task ends on
        success) in cycle h, and −(h + 1) for one that failed in cycle h. ``self.met`` (K, H) then holds 1 for each
        cycle that met the task's success condition (the env's success streak grew), else 0.
        """
        truth, failure, applied = self.simulate(start, actions)
        if self._hooks is not None:
            return self._hooks.score(start, truth, failure, applied, self.met)
        env, snap = self.env, start.snapshot
        k = self.n_rollouts
        rewards, ended = np.zeros((k, self.horizon)), np.zeros(k, dtype=np.int64)
        _score_kernel_task(
            self._task_code,
            truth,
            failure,
            np.asarray(snap["rows"]["_cmd_row"], dtype=np.float64),
            applied,
            start.prev_action,
            env._weights,
            float(env.reward_weights["action_rate"]),
            int(snap["streak"]),
            int(type(env).success_window),
            bool(type(env).terminate_on_success),
            rewards,
            ended,
            self.met,
        )
        return rewards, ended
