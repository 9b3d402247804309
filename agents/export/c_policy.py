"""Dependency-free C99 of a ``PolicyNetwork``: ``fin_policy.{h,c}`` (float32) and ``fin_policy_q8.{h,c}`` (int8).

The algorithm is the fixed template code in ``csrc/fin_policy*.in``; this module fills in the arrays (float32
values printed with 9 significant digits, which read back to the same float) and the layer tables. The int8
quantisation (``quantize_rows``) is per output row, symmetric: ``s_r = max|W_r| / 127``, ``q = round(W / s_r)``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.export.network import PolicyNetwork

__all__ = [
    "CSRC",
    "MAX_OBJECT_BYTES",
    "TANH_TABLE",
    "CSources",
    "f32_literal",
    "float_bytes",
    "int8_bytes",
    "quantize_rows",
    "write_c",
]

CSRC = Path(__file__).resolve().parent / "csrc"
MAX_OBJECT_BYTES = 32767  # avr-gcc rejects a larger single object
TANH_TABLE = np.round(127.0 * np.tanh(np.arange(512) / 128.0)).astype(np.uint8)  # the template's FIN_TANH_Q8
_ACTIVATION = {"identity": "FIN_ACT_IDENTITY", "tanh": "FIN_ACT_TANH", "relu": "FIN_ACT_RELU"}


@dataclass(frozen=True)
class CSources:
    """The files one export wrote."""

    header: Path
    source: Path
    q8_header: Path
    q8_source: Path


def quantize_rows(weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(q, scale)``: int8 rows and their float32 scales, ``weight ≈ q * scale[:, None]``."""
    peak = np.max(np.abs(weight), axis=1)
    scale = np.where(peak > 0, peak / 127.0, 1.0).astype(np.float32)
    q = np.clip(np.round(weight / scale[:, None]), -127, 127).astype(np.int8)
    return q, scale


def float_bytes(net: PolicyNetwork) -> int:
    """Bytes of the float32 export's constant data (weights, biases, normalisation, action bounds)."""
    return 4 * (net.parameters + 2 * net.obs_dim + 2 * net.act_dim)


def int8_bytes(net: PolicyNetwork) -> int:
    """Bytes of the int8 export's constant data (int8 weights; float scales, biases, normalisation; the table)."""
    rows = sum(layer.weight.shape[0] for layer in net.layers)
    weights = sum(layer.weight.size for layer in net.layers)
    return weights + 4 * (2 * rows + 2 * net.obs_dim + 2 * net.act_dim) + TANH_TABLE.size


def f32_literal(value: float) -> str:
    """A C float literal that reads back to ``value`` as float32 (±3e38 for an infinity)."""
    if not math.isfinite(value):
        return "3.0e38f" if value > 0 else "-3.0e38f"
    text = f"{float(np.float32(value)):.9g}"
    return text + ("f" if any(ch in text for ch in ".e") else ".0f")


def _array(kind: str, name: str, values: np.ndarray, rom: str = "", per_line: int = 8) -> str:
    flat = np.asarray(values).ravel()
    items = [f32_literal(float(v)) for v in flat] if kind == "float" else [str(int(v)) for v in flat]
    lines = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    body = ",\n    ".join(lines)
    return f"static const {kind} {name}[{flat.size}] {rom}= {{\n    {body}\n}};\n".replace("  =", " =")


def _fill(template: str, values: dict[str, str]) -> str:
    text = (CSRC / template).read_text()
    for key, value in values.items():
        text = text.replace(f"@{key}@", value)
    if re.search(r"@[A-Z_0-9]+@", text):
        raise RuntimeError(f"{template}: a placeholder was left unfilled")
    return text


