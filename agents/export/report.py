"""``fin-env export``: write a policy's ONNX and C forms, check them against torch, measure their footprint.

``export_policy`` loads any policy ``evaluate`` accepts, extracts its network (``agents.export.network``), writes
``model.onnx`` and ``fin_policy.{h,c}`` (plus ``fin_policy_q8.{h,c}`` with int8), flies one short seeded episode with
the torch policy to record real observations (and the controller's commands, for a residual policy), checks every
exported form against torch on them, times each form on this CPU, and with ``target="atmega2560"`` runs the int8
export in simavr (``agents.export.avr``). The membership controller has no network: its on-board form is the C
pipeline's controller (``fin_membership.c``), so its export reports that and writes no policy files.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.export.network import PolicyNetwork, extract_network, reference_action
from fin_env.config import ConfigError

__all__ = ["FORMATS", "TARGETS", "export_policy", "fly_reference"]

FORMATS = ("onnx", "c")
TARGETS = ("atmega2560",)
_NOT_NETWORKS = ("random", "mpc", "mpc-oracle")


def _median_us(call: Callable[[], Any], repeats: int, calls: int) -> float:
    """Median over ``repeats`` of the mean µs of ``calls`` calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            call()
        times.append((time.perf_counter() - start) * 1e6 / calls)
    return float(np.median(times))


