"""The whole on-board controller in C: ``fin_controller_cycle`` = C pipeline -> C membership controller -> C policy.

``write_controller`` adds to a policy export the pipeline and controller sources of its env's default vehicle
(``agents.export.pipeline_c``) and ``fin_controller.{h,c}``; ``CController`` compiles them with the float32 or int8
policy into a host library and calls ``fin_controller_cycle`` through ctypes; ``controller_episode`` flies the Python
plant with nothing but that C controller in the loop (the env's own observation is ignored: the C pipeline builds
its own from the raw samples), the closed-loop proof of the whole export.
"""

from __future__ import annotations

import ctypes
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from agents.export.c_policy import CSRC, f32_literal
from agents.export.pipeline_c import SOURCES, CPipeline, build_host_library, config_headers, write_sources
from fin_env.config import ConfigError, VehicleConfig, load_vehicle

__all__ = [
    "CONTROLLER_SOURCES",
    "CController",
    "ControllerPolicy",
    "c_initializer",
    "controller_episode",
    "write_controller",
]

CONTROLLER_SOURCES = ("fin_controller.h", "fin_controller.c")
VARIANTS = {"float": "fin_policy", "int8": "fin_policy_q8", "membership": ""}  # the policy source each builds with


def write_controller(directory: Path, env_id: str) -> list[Path]:
    """Write the pipeline, membership controller and ``fin_controller`` sources for ``env_id``'s default vehicle."""
    from fin_env.envs import default_vehicle

    vehicle = load_vehicle(default_vehicle(env_id))
    files = write_sources(directory, config_headers(vehicle))
    files += [Path(shutil.copyfile(CSRC / name, directory / name)) for name in CONTROLLER_SOURCES]
    return files


class CController(CPipeline):
    """A host build of ``fin_controller.c`` with its pipeline, controller and policy.

    ``variant``: ``float`` or ``int8`` (the policy it calls), or ``membership`` (the membership controller alone).

    The ``CPipeline`` structs and ``samples``/``commands`` helpers apply; ``reset`` starts the controller's own
    (file-static) state and ``cycle`` runs one fin cycle.
    """

    @classmethod
    def build_controller(
        cls, directory: Path, vehicle: VehicleConfig, variant: str = "float", real: str = "double"
    ) -> CController:
        """Compile ``directory``'s controller (written by ``write_controller``) into ``directory/build-<variant>``."""
        if not (directory / "fin_controller.c").is_file():
            raise ConfigError(f"{directory}: no fin_controller.c (export a policy with an env to get one)")
        if variant not in VARIANTS:
            raise ConfigError(f"controller variant {variant!r}: use one of {list(VARIANTS)}")
        build = directory / f"build-{variant}-{real}"
        build.mkdir(exist_ok=True)
        policy = VARIANTS[variant]
        policy_files = (f"{policy}.h", f"{policy}.c") if policy else ()
        for name in (*SOURCES, *CONTROLLER_SOURCES, *policy_files, "fin_pipeline_config.h", "fin_membership_config.h"):
            shutil.copyfile(directory / name, build / name)
        flags = [*([f"{build / policy}.c"] if policy else []), str(build / "fin_controller.c")]
        flags += {"int8": ["-DFIN_CONTROLLER_Q8"], "membership": ["-DFIN_CONTROLLER_MEMBERSHIP"]}.get(variant, [])
        flags += ["-DFIN_REAL_FLOAT"] if real == "float" else []
        library = build_host_library(build, extra_flags=tuple(flags))
        return cls(library, vehicle, real=real)

    def reset(self, launch_ned_m: np.ndarray, surge_speed_mps: float) -> None:
        """``fin_controller_reset``: the next ``cycle`` is the pre-launch one."""
        self.launch = (np.asarray(launch_ned_m, dtype=float).copy(), float(surge_speed_mps))
        launch = self._launch(*(float(v) for v in launch_ned_m))
        self.lib.fin_controller_reset.argtypes = [ctypes.POINTER(self._launch), self._launch._type_]
        self.lib.fin_controller_reset(ctypes.byref(launch), float(surge_speed_mps))

    def cycle(self, samples: ctypes.Structure, commands: ctypes.Structure) -> np.ndarray:
        """``fin_controller_cycle``: the fin command (float64, per fin thrust, lift, bias)."""
        out = (self.Command * self.n_fins)()
        self.lib.fin_controller_cycle.argtypes = [ctypes.c_void_p] * 3
        self.lib.fin_controller_cycle(ctypes.byref(samples), ctypes.byref(commands), out)
        return np.array([[c.thrust, c.lift, c.bias] for c in out]).ravel()


