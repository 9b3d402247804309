"""The int8 export on the paper's ATmega2560: cross-compiled with avr-gcc, sized with avr-size, timed in simavr.

``avr_report`` builds ``fin_policy_q8.c`` alone (its flash and SRAM, ``avr-size`` of the object; its stack, avr-gcc's
``-fstack-usage``) and a benchmark firmware (``csrc/fin_policy_avr_main.c`` with recorded inputs in flash), runs the
firmware in simavr at 16 MHz and reads the cycles of every policy step and the actions the AVR computed (checked
against the host build of the same source). A fin cycle is 0.4 s, 6.4 M cycles at 16 MHz.
"""

from __future__ import annotations

import re
import shutil
import struct
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from agents.export.c_policy import CSRC, f32_literal
from fin_env.config import ConfigError

__all__ = ["AVR_PACKAGES", "F_CPU", "MCU", "avr_controller_report", "avr_report", "require_avr_tools"]

MCU, F_CPU = "atmega2560", 16_000_000
FIN_CYCLE_S = 0.4  # one fin cycle, the controller's period
FLASH_BYTES, SRAM_BYTES = 256 * 1024, 8 * 1024
NEAR_FLASH_BYTES = 60 * 1024  # PROGMEM read with 16-bit pointers: the first 64 KB, less the vectors and startup code
AVR_PACKAGES = "gcc-avr avr-libc simavr"
_AVR_CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", f"-mmcu={MCU}", f"-DF_CPU={F_CPU}UL"]


def require_avr_tools() -> dict[str, str]:
    """Paths of avr-gcc, avr-size and simavr, or a ConfigError naming the Debian packages to install."""
    tools = {name: shutil.which(name) for name in ("avr-gcc", "avr-size", "simavr")}
    missing = [name for name, path in tools.items() if path is None]
    if missing:
        raise ConfigError(
            f"--target {MCU} needs {', '.join(missing)}: install the Debian packages {AVR_PACKAGES} "
            f"(apt-get install {AVR_PACKAGES})"
        )
    return {k: str(v) for k, v in tools.items()}


def _run(argv: list[str], what: str, timeout: float = 600.0) -> str:
    result = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, check=False)
    if result.returncode != 0:
        first = next((line for line in result.stderr.splitlines() if "error" in line), result.stderr.strip()[-300:])
        raise ConfigError(f"{what} failed: {first}")
    return result.stdout + result.stderr


def _sizes(avr_size: str, path: Path) -> dict[str, int]:
    """Flash and SRAM bytes of an object or ELF from ``avr-size -A``.

    Flash: every allocated section but ``.bss``/``.noinit`` (``.text``, the PROGMEM data, the initial values of
    ``.data`` and ``.rodata``); SRAM: ``.data``, ``.rodata`` (avr-gcc keeps const data that is not PROGMEM in SRAM)
    and ``.bss``/``.noinit``.
    """
    flash = sram = 0
    for line in _run([avr_size, "-A", str(path)], "avr-size").splitlines():
        parts = line.split()
        if len(parts) < 2 or not parts[0].startswith(".") or not parts[1].isdigit():
            continue
        name, size = parts[0], int(parts[1])
        in_ram = name.startswith((".data", ".rodata", ".bss", ".noinit"))
        in_flash = name.startswith((".text", ".progmem", ".data", ".rodata", ".trampolines", ".vectors", ".init"))
        flash += size if in_flash and not name.startswith((".bss", ".noinit")) else 0
        sram += size if in_ram else 0
    return {"flash": flash, "sram": sram}


def _inputs_header(obs: np.ndarray, controller: np.ndarray | None) -> str:
    def rows(name: str, values: np.ndarray) -> str:
        body = ",\n".join("    {" + ", ".join(f32_literal(float(v)) for v in row) + "}" for row in values)
        return f"static const float {name}[{len(values)}][{values.shape[1]}] PROGMEM = {{\n{body}\n}};\n"

    text = f"#define FIN_AVR_N_INPUTS {len(obs)}\n" + rows("FIN_AVR_OBS", obs)
    return text + (rows("FIN_AVR_CONTROLLER", controller) if controller is not None else "")


