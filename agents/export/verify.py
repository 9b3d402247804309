"""The closed-loop proof of an export (``fin-env export --verify N``), over two cells: nominal, and the left fin at 0.4.

Step by step: the torch policy flies N seeded episodes per cell; at every step the ONNX model, the C float and the C
int8 export compute their command from the same observation (and the same controller command, for a residual
policy); the largest difference from torch is reported. Closed loop: ``evaluate`` flies the same seeds with torch,
``DIR/model.onnx``, ``DIR`` and ``DIR/fin_policy_q8.c``; their success rate and tracking errors are reported side by
side with the int8 heading and speed error relative to the C float one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from agents.export.network import reference_action

__all__ = ["CELLS", "verify_export"]

CELLS: dict[str, list[dict[str, Any]] | None] = {
    "nominal": None,
    "left_fin_0.4": [{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.4}],
}
_METRICS = ("success_rate", "mean_heading_error_deg", "mean_speed_error_mps", "mean_reward")


def _step_diffs(
    policy: str, directory: Path, env_id: str, episodes: int, seed: int, degradation: Any
) -> dict[str, Any]:
    from agents.export.c_runtime import CLibrary
    from agents.export.onnx_export import OnnxPolicy
    from agents.export.report import fly_reference
    from agents.policies import load_trained_policy

    loaded = load_trained_policy(policy)
    session = OnnxPolicy(directory / "model.onnx").session
    libraries = {"c_float": CLibrary(directory, "float"), "c_int8": CLibrary(directory, "int8")}
    worst = {"onnx": 0.0, "c_float": 0.0, "c_int8": 0.0}
    steps = 0
    for k in range(episodes):
        obs, ctrl = fly_reference(loaded, env_id, seed + k, degradation)
        torch_actions = reference_action(loaded, obs, ctrl)
        feeds = {"obs": obs} if ctrl is None else {"obs": obs, "controller_action": ctrl}
        (onnx_actions,) = session.run(["action"], feeds)
        worst["onnx"] = max(worst["onnx"], float(np.max(np.abs(onnx_actions - torch_actions))))
        for key, library in libraries.items():
            worst[key] = max(worst[key], float(np.max(np.abs(library.command(obs, ctrl) - torch_actions))))
        steps += len(obs)
    return {"steps": steps, **{f"max_abs_diff_{k}_vs_torch": v for k, v in worst.items()}}


def verify_export(policy: str, directory: Path, env_id: str, episodes: int = 20, seed: int = 0) -> dict[str, Any]:
    """Step-by-step differences and closed-loop metrics of ``directory``'s export of ``policy`` per cell."""
    from agents.evaluation import evaluate

    runs = {
        "torch": policy,
        "onnx": str(directory / "model.onnx"),
        "c_float": str(directory),
        "c_int8": str(directory / "fin_policy_q8.c"),
    }
    out: dict[str, Any] = {"episodes": episodes, "seed": seed, "env": env_id}
    for cell, degradation in CELLS.items():
        row = _step_diffs(policy, directory, env_id, episodes, seed, degradation)
        for name, target in runs.items():
            result = evaluate(target, env_id, episodes=episodes, seed=seed, degradation=degradation)
            row[name] = {m: result[m] for m in _METRICS}
        row["metrics_equal_3_decimals"] = all(
            round(row[name][m], 3) == round(row["torch"][m], 3) for name in ("onnx", "c_float") for m in _METRICS
        )
        for m in ("mean_heading_error_deg", "mean_speed_error_mps"):
            row[f"int8_vs_float_{m}_rel"] = row["c_int8"][m] / row["c_float"][m] - 1.0
        out[cell] = row
    return out
