"""Trained policies: the ones bundled as package data, loaded by name, and any SB3 model .zip by path."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agents.policy_files import checkpoint_vecnormalize_path, normalizer_file, residual_file
from fin_env.config import ConfigError, load_vehicle, read_yaml, require_mapping

__all__ = [
    "ALGORITHMS",
    "algorithm_class",
    "bundled_policies",
    "checkpoint_vecnormalize_path",
    "load_trained_policy",
    "saved_algorithm",
]

TRAINED_DIR = Path(__file__).resolve().parent / "trained"
# rl-zoo3's names: ppo_lstm is sb3-contrib's RecurrentPPO (an LSTM in the actor and in the critic)
ALGORITHMS = ("ppo", "sac", "ppo_lstm")
_POLICY_MODULES = {  # the module of the policy class an SB3 .zip records, per algorithm
    "sb3_contrib.common.recurrent.policies": "ppo_lstm",
    "stable_baselines3.sac.policies": "sac",
    "stable_baselines3.common.policies": "ppo",
}


def algorithm_class(algo: str) -> Any:
    """The SB3 (or sb3-contrib) class of an algorithm of ``ALGORITHMS``."""
    if algo == "ppo_lstm":
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO
    from stable_baselines3 import PPO, SAC

    if algo not in ALGORITHMS:
        raise ConfigError(f"--algo {algo!r}: use one of {list(ALGORITHMS)}")
    return {"ppo": PPO, "sac": SAC}[algo]


def saved_algorithm(path: Path) -> str | None:
    """The algorithm of ``ALGORITHMS`` that saved the model ``path`` (read from its policy class), or None."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            module = json.loads(archive.read("data"))["policy_class"]["__module__"]
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile):
        return None
    return _POLICY_MODULES.get(str(module))


def bundled_policies() -> list[str]:
    """Names of the bundled trained policies (``ppo-straight`` is ``trained/ppo-straight.zip``)."""
    return sorted(p.stem for p in TRAINED_DIR.glob("*.zip"))


def load_trained_policy(name: str) -> Any:
    """Load a bundled policy by name, or an SB3 model from a path (``.zip``; a ``vecnormalize.pkl`` beside it is used).

    An exported policy (``fin-env export``) loads too: ``DIR/model.onnx`` (onnxruntime), ``DIR`` (the float32 C export,
    compiled with the system ``cc``) or ``DIR/fin_policy_q8.c`` (the int8 one). The algorithm (PPO, SAC or
    RecurrentPPO) is read from the policy class the model file records (``saved_algorithm``), else tried as PPO,
    then SAC.
    """
    path = Path(name)
    if path.suffix == ".onnx":
        from agents.export.onnx_export import OnnxPolicy

        return OnnxPolicy(path)
    if path.is_dir() or path.name in ("fin_policy.c", "fin_policy_q8.c"):
        from agents.export.c_runtime import CPolicy

        return CPolicy(path)
    if path.suffix != ".zip":
        path = TRAINED_DIR / f"{name}.zip"
    if not path.is_file():
        raise ConfigError(
            f"unknown policy {name!r}: use 'membership', 'random', a bundled policy {bundled_policies()} "
            "a path to an SB3 model .zip, an exported model.onnx or a C export directory"
        )
    saved = saved_algorithm(path)
    errors = []
    for algo in [algorithm_class(saved)] if saved else [algorithm_class("ppo"), algorithm_class("sac")]:
        try:
            model = algo.load(path, device="cpu")
            break
        except (ValueError, KeyError, TypeError) as exc:
            errors.append(f"{algo.__name__}: {exc}")
    else:
        raise ConfigError(f"{path}: not a PPO, SAC or RecurrentPPO model ({'; '.join(errors)})")
    model = _attach_normalizer(model, path)
    residual = residual_file(path)
    if residual is not None:
        from agents.residual import Residual, ResidualPolicy
        from fin_env.envs import default_vehicle

        meta = require_mapping(read_yaml(residual), residual, "a residual-policy file")
        try:
            env_id, scale = str(meta["env"]), float(meta["scale"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                f"{residual}: needs 'env' (an ID) and 'scale' (a number); {type(exc).__name__}: {exc}"
            ) from None
        common_mode, deadzone = meta.get("common_mode", False), meta.get("deadzone", 0.0)
        try:
            if not isinstance(common_mode, bool):
                raise ValueError(f"common_mode = {common_mode!r} must be true or false")
            shape = Residual(
                scale, common_mode, float(deadzone), meta.get("history", 0), meta.get("critic_degradation", False)
            )
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{residual}: {exc}") from None
        gate = None
        if meta.get("gate") is not None:
            from agents.gate import FaultGate

            gate = FaultGate.load(residual.parent / str(meta["gate"]))
            if gate.env != env_id:
                raise ConfigError(
                    f"{residual}: its gate {meta['gate']!r} was fitted on {gate.env}, the policy on {env_id}"
                )
        return ResidualPolicy(model, load_vehicle(default_vehicle(env_id)), shape, env_id, gate)
    return model


def _attach_normalizer(model: Any, path: Path) -> Any:
    """Attach the VecNormalize statistics saved beside a model (``normalizer_file``)."""
    stats = normalizer_file(path)
    if stats is not None:
        import pickle

        from stable_baselines3.common.vec_env import VecNormalize

        try:
            with stats.open("rb") as handle:
                normalizer = pickle.load(handle)
        except (
            pickle.UnpicklingError,
            EOFError,
            AttributeError,
            ImportError,
            IndexError,
            TypeError,
            ValueError,
        ) as exc:
            raise ConfigError(f"{stats}: not a VecNormalize pickle ({type(exc).__name__}: {exc})") from None
        if not isinstance(normalizer, VecNormalize):
            raise ConfigError(f"{stats}: not a VecNormalize pickle (it holds a {type(normalizer).__name__})")
        normalizer.training = False
        normalizer.norm_reward = False
        model.vec_normalize = normalizer
    return model