def _stack_bytes(su: Path) -> int:
    """Sum of every function's frame in a ``-fstack-usage`` file: an upper bound on the deepest call chain."""
    return sum(int(line.split("\t")[1]) for line in su.read_text().splitlines() if "\t" in line)


def _objects(tools: dict[str, str], sources: list[Path], build: Path, flags: list[str]) -> dict[str, int]:
    """Compile ``sources`` to objects in ``build``; their summed flash, SRAM and stack bound."""
    total = {"flash": 0, "sram": 0, "stack": 0}
    for source in sources:
        obj = build / f"{source.stem}.o"
        _run([tools["avr-gcc"], *_AVR_CFLAGS, *flags, "-fstack-usage", "-c", str(source), "-o", str(obj)], "avr-gcc")
        sizes = _sizes(tools["avr-size"], obj)
        total["flash"] += sizes["flash"]
        total["sram"] += sizes["sram"]
        total["stack"] += _stack_bytes(obj.with_suffix(".su"))
    return total


def _simulate(tools: dict[str, str], elf: Path, steps: int) -> tuple[list[int], np.ndarray]:
    """Run a benchmark firmware in simavr: the cycles of each step (less the timer's overhead) and its floats."""
    output = _run([tools["simavr"], "-m", MCU, "-f", str(F_CPU), str(elf)], "simavr")
    overhead_match = re.search(r"overhead (\d+)", output)
    overhead = int(overhead_match.group(1)) if overhead_match else 0
    cycles, values = [], []
    for match in re.finditer(r"step (\d+) cycles (\d+) action((?: [0-9a-f]{8})+)", output):
        cycles.append(int(match.group(2)) - overhead)
        values.append([struct.unpack("<f", struct.pack("<I", int(h, 16)))[0] for h in match.group(3).split()])
    if len(cycles) != steps or "done" not in output:
        raise ConfigError(f"simavr: expected {steps} steps, read {len(cycles)} ({output.strip()[-200:]!r})")
    return cycles, np.asarray(values, np.float32)


def _figures(prefix: str, code: dict[str, int], firmware: dict[str, int], cycles: list[int]) -> dict[str, Any]:
    return {
        f"{prefix}_flash_bytes": code["flash"],
        f"{prefix}_sram_bytes": code["sram"],
        f"{prefix}_stack_bytes_bound": code["stack"],
        f"{prefix}_firmware_flash_bytes": firmware["flash"],
        f"{prefix}_firmware_sram_bytes": firmware["sram"],
        f"{prefix}_cycles_median": float(np.median(cycles)),
        f"{prefix}_cycles_max": int(np.max(cycles)),
        f"{prefix}_ms_max": 1e3 * float(np.max(cycles)) / F_CPU,
        f"{prefix}_fin_cycle_fraction": float(np.max(cycles)) / (FIN_CYCLE_S * F_CPU),
        f"{prefix}_steps_timed": len(cycles),
    }


def avr_report(
    directory: Path, obs: np.ndarray, controller: np.ndarray | None, host_actions: np.ndarray
) -> dict[str, Any]:
    """Flash, SRAM, stack and simavr cycles of ``directory``'s int8 policy step on the ATmega2560.

    Args:
        directory: the export (``fin_policy_q8.{h,c}``); the build goes to ``directory/avr``.
        obs: recorded raw observations, one per row.
        controller: the controller's command for each (a residual export), else None.
        host_actions: the host build's commands for the same inputs, to check the AVR's against.
    """
    tools = require_avr_tools()
    build = directory / "avr"
    build.mkdir(parents=True, exist_ok=True)
    source = directory / "fin_policy_q8.c"
    code = _objects(tools, [source], build, [f"-I{directory}"])
    if code["flash"] > NEAR_FLASH_BYTES:
        raise ConfigError(
            f"{source}: {code['flash']} bytes of int8 policy in flash: past the first 64 KB the reads would need "
            "pgm_read_*_far, which this export does not generate; use a smaller network (fewer or narrower layers)"
        )
    (build / "fin_avr_inputs.h").write_text(_inputs_header(obs, controller))
    elf = build / "fin_policy_bench.elf"
    main = CSRC / "fin_policy_avr_main.c"
    _run(
        [tools["avr-gcc"], *_AVR_CFLAGS, f"-I{directory}", f"-I{build}", str(main), str(source), "-o", str(elf), "-lm"],
        "avr-gcc (benchmark firmware)",
    )
    cycles, actions = _simulate(tools, elf, len(obs))
    return {
        "mcu": MCU,
        "f_cpu_hz": F_CPU,
        "flash_capacity_bytes": FLASH_BYTES,
        "sram_capacity_bytes": SRAM_BYTES,
        "fin_cycle_budget_cycles": int(FIN_CYCLE_S * F_CPU),
        **_figures("policy", code, _sizes(tools["avr-size"], elf), cycles),
        "policy_max_abs_diff_vs_host": float(np.max(np.abs(actions - host_actions))),
    }


