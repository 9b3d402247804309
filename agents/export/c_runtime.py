"""The C export on this machine: compiled with the system ``cc``, called through ctypes, flown as a policy.

``CPolicy`` is the ``PolicyPredictor`` behind ``fin-env evaluate --policy DIR/`` (the float32 ``fin_policy.c`` of an
export directory) and ``--policy DIR/fin_policy_q8.c`` (the int8 one). A residual export is composed with a fresh
Python ``MembershipController`` of its env's default vehicle, as ``agents.residual.ResidualPolicy`` does.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from agents.export.network import residual_controller
from agents.export.pipeline_c import CFLAGS, find_compiler
from fin_env.config import ConfigError

__all__ = ["CLibrary", "CPolicy", "compile_shared", "header_defines"]
_FLOAT_P = ctypes.POINTER(ctypes.c_float)


def compile_shared(
    sources: list[Path], out: Path, defines: tuple[str, ...] = (), include: tuple[Path, ...] = ()
) -> Path:
    """``cc -std=c99 -Wall -Wextra -Werror -O2 -shared -fPIC`` (``pipeline_c.CFLAGS``) of ``sources`` into ``out``.

    Raises:
        ConfigError: no C compiler, or the compiler failed (its first error line).
    """
    cc = find_compiler()
    if cc is None:
        raise ConfigError("no C compiler found (cc, gcc or clang): install one, e.g. `apt-get install gcc`")
    argv = [
        cc,
        *CFLAGS,
        *(f"-D{d}" for d in defines),
        *(f"-I{i}" for i in include),
        *map(str, sources),
        "-o",
        str(out),
        "-lm",
    ]
    result = subprocess.run(argv, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        first = next((line for line in result.stderr.splitlines() if "error" in line), result.stderr.strip())
        raise ConfigError(f"{sources[0]}: the C compiler failed: {first}")
    return out


def header_defines(header: Path) -> dict[str, str]:
    """The ``#define NAME VALUE`` lines of a generated header (comments stripped)."""
    out = {}
    for line in header.read_text().splitlines():
        match = re.match(r"#define\s+(\w+)\s+(.*?)\s*(/\*.*)?$", line)
        if match and match.group(2):
            out[match.group(1)] = match.group(2)
    return out


