"""A single FinUUV env's episode as a plain snapshot (``FinUUVEnv.get_state`` / ``set_state``).

The snapshot holds everything the rest of an episode depends on: the plant (state, time, last substep record, packed
parameters), the INS (sensor rows and stream counters, the attitude EKF and gyro integrator, dead reckoning and its
fix generator, the fin-model speed), the env's rows (truth, estimate, commands, error integrals, previous action),
the degradation of the episode and its delay queue, the env's generator (``np_random``, so the next ``reset``
spawns the same episode), the commands and the task's progress (each task names its fields in
``progress_fields``). A header (format version, task, vehicle and its digest, observation mode) lets ``set_state``
refuse a snapshot that belongs elsewhere, naming what differs.
"""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Any

import numpy as np

from fin_env.degradation import ActiveDegradation, parse_degradation
from fin_env.envs.actuators import queue_in_order
from fin_env.snapshot import (
    FORMAT_VERSION,
    SnapshotError,
    capture,
    check_header,
    generator_from_state,
    generator_state,
    plain,
    restore,
)

# The env is typed loosely: these functions are the base env's own snapshot methods, kept in their own module, and
# ``fin_env.envs.base`` imports this one (an annotation naming ``FinUUVEnv`` would be an import back).
FinUUVEnv = Any  # a fin_env.envs.base.FinUUVEnv

__all__ = ["episode_state", "restore_episode_state", "snapshot_header"]

_ROWS = ("_truth_row", "_est_row", "_cmd_row", "_terms", "_prev_action", "_error_integrals")
_COMMANDS = ("speed", "heading", "pitch", "depth", "target_ned", "extra")
_TUPLE_HISTORY = ("euler", "euler_est")  # history entries kept as tuples (the others are arrays or floats)


def snapshot_header(env: FinUUVEnv) -> dict[str, Any]:
    """The fields a snapshot must share with the env it is restored into."""
    cls = type(env)
    digest = env._vehicle_digest
    if digest is None:
        digest = env._vehicle_digest = hashlib.sha256(env.vehicle.model_dump_json().encode()).hexdigest()
    return {
        "format_version": FORMAT_VERSION,
        "task": f"{cls.__module__}:{cls.__qualname__}",
        "vehicle": env.vehicle.name,
        "vehicle_sha256": digest,
        "obs_mode": env.obs_mode,
    }


def degradation_spec_state(env: FinUUVEnv) -> list[dict[str, Any]]:
    """The env's degradation spec (what following episodes sample from) as plain dicts."""
    return [plain(item.model_dump(mode="json")) for item in env._degradation_spec]


def episode_state(env: FinUUVEnv) -> dict[str, Any]:
    """The env's episode as plain data (see the module docstring).

    Raises:
        SnapshotError: before the first ``reset`` (there is no episode to snapshot).
    """
    if not env._episode_started:
        raise SnapshotError(f"{type(env).__name__}.get_state: reset the env first (there is no episode yet)")
    deg = env.active_degradation
    return {
        **snapshot_header(env),
        "np_random": generator_state(env.np_random),
        "np_random_seed": env._np_random_seed,
        "degradation_spec": degradation_spec_state(env),
        "degradation": plain(dataclasses.asdict(deg)),
        "queue": queue_in_order(env._queue, deg.delay_cycles, env._queue_head),
        "plant": env.plant.get_state(),
        "ins": None if env._ins is None else env._ins.get_state(),
        "rows": capture(env, _ROWS),
        "streak": int(env._streak),
        "steps": int(env._steps),
        "commands": capture(env.commands, _COMMANDS),
        "progress": capture(env, type(env).progress_fields),
        "history": plain(env._history) if env.render_mode is not None else None,
    }


def restore_episode_state(env: FinUUVEnv, state: dict[str, Any]) -> None:
    """Continue ``state``'s episode in ``env`` (``episode_state``'s dict, or a copy of it).

    Raises:
        SnapshotError: naming the header fields (format version, task, vehicle, observation mode) that differ.
    """
    what = f"{type(env).__name__}.set_state"
    check_header(state, snapshot_header(env), what)
    if (state["ins"] is None) != (env._ins is None):
        raise SnapshotError(f"{what}: the snapshot's INS state does not fit obs_mode = {env.obs_mode!r}")
    env._np_random = generator_from_state(state["np_random"])
    env._np_random_seed = state["np_random_seed"]
    env._degradation_spec = parse_degradation(state["degradation_spec"], env.fin_names)
    deg = env.active_degradation = ActiveDegradation.from_state(state["degradation"], env.fin_names)
    env._degradation_info = deg.as_dict()
    env._start_actuators(deg)
    queue = np.array(state["queue"], dtype=np.float64).reshape(-1, 3 * env.n_fins)
    env._queue[: queue.shape[0]] = queue
    env.plant.set_modifiers(deg.modifiers)
    env.plant.set_state(state["plant"])
    if env._ins is not None:
        env._ins.set_state(state["ins"])
    restore(env, state["rows"], _ROWS)
    env._streak, env._steps = int(state["streak"]), int(state["steps"])
    commands = dict(state["commands"])
    commands["extra"] = dict(commands["extra"])
    env.commands = type(env.commands)(**commands)
    restore(env, state["progress"], type(env).progress_fields)
    if env.render_mode is not None and state["history"] is not None:
        env._history = {
            key: [tuple(v) for v in values] if key in _TUPLE_HISTORY else list(values)
            for key, values in state["history"].items()
        }
    env._episode_started = True