def fly_reference(
    policy: Any, env_id: str, seed: int = 0, degradation: Any = None, steps: int | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """One seeded episode flown by the torch ``policy``, at most ``steps`` cycles.

    Returns:
        Its raw observations and, for a residual policy, the controller's command at each (else None): the inputs
        every exported form is checked on.
    """
    import gymnasium as gym

    from agents.export.network import residual_controller

    env = gym.make(env_id, **({"degradation": degradation} if degradation is not None else {}))
    residual = getattr(policy, "scale", None) is not None
    controller = residual_controller(env_id, env_id, env.unwrapped.vehicle) if residual else None  # type: ignore[attr-defined]
    obs, _ = env.reset(seed=seed)
    observations: list[np.ndarray] = []
    commands: list[np.ndarray] = []
    done = False
    while not done and (steps is None or len(observations) < steps):
        base = None
        if controller is not None:
            base, _ = controller.predict(obs[None], episode_start=np.array([not observations]))
            commands.append(base[0])
        observations.append(obs)
        obs, _, terminated, truncated, _ = env.step(reference_action(policy, obs, None if base is None else base[0]))
        done = terminated or truncated
    env.close()
    return np.asarray(observations, np.float32), (np.asarray(commands, np.float32) if residual else None)


def _membership_result(out: Path, env_id: str, target: str | None) -> dict[str, Any]:
    from agents.export.controller_c import write_controller

    files = write_controller(out, env_id)
    result: dict[str, Any] = {
        "policy": "membership",
        "kind": "controller",
        "env_id": env_id,
        "network": None,
        "files": [str(p) for p in files],
        "note": (
            "the membership controller has no network, so there is no ONNX or C policy part; its on-board form is the "
            f"C pipeline and controller written here for {env_id}'s vehicle (fin_membership_cycle, or "
            "fin_controller_cycle built with -DFIN_CONTROLLER_MEMBERSHIP)"
        ),
        "out": str(out),
    }
    if target is not None:
        from agents.export.avr import avr_controller_report

        result["avr"] = avr_controller_report(out, env_id, variant="membership")
    return result


def _network_summary(net: PolicyNetwork) -> dict[str, Any]:
    from agents.export.c_policy import float_bytes, int8_bytes

    widths = [net.obs_dim, *(layer.weight.shape[0] for layer in net.layers)]
    return {
        "kind": "residual" if net.residual_scale is not None else "policy",
        "algo": net.algo,
        "env_id": net.env_id,
        "residual_scale": net.residual_scale,
        "residual_deadzone": net.residual_deadzone,
        "obs_dim": net.obs_dim,
        "act_dim": net.act_dim,
        "network": "-".join(map(str, widths)) + " " + "/".join(layer.activation for layer in net.layers),
        "parameters": net.parameters,
        "param_bytes_float32": float_bytes(net),
        "param_bytes_int8": int8_bytes(net),
        "macs_per_step": net.macs,
        "stack_bytes_float": 4 * 2 * net.max_width,
        "stack_bytes_int8": 5 * net.max_width,
    }


def _torch_us(policy: Any, obs: np.ndarray, repeats: int) -> float:
    """µs per deterministic action of the torch network on one normalised observation (``policy._predict``)."""
    import torch

    from agents.export.network import unwrap_residual

    model, _, _ = unwrap_residual(policy)
    stats = getattr(model, "vec_normalize", None)
    tensor = torch.as_tensor(stats.normalize_obs(obs[None]) if stats is not None else obs[None])
    with torch.no_grad():
        return _median_us(lambda: model.policy._predict(tensor, deterministic=True), repeats, 200)


def export_policy(
    policy: str,
    out: Path,
    formats: Sequence[str] = FORMATS,
    quantize: str | None = None,
    target: str | None = None,
    repeats: int = 7,
    steps: int = 60,
    env_id: str = "FinUUV-Straight-v0",
) -> dict[str, Any]:
    """Export ``policy`` into ``out`` (see the module docstring); the ``--json`` result of ``fin-env export``.

    ``env_id`` names the vehicle of the membership controller's pipeline (a trained policy's is its own env's).

    Raises:
        ConfigError: an unknown format, quantisation, target or policy; a policy without a network to export.
    """
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise ConfigError(f"--format {','.join(formats)}: use a comma-separated subset of {','.join(FORMATS)}")
    if quantize not in (None, "int8"):
        raise ConfigError(f"--quantize {quantize}: the one quantisation is int8")
    if target is not None and target not in TARGETS:
        raise ConfigError(f"--target {target}: use one of {list(TARGETS)}")
    if target is not None and "c" not in formats:
        raise ConfigError(f"--target {target} builds the C export: add c to --format")
    if target is not None:
        from agents.export.avr import require_avr_tools

        require_avr_tools()
        quantize = "int8"  # the MCU variant: software float is ~300 cycles a multiply-add on the AVR
    if policy == "membership":
        return _membership_result(out, env_id, target)
    if policy in _NOT_NETWORKS:
        raise ConfigError(f"--policy {policy}: has no network to export (export a trained policy or membership)")
    from agents.policies import load_trained_policy

    loaded = load_trained_policy(policy)
    net = extract_network(loaded, policy)
    out.mkdir(parents=True, exist_ok=True)
    result: dict[str, Any] = {"policy": policy, **_network_summary(net), "files": [], "out": str(out)}
    obs, ctrl = _inputs(loaded, net, steps)
    torch_actions = reference_action(loaded, obs, ctrl)
    result["us_per_call_torch"] = _torch_us(loaded, obs[0], repeats)
    parts = []
    if "onnx" in formats:
        parts.append(_onnx_part(net, out, obs, ctrl, torch_actions, repeats))
    if "c" in formats:
        parts.append(_c_part(net, out, obs, ctrl, torch_actions, quantize, target))
    for part in parts:
        result["files"] += part.pop("files")
        result.update(part)
    result["checked_on_steps"] = len(obs)
    (out / "export.json").write_text(json.dumps({k: v for k, v in result.items() if k != "files"}, indent=2) + "\n")
    result["files"].append(str(out / "export.json"))
    return result


def _inputs(loaded: Any, net: PolicyNetwork, steps: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Recorded inputs from ``net.env_id``, or (a model without one) draws around its normalisation statistics."""
    if net.env_id:
        return fly_reference(loaded, net.env_id, steps=steps)
    rng = np.random.default_rng(0)
    obs = net.obs_mean + rng.normal(size=(steps, net.obs_dim)).astype(np.float32) / net.obs_inv_std
    return obs.astype(np.float32), None


def _onnx_part(
    net: PolicyNetwork, out: Path, obs: np.ndarray, ctrl: np.ndarray | None, torch_actions: np.ndarray, repeats: int
) -> dict[str, Any]:
    from agents.export.onnx_export import OPSET, OnnxPolicy, write_onnx

    path = write_onnx(net, out / "model.onnx")
    runner = OnnxPolicy(path)
    feeds = {"obs": obs} if ctrl is None else {"obs": obs, "controller_action": ctrl}
    (actions,) = runner.session.run(["action"], feeds)
    one = {k: v[:1] for k, v in feeds.items()}
    return {
        "onnx_opset": OPSET,
        "max_abs_diff_onnx_vs_torch": float(np.max(np.abs(actions - torch_actions))),
        "us_per_call_onnxruntime": _median_us(lambda: runner.session.run(["action"], one), repeats, 200),
        "files": [str(path)],
    }


def _c_part(
    net: PolicyNetwork,
    out: Path,
    obs: np.ndarray,
    ctrl: np.ndarray | None,
    torch_actions: np.ndarray,
    quantize: str | None,
    target: str | None,
) -> dict[str, Any]:
    from agents.export.c_policy import write_c
    from agents.export.c_runtime import CLibrary
    from agents.export.pipeline_c import find_compiler

    paths = write_c(net, out)
    files = [str(paths.header), str(paths.source)]
    if net.env_id:
        from agents.export.controller_c import write_controller

        files += [str(p) for p in write_controller(out, net.env_id)]
    if quantize == "int8":
        files += [str(paths.q8_header), str(paths.q8_source)]
    else:
        paths.q8_header.unlink()
        paths.q8_source.unlink()
    part: dict[str, Any] = {}
    if find_compiler() is None:
        part["c_note"] = "no C compiler (cc) here: the C sources were written but not compiled or checked"
    else:
        for variant in ("float", "int8") if quantize == "int8" else ("float",):
            library = CLibrary(out, variant)
            actions = library.command(obs, ctrl)
            key = "c_float" if variant == "float" else "c_int8"
            part[f"max_abs_diff_{key}_vs_torch"] = float(np.max(np.abs(actions - torch_actions)))
            part[f"us_per_call_{key}"] = float(np.median([library.us_per_step(obs[0]) for _ in range(7)]))
            if variant == "int8" and target is not None:
                from agents.export.avr import avr_report

                part["avr"] = avr_report(out, obs[:8], None if ctrl is None else ctrl[:8], actions[:8])
                if net.env_id:
                    from agents.export.avr import avr_controller_report

                    part["avr"].update(avr_controller_report(out, net.env_id))
    return {**part, "files": files}