class CLibrary:
    """A compiled export (float32 or int8, with the host timing harness), called through ctypes.

    Args:
        directory: the export directory (``fin_policy.{h,c}``, ``fin_policy_q8.{h,c}``).
        variant: ``float`` or ``int8``.
        build_dir: where the shared library goes (default: a cache folder under the system temp dir, keyed by the
            sources' hash, so the export directory is only read).
    """

    def __init__(self, directory: Path, variant: str = "float", build_dir: Path | None = None) -> None:
        if variant not in ("float", "int8"):
            raise ConfigError(f"C variant {variant!r}: use 'float' or 'int8'")
        stem = "fin_policy" if variant == "float" else "fin_policy_q8"
        source, header = directory / f"{stem}.c", directory / f"{stem}.h"
        if not source.is_file() or not header.is_file():
            raise ConfigError(f"{directory}: not a fin-env C export (no {stem}.c and {stem}.h; see fin-env export)")
        bench = Path(__file__).resolve().parent / "csrc" / "fin_policy_bench.c"
        digest = hashlib.sha256(source.read_bytes() + header.read_bytes() + bench.read_bytes()).hexdigest()[:16]
        build = build_dir or Path(tempfile.gettempdir()) / "fin-env-c-export"
        build.mkdir(parents=True, exist_ok=True)
        library = build / f"lib{stem}_{digest}.so"
        if not library.is_file():
            staged = build / f"lib{stem}_{digest}.{os.getpid()}.so"
            defines = ("FIN_BENCH_Q8",) if variant == "int8" else ()
            compile_shared([source, bench], staged, defines=defines, include=(directory,))
            staged.replace(library)
        prefix = "FIN_POLICY_Q8_" if variant == "int8" else "FIN_POLICY_"
        defines_ = header_defines(header)
        self.variant = variant
        self.obs_dim = int(defines_[f"{prefix}OBS_DIM"])
        self.act_dim = int(defines_[f"{prefix}ACT_DIM"])
        self.residual = defines_[f"{prefix}RESIDUAL"] == "1"
        self.env_id = header_defines(directory / "fin_policy.h").get("FIN_POLICY_ENV_ID", '""').strip('"')
        self.lib = ctypes.CDLL(str(library))
        self._step = getattr(self.lib, f"{stem}_step")
        self._step.argtypes, self._step.restype = [_FLOAT_P, _FLOAT_P], ctypes.c_int
        if self.residual:
            self._residual = getattr(self.lib, f"{stem}_residual")
            self._residual.argtypes, self._residual.restype = [_FLOAT_P, _FLOAT_P, _FLOAT_P], ctypes.c_int
        self._bench = self.lib.fin_bench_us_per_step
        self._bench.argtypes, self._bench.restype = [_FLOAT_P, ctypes.c_int], ctypes.c_double

    def _rows(self, obs: np.ndarray) -> np.ndarray:
        batch = np.ascontiguousarray(np.atleast_2d(obs), dtype=np.float32)
        if batch.shape[1] != self.obs_dim:
            raise ValueError(f"observation of length {batch.shape[1]}: the export takes {self.obs_dim}")
        return batch

    def step(self, obs: np.ndarray) -> np.ndarray:
        """``fin_policy_step`` on each row of ``obs`` (a residual export's own residual, before its scale)."""
        batch = self._rows(obs)
        out = np.zeros((len(batch), self.act_dim), dtype=np.float32)
        for row, action in zip(batch, out, strict=True):
            self._step(row.ctypes.data_as(_FLOAT_P), action.ctypes.data_as(_FLOAT_P))
        return out

    def command(self, obs: np.ndarray, controller_action: np.ndarray | None = None) -> np.ndarray:
        """The fin command per row: ``fin_policy_residual`` for a residual export, else ``fin_policy_step``."""
        if not self.residual:
            return self.step(obs)
        if controller_action is None:
            raise ValueError("a residual export needs the controller's action")
        batch = self._rows(obs)
        base = np.ascontiguousarray(np.atleast_2d(controller_action), dtype=np.float32)
        out = np.zeros((len(batch), self.act_dim), dtype=np.float32)
        for row, ctrl, action in zip(batch, base, out, strict=True):
            self._residual(row.ctypes.data_as(_FLOAT_P), ctrl.ctypes.data_as(_FLOAT_P), action.ctypes.data_as(_FLOAT_P))
        return out

    def us_per_step(self, obs: np.ndarray, calls: int = 2000) -> float:
        """Microseconds per ``step`` call, timed inside C over ``calls`` calls (no Python in the loop)."""
        row = self._rows(obs)[0]
        return float(self._bench(row.ctypes.data_as(_FLOAT_P), calls))


class CPolicy:
    """A C export flown as an SB3 ``PolicyPredictor``: ``DIR`` (float32) or ``DIR/fin_policy_q8.c`` (int8)."""

    def __init__(self, path: str | Path, vehicle: Any = None) -> None:
        path = Path(path)
        variant = "int8" if path.name.startswith("fin_policy_q8") else "float"
        directory = path if path.is_dir() else path.parent
        self.library = CLibrary(directory, variant)
        self.vec_normalize = None  # the normalisation is inside the C code
        self.controller = residual_controller(self.library.env_id, path, vehicle) if self.library.residual else None

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The exported command for each observation (the controller's action composed in for a residual)."""
        obs = np.asarray(observation, dtype=np.float32)
        base = None
        if self.controller is not None:
            base, _ = self.controller.predict(np.atleast_2d(obs), episode_start=episode_start)
        action = self.library.command(obs, base)
        return (action[0] if obs.ndim == 1 else action), state
