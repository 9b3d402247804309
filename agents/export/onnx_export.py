"""ONNX export of a ``PolicyNetwork`` and the onnxruntime ``PolicyPredictor`` that flies it.

The graph (opset 17) is built node by node from the network's arrays, so what runs is exactly the description the C
exporter reads too: raw observation in, fin command out, the VecNormalize statistics and the action clipping folded in.

Design for residual policies (every bundled PPO): the membership controller is stateful Python (integrators, the
unwrapped heading error) and is exported as C through the on-board pipeline, not as ONNX. The ONNX model therefore
takes two inputs, ``obs`` (batch, obs_dim) and ``controller_action`` (batch, act_dim), and outputs ``action``, the
final clipped fin command ``clip(controller_action + scale * clip(net(obs), -1, 1), -1, 1)``. A non-residual policy
has the one input ``obs``. ``metadata_props`` record ``fin_env.kind`` (``residual`` or ``policy``),
``fin_env.residual_scale``, ``fin_env.obs_dim``, ``fin_env.act_dim``, ``fin_env.env_id``, ``fin_env.source`` and
``fin_env.algo``; ``OnnxPolicy`` reads them and composes a fresh ``MembershipController`` for a residual model, as
``agents.residual.ResidualPolicy`` does for the SB3 one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from agents.export.network import PolicyNetwork, residual_controller
from fin_env.config import ConfigError

__all__ = ["OPSET", "OnnxPolicy", "build_onnx", "onnx_metadata", "require_onnx", "write_onnx"]

OPSET = 17


def require_onnx() -> tuple[Any, Any]:
    """``(onnx, onnxruntime)``, or a ConfigError naming the extra to install."""
    try:
        import onnx
        import onnxruntime
    except ImportError as exc:
        raise ConfigError(f"ONNX export needs onnx and onnxruntime: pip install 'fin-env[export]' ({exc})") from None
    return onnx, onnxruntime


def build_onnx(net: PolicyNetwork) -> Any:
    """The ``onnx.ModelProto`` of ``net`` (checked with ``onnx.checker``)."""
    onnx, _ = require_onnx()
    from onnx import TensorProto, helper, numpy_helper

    inits: list[Any] = []
    nodes: list[Any] = []

    def const(name: str, value: np.ndarray | float) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value, dtype=np.float32), name))
        return name

    def node(op: str, inputs: list[str], out: str) -> str:
        nodes.append(helper.make_node(op, inputs, [out], name=out))
        return out

    x = node("Sub", ["obs", const("obs_mean", net.obs_mean)], "obs_centred")
    x = node("Mul", [x, const("obs_inv_std", net.obs_inv_std)], "obs_scaled")
    x = node("Clip", [x, const("obs_low", -net.obs_clip), const("obs_high", net.obs_clip)], "obs_normalised")
    for i, layer in enumerate(net.layers):
        w, b = const(f"W{i}", layer.weight.T), const(f"b{i}", layer.bias)
        x = node("Add", [node("MatMul", [x, w], f"matmul{i}"), b], f"dense{i}")
        if layer.activation != "identity":
            x = node("Tanh" if layer.activation == "tanh" else "Relu", [x], f"{layer.activation}{i}")
    if net.squash:
        half = const("action_half_range", 0.5 * (net.action_high - net.action_low))
        x = node("Add", [node("Mul", [node("Tanh", [x], "squashed"), half], "scaled"), half], "from_low")
        x = node("Add", [x, const("action_low", net.action_low)], "policy_action")
    else:
        x = node("Max", [x, const("action_low", net.action_low)], "clipped_low")
        x = node("Min", [x, const("action_high", net.action_high)], "policy_action")
    inputs = [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", net.obs_dim])]
    if net.residual_scale is not None:
        inputs.append(helper.make_tensor_value_info("controller_action", TensorProto.FLOAT, ["batch", net.act_dim]))
        if net.residual_deadzone:
            d = net.residual_deadzone
            past = node("Sub", [node("Abs", [x], "magnitude"), const("deadzone", d)], "past")
            beyond = node("Relu", [past], "beyond")
            shrunk = node("Mul", [node("Sign", [x], "sign"), beyond], "signed")
            x = node("Div", [shrunk, const("deadzone_span", 1.0 - d)], "shrunk")
        x = node("Mul", [x, const("residual_scale", net.residual_scale)], "residual")
        x = node("Add", [x, "controller_action"], "combined")
        x = node("Clip", [x, const("command_low", -1.0), const("command_high", 1.0)], "action")
    else:
        nodes.append(helper.make_node("Identity", [x], ["action"], name="action"))
    output = helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", net.act_dim])
    graph = helper.make_graph(nodes, "fin_policy", inputs, [output], initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="fin-env")
    model.ir_version = min(model.ir_version, 8)  # readable by onnxruntime releases back to 1.10
    helper.set_model_props(model, onnx_metadata(net))
    onnx.checker.check_model(model, full_check=True)
    return model


def onnx_metadata(net: PolicyNetwork) -> dict[str, str]:
    """The ``metadata_props`` of the exported model (see the module docstring)."""
    return {
        "fin_env.kind": "residual" if net.residual_scale is not None else "policy",
        "fin_env.residual_scale": "" if net.residual_scale is None else repr(net.residual_scale),
        "fin_env.residual_deadzone": repr(net.residual_deadzone),
        "fin_env.obs_dim": str(net.obs_dim),
        "fin_env.act_dim": str(net.act_dim),
        "fin_env.env_id": net.env_id or "",
        "fin_env.source": net.source,
        "fin_env.algo": net.algo,
    }


def write_onnx(net: PolicyNetwork, path: Path) -> Path:
    """Write ``net`` as ONNX to ``path``."""
    onnx, _ = require_onnx()
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(build_onnx(net), str(path))
    return path


class OnnxPolicy:
    """An exported ``model.onnx`` run by onnxruntime, as an SB3 ``PolicyPredictor`` (raw observations in).

    A residual model is composed with a fresh ``MembershipController`` of its environment's default vehicle (or
    ``vehicle``), whose integrators reset on ``episode_start``.
    """

    def __init__(self, path: str | Path, vehicle: Any = None) -> None:
        onnx, ort = require_onnx()
        path = Path(path)
        try:
            meta = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
            options = ort.SessionOptions()
            options.intra_op_num_threads = 1
            self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnx raises its own DecodeError/ValidationError types, ort its Fail
            raise ConfigError(f"{path}: not a loadable ONNX model ({type(exc).__name__}: {exc})") from None
        self.path = path
        self.metadata = meta
        self.vec_normalize = None  # the normalisation is inside the graph
        residual = meta.get("fin_env.kind") == "residual"
        self.controller = residual_controller(meta.get("fin_env.env_id", ""), path, vehicle) if residual else None

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The exported command for each observation (the controller's action composed in for a residual)."""
        obs = np.asarray(observation, dtype=np.float32)
        batch = np.atleast_2d(obs)
        feeds = {"obs": batch}
        if self.controller is not None:
            base, _ = self.controller.predict(batch, episode_start=episode_start)
            feeds["controller_action"] = np.asarray(base, dtype=np.float32)
        (action,) = self.session.run(["action"], feeds)
        return (action[0] if obs.ndim == 1 else action), state