def controller_episode(
    env_id: str, seed: int, controller: CController, degradation: Any = None, record: list[Any] | None = None
) -> dict[str, float]:
    """One seeded episode of the Python plant flown by the C controller alone; its metrics.

    ``record``: a list that receives ``(samples, commands, command)`` of every cycle (the AVR run's inputs).
    """
    import gymnasium as gym

    from agents.export.pipeline_check import _Tap, episode_metrics

    env = gym.make(env_id, **({"degradation": degradation} if degradation is not None else {}))
    tap = _Tap(env, controller)
    env.reset(seed=seed)
    tap.start()
    infos: list[dict[str, Any]] = []
    rewards: list[float] = []
    done = False
    while not done:
        samples, commands = tap.inputs()
        action = controller.cycle(samples, commands)
        if record is not None:
            record.append((samples, commands, action))
        _, reward, terminated, truncated, info = env.step(action.astype(np.float32))
        infos.append(info)
        rewards.append(float(reward))
        done = terminated or truncated
    env.close()
    return episode_metrics(infos, rewards)


def c_initializer(value: Any) -> str:
    """A C initializer of a ctypes struct, array or scalar (floats as float literals): the AVR's recorded inputs."""
    if isinstance(value, ctypes.Structure):
        return "{" + ", ".join(c_initializer(getattr(value, name)) for name, *_ in value._fields_) + "}"
    if isinstance(value, ctypes.Array):
        return "{" + ", ".join(c_initializer(v) for v in value) + "}"
    if isinstance(value, float):
        return f32_literal(value)
    return str(int(value))


class ControllerPolicy:
    """The whole C controller as the ``PolicyPredictor`` of ``evaluate --policy DIR`` (one env: ``evaluate``'s).

    It ignores the observation it is handed: each cycle it reads the raw samples and commands the env's INS used
    (``agents.export.pipeline_check``'s tap) and returns ``fin_controller_cycle``'s command. ``DIR`` flies the
    float32 policy, ``DIR/fin_policy_q8.c`` the int8 one.
    """

    def __init__(self, path: str | Path, env: Any) -> None:
        from agents.export.pipeline_check import _Tap

        path = Path(path)
        variant = "int8" if path.name.startswith("fin_policy_q8") else "float"
        directory = path if path.is_dir() else path.parent
        base = env.unwrapped
        from agents.export.c_runtime import header_defines
        from fin_env.envs import default_vehicle

        header = directory / "fin_policy.h"
        exported = header_defines(header).get("FIN_POLICY_ENV_ID", '""').strip('"') if header.is_file() else ""
        if exported and load_vehicle(default_vehicle(exported)).name != base.vehicle.name:
            raise ConfigError(
                f"{directory}: exported for {exported} (vehicle {load_vehicle(default_vehicle(exported)).name}); "
                f"this env flies {base.vehicle.name}: evaluate it on an env of that vehicle"
            )
        self.controller = CController.build_controller(directory, base.vehicle, variant)
        self.tap = _Tap(env, self.controller)
        self.vec_normalize = None
        self._started = False

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The C controller's command for the cycle the env just ran (the observation is not read)."""
        if np.ndim(observation) == 2 and len(observation) != 1:
            raise ValueError(f"the C controller flies one vehicle: got a batch of {len(observation)} observations")
        if not self._started or (episode_start is not None and bool(np.asarray(episode_start).ravel()[0])):
            self.tap.start()
            self._started = True
        action = self.controller.cycle(*self.tap.inputs()).astype(np.float32)
        return (action if np.ndim(observation) == 1 else action[None]), state
