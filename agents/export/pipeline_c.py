"""The on-board pipeline and the membership controller in C: generated parameters, sources, a host build, ctypes.

The C sources (``agents/export/csrc``: ``fin_pipeline.{h,c}``, ``fin_membership.{h,c}``) are fixed; everything that
depends on the vehicle, its sensors, the attitude EKF, the dead reckoning and the controller gains is in two
generated headers, ``fin_pipeline_config.h`` and ``fin_membership_config.h`` (``config_headers``), so one export is
one vehicle and sensor configuration. ``write_sources`` puts the sources and the headers in a directory,
``build_host_library`` compiles them with the system ``cc`` into a shared library, and ``CPipeline`` /
``CMembership`` call it through ctypes (the test and closed-loop harness: ``agents.export.pipeline_check``).

The pipeline mirrors the ``ekf`` observation mode with hardware sensors (the vehicle's) and the cycle-mode EKF (either
alignment, either noise policy); any other configuration is refused with a ``ConfigError`` naming the field.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from baselines.config import MembershipGains
from baselines.membership import MembershipController
from fin_env.config import ConfigError, InsConfig, VehicleConfig
from fin_env.envs.base import FinUUVEnv
from fin_env.envs.spaces import Obs
from fin_env.sensing.attitude import NoisePolicy
from fin_env.sensing.attitude_params import (
    NP_ACCEL_QUANT_VAR,
    NP_ACCEL_VAR,
    NP_DYNAMIC_VAR,
    NP_GRAVITY,
    NP_HARDWARE_GYRO,
    NP_HEADING_VAR,
    NP_HONEST,
    NP_MODEL_INTERVAL,
    NP_MODEL_VAR,
    NP_NORM_GAIN,
    NP_P0_VAR,
    NP_RATE_FLOOR_VAR,
    NP_RATE_VAR,
    NP_SQUARE_LAW_K,
    pack_noise_policy,
)
from fin_env.sensing.ins import parse_ins_config, scale_sensor_noise
from fin_env.sensing.navigation import DeadReckoning, FinModelSpeed
from fin_env.sensing.sensor_rows import (
    P_ACC_LSB,
    P_CMP_UPDATE_DT,
    P_CMP_UPDATE_OFFSET,
    P_CMP_UPDATE_STRIDE,
    P_DEP_LSB,
    P_DEP_MAX_COUNT,
    P_DEP_ZERO,
    P_GYR_K,
    P_HALF,
    P_N_SAMPLES,
    P_N_SUB,
    P_OFFSET,
    P_STRIDE,
    pack_sensor_params,
)

__all__ = [
    "CFLAGS",
    "CMembership",
    "CPipeline",
    "CSRC",
    "SOURCES",
    "build_host_library",
    "compass_hold_map",
    "config_headers",
    "find_compiler",
    "write_sources",
]

CSRC = Path(__file__).resolve().parent / "csrc"
SOURCES = ("fin_pipeline.h", "fin_pipeline.c", "fin_membership.h", "fin_membership.c", "fin_host_sizes.c")
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-shared", "-fPIC")
_LOOPS = ("speed", "heading", "pitch", "roll", "depth", "heave", "hover_pitch", "hover_roll", "surge", "yaw")


def _real(value: float) -> str:
    """A C double literal that reads back as exactly ``value`` (shortest round-trip repr)."""
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"a pipeline constant is {x}: every exported constant must be finite")
    text = repr(x)
    return text if any(ch in text for ch in ".en") else text + ".0"


def _init(values: Any) -> str:
    """A C initialiser ``{...}`` of a (nested) sequence of numbers."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 0:
        return _real(float(arr))
    return "{" + ", ".join(_init(row) for row in arr) + "}"