def _common(net: PolicyNetwork) -> dict[str, str]:
    residual = net.residual_scale is not None
    return {
        "SOURCE": net.source or "a policy",
        "ALGO": net.algo,
        "ENV_ID": net.env_id or "unknown",
        "OBS_DIM": str(net.obs_dim),
        "ACT_DIM": str(net.act_dim),
        "MAX_WIDTH": str(net.max_width),
        "MACS": str(net.macs),
        "RESIDUAL": "1" if residual else "0",
        "SCALE": f32_literal(net.residual_scale if net.residual_scale is not None else 0.0),
        "DEADZONE": f32_literal(net.residual_deadzone),
        "N_LAYERS": str(len(net.layers)),
        "OBS_CLIP": f32_literal(net.obs_clip),
        "SQUASH": "1" if net.squash else "0",
    }


def _io_arrays(net: PolicyNetwork, rom: str = "") -> list[str]:
    return [
        _array("float", "FIN_OBS_MEAN", net.obs_mean, rom),
        _array("float", "FIN_OBS_INV_STD", net.obs_inv_std, rom),
        _array("float", "FIN_ACT_LOW", net.action_low, rom),
        _array("float", "FIN_ACT_HIGH", net.action_high, rom),
    ]


def float_source(net: PolicyNetwork) -> tuple[str, str]:
    """``(fin_policy.h, fin_policy.c)`` text."""
    arrays, layers = _io_arrays(net), []
    for i, layer in enumerate(net.layers):
        arrays += [_array("float", f"FIN_W{i}", layer.weight), _array("float", f"FIN_B{i}", layer.bias)]
        n_out, n_in = layer.weight.shape
        layers.append(f"    {{FIN_W{i}, FIN_B{i}, {n_in}, {n_out}, {_ACTIVATION[layer.activation]}}},")
    values = {**_common(net), "ARRAYS": "\n".join(arrays), "LAYERS": "\n".join(layers)}
    return _fill("fin_policy.h.in", values), _fill("fin_policy.c.in", values)


def q8_source(net: PolicyNetwork) -> tuple[str, str]:
    """``(fin_policy_q8.h, fin_policy_q8.c)`` text: weights split so no array exceeds ``MAX_OBJECT_BYTES``."""
    rom = "FIN_ROM "
    arrays = [*_io_arrays(net, rom), _array("uint8_t", "FIN_TANH_Q8", TANH_TABLE, rom, 16)]
    layers = []
    for i, layer in enumerate(net.layers):
        q, scale = quantize_rows(layer.weight)
        n_out, n_in = q.shape
        rows = max(1, min(n_out, MAX_OBJECT_BYTES // n_in))
        chunks = [f"FIN_Q{i}_{k}" for k in range(math.ceil(n_out / rows))]
        for k, name in enumerate(chunks):
            arrays.append(_array("int8_t", name, q[k * rows : (k + 1) * rows], rom, 24))
        arrays.append(f"static const int8_t *const FIN_Q{i}[{len(chunks)}] = {{{', '.join(chunks)}}};\n")
        arrays += [_array("float", f"FIN_S{i}", scale, rom), _array("float", f"FIN_B{i}", layer.bias, rom)]
        layers.append(
            f"    {{FIN_Q{i}, FIN_S{i}, FIN_B{i}, {rows}, {n_in}, {n_out}, {_ACTIVATION[layer.activation]}}},"
        )
    bound = max(127 * 127 * layer.weight.shape[1] for layer in net.layers)
    values = {**_common(net), "ACC_BOUND": str(bound), "ARRAYS": "\n".join(arrays), "LAYERS": "\n".join(layers)}
    return _fill("fin_policy_q8.h.in", values), _fill("fin_policy_q8.c.in", values)


def write_c(net: PolicyNetwork, out: Path) -> CSources:
    """Write the float and int8 C sources of ``net`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = CSources(out / "fin_policy.h", out / "fin_policy.c", out / "fin_policy_q8.h", out / "fin_policy_q8.c")
    header, source = float_source(net)
    q8_header, q8 = q8_source(net)
    for path, text in zip(
        (paths.header, paths.source, paths.q8_header, paths.q8_source), (header, source, q8_header, q8), strict=True
    ):
        path.write_text(text)
    return paths
