"""The native vector env's step infos beyond its compiled columns: the single env's remaining keys, batched.

A single env's step info (``FinUUVEnv._info``) carries, besides the reward terms, ``is_success`` and the kernel's
``INFO_COLUMNS``, the navigation columns ``NAV_INFO_COLUMNS`` (true heading, estimated roll and pitch, speed,
depth), ``position_ned_m`` and ``degradation``, and ``termination_reason`` when the episode ends by a failure or a
success. ``FinUUVVectorEnv`` and the SB3 adapter give the same keys from these helpers, batched as Gymnasium's
``SyncVectorEnv`` batches them (arrays over sub-envs with ``_key`` masks; the ``degradation`` dict as a dict of
such arrays) or, for SB3, per sub-env as the single env does.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from fin_env.degradation import ActiveDegradation
from fin_env.envs.rows import FAILURES, NAV_DEPTH, NAV_HEADING, NAV_PITCH, NAV_POS, NAV_ROLL, NAV_SPEED

__all__ = ["NAV_INFO_COLUMNS", "DegradationInfo", "nav_info_columns", "position_columns", "termination_reasons"]

NAV_INFO_COLUMNS = ("true_heading_deg", "est_roll_deg", "est_pitch_deg", "speed_mps", "depth_m")
_REASONS = np.array([*FAILURES[1:], "success"], dtype=object)  # failure code k → k − 1; success → last


def nav_info_columns(truth: np.ndarray, est: np.ndarray) -> np.ndarray:
    """``NAV_INFO_COLUMNS`` of every sub-env, (N, 5), from the navigation rows, as ``FinUUVEnv._info`` has them."""
    return np.column_stack(
        (
            np.degrees(truth[:, NAV_HEADING]),
            np.degrees(est[:, NAV_ROLL]),
            np.degrees(est[:, NAV_PITCH]),
            truth[:, NAV_SPEED],
            truth[:, NAV_DEPTH],
        )
    )


def position_columns(truth: np.ndarray) -> np.ndarray:
    """``position_ned_m`` of every sub-env, (N, 3) (the single env gives each row as a list)."""
    return truth[:, NAV_POS : NAV_POS + 3].copy()


def termination_reasons(failure: np.ndarray, terminated: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``termination_reason`` over sub-envs and its mask: the failure's name, or ``"success"``; ``None`` if none ended.

    Args:
        failure: failure codes (0 = none, else ``FAILURES[code]``), (N,).
        terminated: the step's terminated flags, (N,).
    """
    if not terminated.any():
        return None
    reasons = np.full(terminated.shape[0], None, dtype=object)
    rows = np.flatnonzero(terminated)
    codes = failure[rows]
    reasons[rows] = _REASONS[np.where(codes > 0, codes - 1, len(_REASONS) - 1)]
    return reasons, terminated.copy()


class DegradationInfo:
    """``info["degradation"]`` of N sub-envs, kept up to date at their resets.

    ``batched()`` is the dict of arrays over sub-envs that ``SyncVectorEnv`` would build from the single envs' dicts
    (object arrays for the list values, an all-True ``_key`` mask each); ``row(i)`` is sub-env i's dict as the
    single env reports it. Episodes keep their degradation, so the arrays are rebuilt (copied, then the reset rows
    written) only when a reset changes one: a step without such a reset costs a dict display.

    Args:
        degradations: each sub-env's degradation at construction.
    """

    def __init__(self, degradations: Sequence[ActiveDegradation]) -> None:
        by_id = {id(d): d.as_dict() for d in degradations}  # sub-envs usually share one (nominal) degradation
        self._dicts = [by_id[id(d)].copy() for d in degradations]
        self._last: tuple[ActiveDegradation, ...] = tuple(degradations)
        n = len(self._dicts)
        first = self._dicts[0]
        self._columns = {key: _column(n, value) for key, value in first.items()}
        for v, d in enumerate(self._dicts[1:], start=1):
            for key, value in d.items():
                self._columns[key][v] = value
        mask = np.ones(n, dtype=np.bool_)
        self._masks = {f"_{key}": mask for key in first}

    def update(self, rows: Sequence[int], degradations: Sequence[ActiveDegradation]) -> None:
        """Sub-envs ``rows`` started episodes with these degradations."""
        last = list(self._last)
        changed = [(v, d) for v, d in zip(rows, degradations, strict=True) if d is not last[v]]
        if not changed:
            return
        columns = {key: column.copy() for key, column in self._columns.items()}  # handed-out arrays stay as they were
        for v, deg in changed:
            last[v] = deg
            d = self._dicts[v] = deg.as_dict()
            for key, value in d.items():
                columns[key][v] = value
        self._columns, self._last = columns, tuple(last)

    def batched(self) -> dict[str, Any]:
        """The batched ``degradation`` info (arrays over sub-envs and their ``_key`` masks)."""
        return {**self._columns, **self._masks}

    def row(self, index: int) -> dict[str, Any]:
        """Sub-env ``index``'s ``degradation`` info (a copy, as the single env hands out)."""
        return self._dicts[index].copy()


def _column(n: int, value: Any) -> np.ndarray:
    """An array over n sub-envs for an info value, typed as ``VectorEnv._add_info`` types it, filled with ``value``."""
    if isinstance(value, bool | int | float | np.number):
        return np.full(n, value, dtype=type(value))
    column = np.full(n, None, dtype=object)
    for v in range(n):
        column[v] = value
    return column