def _check_hardware(ins: InsConfig) -> None:
    """Refuse what the C pipeline does not mirror (it reads the hardware sensors' counts; cycle-mode EKF)."""
    s = ins.sensors
    named = (("accelerometer", s.accelerometer), ("gyro", s.gyro), ("depth", s.depth), ("compass", s.compass))
    for name, sensor in named:
        for switch in ("ideal", "gaussian_only"):
            if getattr(sensor, switch):
                raise ConfigError(
                    f"sensors.{name}.{switch} = True: the C pipeline reads the hardware sensor chain (ADC counts); "
                    "allowed: False"
                )
    if ins.ekf.mode != "cycle":
        raise ConfigError(f"ekf.mode = {ins.ekf.mode!r}: the C pipeline runs the cycle-mode EKF; allowed: 'cycle'")


def compass_hold_map(params: np.ndarray) -> tuple[int, np.ndarray]:
    """(updates per cycle, per sample the index into [previous heading, update 1, ...] it holds), as the kernel does."""
    n_sub, stride, offset = int(params[P_N_SUB]), int(params[P_STRIDE]), int(params[P_OFFSET])
    up_stride, up_offset = int(params[P_CMP_UPDATE_STRIDE]), int(params[P_CMP_UPDATE_OFFSET])
    n_upd = (n_sub - up_offset + up_stride - 1) // up_stride
    hold = np.zeros(int(params[P_N_SAMPLES]), dtype=np.int64)
    for j in range(hold.shape[0]):
        kk = j * stride + offset
        hold[j] = min(n_upd, (kk - up_offset) // up_stride + 1) if kk >= up_offset else 0
    return n_upd, hold


def _pipeline_header(vehicle: VehicleConfig, ins: InsConfig) -> str:
    """``fin_pipeline_config.h`` for ``vehicle`` with the (already noise-scaled) INS configuration ``ins``."""
    _check_hardware(ins)
    g = vehicle.water.gravity_m_s2
    cycle_s = vehicle.fin_model.cycle_s
    sp = pack_sensor_params(ins.sensors, vehicle)
    n_upd, hold = compass_hold_map(sp)
    if n_upd > 255:
        raise ConfigError(f"sensors.compass.update_rate_hz gives {n_upd} updates per cycle: at most 255 are allowed")
    policy = NoisePolicy(ins.ekf, ins.sensors, g, cycle_s)
    npr = pack_noise_policy(policy)
    speed = FinModelSpeed(vehicle)
    tables = speed.library.tables
    dr = DeadReckoning(ins.dead_reckoning, np.random.default_rng(0)).dr
    n_fins = len(vehicle.fin_model.fins)
    obs_dim = len(Obs) + 3 * n_fins
    defines = {
        "FIN_N_FINS": str(n_fins),
        "FIN_OBS_DIM": str(obs_dim),
        "FIN_ACT_DIM": str(3 * n_fins),
        "FIN_N_SAMPLES": str(int(sp[P_N_SAMPLES])),
        "FIN_N_HALF": str(int(sp[P_HALF])),
        "FIN_N_COMPASS": str(n_upd),
        "FIN_CYCLE_S": _real(cycle_s),
        "FIN_BIAS_LIMIT_RAD": _real(math.radians(vehicle.fin_model.bias_limit_deg)),
        "FIN_GRAVITY_M_S2": _real(npr[NP_GRAVITY]),
        "FIN_ACCEL_LSB_M_S2": _real(sp[P_ACC_LSB]),
        "FIN_GYRO_K_RAD_S": _real(sp[P_GYR_K]),
        "FIN_DEPTH_LSB_M": _real(sp[P_DEP_LSB]),
        "FIN_DEPTH_ZERO_COUNT": _real(sp[P_DEP_ZERO]),
        "FIN_DEPTH_MAX_COUNT": _real(sp[P_DEP_MAX_COUNT]),
        "FIN_COMPASS_UPDATE_DT_S": _real(sp[P_CMP_UPDATE_DT]),
        "FIN_COMPASS_HOLD_INIT": "{" + ", ".join(str(int(i)) for i in hold) + "}",
        "FIN_EKF_MID_CYCLE": "1" if ins.ekf.alignment == "mid_cycle" else "0",
        "FIN_EKF_HONEST": str(int(npr[NP_HONEST])),
        "FIN_EKF_HARDWARE_GYRO": str(int(npr[NP_HARDWARE_GYRO])),
        "FIN_EKF_RATE_VAR": _real(npr[NP_RATE_VAR]),
        "FIN_EKF_HEADING_VAR": _real(npr[NP_HEADING_VAR]),
        "FIN_EKF_MODEL_VAR": _real(npr[NP_MODEL_VAR]),
        "FIN_EKF_MODEL_INTERVAL_S": _real(npr[NP_MODEL_INTERVAL]),
        "FIN_EKF_RATE_FLOOR_VAR": _real(npr[NP_RATE_FLOOR_VAR]),
        "FIN_EKF_SQUARE_LAW_K": _real(npr[NP_SQUARE_LAW_K]),
        "FIN_EKF_ACCEL_VAR_INIT": _init(npr[NP_ACCEL_VAR : NP_ACCEL_VAR + 3]),
        "FIN_EKF_ACCEL_QUANT_VAR": _real(npr[NP_ACCEL_QUANT_VAR]),
        "FIN_EKF_DYNAMIC_VAR": _real(npr[NP_DYNAMIC_VAR]),
        "FIN_EKF_NORM_GAIN": _real(npr[NP_NORM_GAIN]),
        "FIN_EKF_P0_VAR": _real(npr[NP_P0_VAR]),
        "FIN_COMPOSITION_NORMALIZE": "1" if speed.composition == 1 else "0",
        "FIN_SPEED_SUBSTEPS": str(speed.substeps),
        "FIN_SPEED_N_GRID": str(len(speed.library.speed_grid)),
        "FIN_SPEED_GRID_INIT": _init(speed.library.speed_grid),
        "FIN_SET_X0_INIT": _init(tables[:, :, 0, 0]),
        "FIN_SET_Z0_INIT": _init(tables[:, :, 1, 0]),
        "FIN_SURGE_MASS_KG": _real(speed.surge_mass_kg),
        "FIN_X_U": _real(speed.x_u),
        "FIN_X_UU": _real(speed.x_uu),
        "FIN_DR_SPEED_STD_MPS": _real(dr[0]),
        "FIN_DR_HEADING_STD_RAD": _real(dr[1]),
        "FIN_DR_FIX_STD_M": _real(dr[2]),
        "FIN_ERROR_DECAY": _real(math.exp(-cycle_s / FinUUVEnv.error_integral_time_s)),
    }
    lines = [
        f"/* fin_pipeline_config.h: generated by agents.export.pipeline_c for vehicle {vehicle.name!r}; do not edit */",
        "#ifndef FIN_PIPELINE_CONFIG_H",
        "#define FIN_PIPELINE_CONFIG_H",
    ]
    for name, value in defines.items():
        lines += [f"#ifndef {name}", f"#define {name} {value}", "#endif"]
    return "\n".join([*lines, "#endif", ""])


def _membership_header(vehicle: VehicleConfig, gains: MembershipGains | None) -> str:
    """``fin_membership_config.h``: the controller's mode, fin layout, gains and filters for ``vehicle``."""
    ctrl = MembershipController(vehicle, gains=gains)
    g = ctrl.gains
    loops = {**{k: getattr(g.cruise, k) for k in _LOOPS[:5]}}
    loops.update({"heave": g.hover.heave, "hover_pitch": g.hover.pitch, "hover_roll": g.hover.roll})
    loops.update({"surge": g.hover.surge, "yaw": g.hover.yaw})
    rows = ", ".join(
        "{" + ", ".join(_real(getattr(loops[k], f)) for f in ("kp", "ki", "kd", "low", "high")) + "}" for k in _LOOPS
    )
    defines = {
        "FIN_MEMBERSHIP_HOVER": "1" if ctrl.mode == "hover" else "0",
        "FIN_MEMBERSHIP_CYCLE_S": _real(ctrl.cycle_s),
        "FIN_MEMBERSHIP_LOOPS_INIT": "{" + rows + "}",
        "FIN_MEMBERSHIP_SIDE_INIT": _init(ctrl.side),
        "FIN_MEMBERSHIP_FORE_INIT": _init(ctrl.fore),
        "FIN_MEMBERSHIP_FEEDFORWARD_PER_SIN": _real(ctrl.feedforward_per_sin),
        "FIN_MEMBERSHIP_REVERSE_SCALE": _real(g.cruise.reverse_scale),
        "FIN_MEMBERSHIP_YAW_RATE_ALPHA": _real(ctrl.yaw_rate_alpha),
        "FIN_MEMBERSHIP_RATE_BIAS_ALPHA": _real(ctrl.rate_bias_alpha),
        "FIN_MEMBERSHIP_LEAD_S": _real(ctrl.lead_s),
    }
    lines = [
        f"/* fin_membership_config.h: generated by agents.export.pipeline_c for vehicle {vehicle.name!r} ({ctrl.mode} "
        "law); do not edit. */",
        "#ifndef FIN_MEMBERSHIP_CONFIG_H",
        "#define FIN_MEMBERSHIP_CONFIG_H",
        *(f"#define {name} {value}" for name, value in defines.items()),
        "#endif",
        "",
    ]
    return "\n".join(lines)


def config_headers(
    vehicle: VehicleConfig,
    sensors: dict[str, Any] | InsConfig | None = None,
    noise_scale: float = 1.0,
    gains: MembershipGains | None = None,
) -> dict[str, str]:
    """The two generated headers, by file name.

    Args:
        vehicle: the vehicle (fins, fin cycle, hull and kinematics sets of the speed model, g).
        sensors: the env's ``sensors=`` argument (``InsConfig`` fields), default the default INS.
        noise_scale: a degradation's sensor-noise scale (the EKF's Q and R follow it, ``scale_sensor_noise``).
        gains: the membership controller's gains (default: the shipped ``membership_gains.yaml``).

    Raises:
        ConfigError: for a configuration the C pipeline does not mirror (named field and the allowed values).
    """
    if not 0.0 <= noise_scale <= 10.0:
        raise ConfigError(f"noise_scale = {noise_scale!r}: allowed 0 to 10 (the sensor_noise degradation's range)")
    ins = scale_sensor_noise(parse_ins_config(sensors), noise_scale)
    return {
        "fin_pipeline_config.h": _pipeline_header(vehicle, ins),
        "fin_membership_config.h": _membership_header(vehicle, gains),
    }


def write_sources(out_dir: str | Path, headers: dict[str, str]) -> list[Path]:
    """Copy the C sources and write the generated ``headers`` into ``out_dir`` (created); returns the files."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name in SOURCES:
        files.append(Path(shutil.copyfile(CSRC / name, out / name)))
    for name, text in headers.items():
        (out / name).write_text(text, encoding="utf-8")
        files.append(out / name)
    return files


def find_compiler() -> str | None:
    """The system C compiler (``cc``, else ``gcc`` or ``clang``) or None."""
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def build_host_library(
    src_dir: str | Path, out_name: str = "libfin_pipeline.so", extra_flags: tuple[str, ...] = ()
) -> Path:
    """Compile the sources in ``src_dir`` with ``cc -std=c99 -Wall -Wextra -Werror -O2 -shared -fPIC``.

    ``extra_flags`` go after those (e.g. ``-DFIN_REAL_FLOAT``).

    Raises:
        ConfigError: no C compiler on PATH, or the compiler's error output when the build fails.
    """
    cc = find_compiler()
    if cc is None:
        raise ConfigError("no C compiler found (cc, gcc or clang): install one, e.g. `apt-get install gcc`")
    src = Path(src_dir)
    out = src / out_name
    cmd = [cc, *CFLAGS, *extra_flags, "-o", str(out), *(str(src / n) for n in SOURCES if n.endswith(".c")), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise ConfigError(f"C build failed ({' '.join(cmd)}):\n{done.stderr.strip()}")
    return out


def _struct(name: str, fields: list[tuple[str, Any]]) -> type[ctypes.Structure]:
    return type(name, (ctypes.Structure,), {"_fields_": fields})


class CPipeline:
    """A compiled pipeline (and membership controller) library of one configuration, called through ctypes.

    ``CPipeline.build`` writes the sources and headers and compiles them; the constructor loads a library built
    from them (e.g. by ``build_host_library`` on sources written by ``write_sources``).

    Args:
        library_path: the shared library.
        vehicle: the vehicle its headers were generated for.
        sensors: the env's ``sensors=`` argument of those headers.
        noise_scale: their sensor-noise scale.
        real: ``"double"`` (the default build) or ``"float"`` (built with ``-DFIN_REAL_FLOAT``, the AVR arithmetic).

    Raises:
        RuntimeError: if the ctypes layout of the structs differs from the compiler's.
    """

    def __init__(
        self,
        library_path: str | Path,
        vehicle: VehicleConfig,
        sensors: dict[str, Any] | InsConfig | None = None,
        noise_scale: float = 1.0,
        real: str = "double",
    ) -> None:
        if real not in ("double", "float"):
            raise ConfigError(f"real = {real!r}: use 'double' or 'float'")
        self.vehicle = vehicle
        self.sensors = sensors
        self.noise_scale = float(noise_scale)
        self.library_path = Path(library_path)
        self.lib = ctypes.CDLL(str(self.library_path))
        sp = pack_sensor_params(scale_sensor_noise(parse_ins_config(sensors), noise_scale).sensors, vehicle)
        self.n_samples = int(sp[P_N_SAMPLES])
        self.header_constants = {
            "accel_lsb": float(sp[P_ACC_LSB]),
            "gyro_k": float(sp[P_GYR_K]),
            "depth_lsb": float(sp[P_DEP_LSB]),
            "depth_zero": float(sp[P_DEP_ZERO]),
        }
        self.n_compass, self.compass_hold = compass_hold_map(sp)
        self.n_fins = len(vehicle.fin_model.fins)
        self.obs_dim = len(Obs) + 3 * self.n_fins
        n, nf = self.n_samples, self.n_fins
        c_real: Any = ctypes.c_double if real == "double" else ctypes.c_float
        command = _struct("fin_command", [("thrust", c_real), ("lift", c_real), ("bias", c_real)])
        self.Samples = _struct(
            "fin_samples",
            [
                ("accel_counts", ctypes.c_int16 * 3 * n),
                ("gyro_counts", ctypes.c_int16 * 2 * n),
                ("depth_counts", ctypes.c_uint16 * n),
                ("compass_rad", c_real * self.n_compass),
                ("has_fix", ctypes.c_uint8),
                ("fix_north_m", c_real),
                ("fix_east_m", c_real),
            ],
        )
        self.Commands = _struct(
            "fin_commands",
            [
                ("speed_mps", c_real),
                ("heading_rad", c_real),
                ("pitch_rad", c_real),
                ("has_depth", ctypes.c_uint8),
                ("depth_m", c_real),
                ("has_target", ctypes.c_uint8),
                ("target_ned_m", c_real * 3),
                ("previous", command * nf),
                ("actuated", command * nf),
            ],
        )
        sizes = self.lib.fin_host_sizes
        sizes.restype = ctypes.c_size_t
        sizes.argtypes = [ctypes.c_int]
        self.state_size, self.membership_size = int(sizes(2)), int(sizes(3))
        for which, struct in ((0, self.Samples), (1, self.Commands)):
            if int(sizes(which)) != ctypes.sizeof(struct):
                raise RuntimeError(f"ctypes layout of {struct.__name__} differs from the C compiler's")
        self._state = ctypes.create_string_buffer(self.state_size)
        self._obs = (ctypes.c_float * self.obs_dim)()
        launch = c_real * 3
        self.lib.fin_pipeline_reset.argtypes = [ctypes.c_void_p, ctypes.POINTER(launch), c_real]
        self.lib.fin_pipeline_observe.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        self._launch = launch
        self.Command = command

    @classmethod
    def build(
        cls,
        vehicle: VehicleConfig,
        sensors: dict[str, Any] | InsConfig | None = None,
        noise_scale: float = 1.0,
        build_dir: str | Path | None = None,
        real: str = "double",
    ) -> CPipeline:
        """Write, compile and load the library of this configuration.

        The sources and headers go into ``build_dir`` (default: a new temporary directory).
        """
        out = Path(build_dir) if build_dir is not None else Path(tempfile.mkdtemp(prefix="fin_pipeline_"))
        write_sources(out, config_headers(vehicle, sensors, noise_scale))
        flags = () if real == "double" else ("-DFIN_REAL_FLOAT",)
        return cls(build_host_library(out, extra_flags=flags), vehicle, sensors, noise_scale, real)

    def reset(self, launch_ned_m: np.ndarray, surge_speed_mps: float) -> None:
        """``fin_pipeline_reset``: the next ``observe`` is the pre-launch cycle."""
        launch = self._launch(*(float(v) for v in launch_ned_m))
        self.lib.fin_pipeline_reset(self._state, ctypes.byref(launch), float(surge_speed_mps))

    def observe(self, samples: ctypes.Structure, commands: ctypes.Structure) -> np.ndarray:
        """``fin_pipeline_observe``: the observation (float32, a copy)."""
        self.lib.fin_pipeline_observe(self._state, ctypes.byref(samples), ctypes.byref(commands), self._obs)
        return np.ctypeslib.as_array(self._obs).copy()


class CMembership:
    """The compiled membership controller of a ``CPipeline``'s library (its own state), through ctypes."""

    def __init__(self, pipeline: CPipeline) -> None:
        self.lib = pipeline.lib
        self._pipeline = pipeline
        self.act_dim = 3 * pipeline.n_fins
        self._state = ctypes.create_string_buffer(pipeline.membership_size)
        self._action = (ctypes.c_float * self.act_dim)()
        self.lib.fin_membership_reset.argtypes = [ctypes.c_void_p]
        self.lib.fin_membership_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        self.lib.fin_membership_cycle.argtypes = [ctypes.c_void_p] * 5
        self.reset()

    def reset(self) -> None:
        """``fin_membership_reset`` (at every episode start)."""
        self.lib.fin_membership_reset(self._state)

    def step(self, obs: np.ndarray) -> np.ndarray:
        """``fin_membership_step`` on one observation; the action (float32, a copy)."""
        buf = np.ascontiguousarray(obs, dtype=np.float32)
        self.lib.fin_membership_step(self._state, buf.ctypes.data_as(ctypes.c_void_p), self._action)
        return np.ctypeslib.as_array(self._action).copy()

    def cycle(self, samples: ctypes.Structure, commands: ctypes.Structure) -> np.ndarray:
        """``fin_membership_cycle``: the pipeline (its state) and this controller in one call; the action (float64)."""
        out = (self._pipeline.Command * (self.act_dim // 3))()
        self.lib.fin_membership_cycle(
            self._pipeline._state, self._state, ctypes.byref(samples), ctypes.byref(commands), out
        )
        return np.array([[c.thrust, c.lift, c.bias] for c in out]).ravel()