def avr_controller_report(
    directory: Path, env_id: str, variant: str = "int8", cycles: int = 8, seed: int = 0
) -> dict[str, Any]:
    """The whole controller (``fin_controller_cycle``: pipeline, membership controller, int8 policy) on the AVR.

    ``variant="membership"``: the membership controller alone (no policy), the paper's own controller.

    The inputs are the first ``cycles`` fin cycles (the pre-launch one first) of a seeded episode flown by the host
    build of the same sources with the AVR's arithmetic (``FIN_REAL_FLOAT``, int8 policy); its commands are what
    the AVR's are checked against.
    """
    from agents.export.controller_c import CController, c_initializer, controller_episode
    from fin_env.config import load_vehicle
    from fin_env.envs import default_vehicle

    tools = require_avr_tools()
    host = CController.build_controller(directory, load_vehicle(default_vehicle(env_id)), variant, real="float")
    record: list[Any] = []
    controller_episode(env_id, seed, host, record=record)
    record = record[:cycles]
    launch, speed = host.launch
    build = directory / "avr"
    build.mkdir(parents=True, exist_ok=True)
    lines = [
        '#include <avr/pgmspace.h>\n#include "fin_pipeline.h"',
        f"#define FIN_AVR_N_CYCLES {len(record)}",
        f"#define FIN_AVR_SPEED {f32_literal(speed)}",
        "static const fin_real FIN_AVR_LAUNCH[3] = {" + ", ".join(f32_literal(v) for v in launch) + "};",
        f"static const fin_samples FIN_AVR_SAMPLES[{len(record)}] PROGMEM = {{",
        ",\n".join(c_initializer(r[0]) for r in record) + "};",
        f"static const fin_commands FIN_AVR_COMMANDS[{len(record)}] PROGMEM = {{",
        ",\n".join(c_initializer(r[1]) for r in record) + "};",
    ]
    (build / "fin_controller_avr_inputs.h").write_text("\n".join(lines) + "\n")
    membership = variant == "membership"
    flags = [
        f"-I{directory}",
        "-DFIN_REAL_FLOAT",
        "-DFIN_CONTROLLER_MEMBERSHIP" if membership else "-DFIN_CONTROLLER_Q8",
    ]
    names = ("fin_pipeline.c", "fin_membership.c", *(() if membership else ("fin_policy_q8.c",)), "fin_controller.c")
    sources = [directory / name for name in names]
    code = _objects(tools, sources, build, flags)
    elf = build / "fin_controller_bench.elf"
    main = CSRC / "fin_controller_avr_main.c"
    argv = [tools["avr-gcc"], *_AVR_CFLAGS, *flags, f"-I{build}", str(main), *map(str, sources), "-o", str(elf), "-lm"]
    _run(argv, "avr-gcc (controller benchmark firmware)")
    measured, actions = _simulate(tools, elf, len(record))
    host_actions = np.asarray([r[2] for r in record], np.float32)
    return {
        **_figures("controller", code, _sizes(tools["avr-size"], elf), measured),
        "controller_max_abs_diff_vs_host": float(np.max(np.abs(actions - host_actions))),
    }
