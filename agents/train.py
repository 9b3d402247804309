"""Train PPO, SAC or RecurrentPPO (``ppo_lstm``) on a FinUUV env with rl-zoo3's config format, flags and log layout.

``logs/<algo>/<env>_<n>/`` holds ``<env>.zip`` (final model), ``best_model.zip`` with its own
``best_model_vecnormalize.pkl`` and ``evaluations.npz`` (``SameEpisodesEvalCallback``: the same seeded episodes at
every evaluation), ``checkpoints/`` (CheckpointCallback, with the VecNormalize statistics), ``vecnormalize.pkl``,
``config.yml`` (the hyperparameters used), ``args.yml`` and, once it finished, ``result.yml`` (steps, wall time);
TensorBoard runs go under ``-tb DIR``. ``--resume`` continues the newest run of that algorithm and environment from
its last checkpoint.
"""

from __future__ import annotations

import re
import time
import warnings
import zipfile
from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError

from agents.policies import ALGORITHMS, algorithm_class
from agents.shipped import CONFIG_DIR
from fin_env.config import ConfigError, StrictModel, format_validation_error, read_yaml, require_mapping

__all__ = ["Hyperparams", "LinearSchedule", "TrainResult", "load_hyperparams", "resolve_schedules", "train"]

ALGOS = ALGORITHMS  # ppo, sac and ppo_lstm (sb3-contrib RecurrentPPO), rl-zoo3's names; the CLI's choices
TRAIN_SEED_LIMIT = 1_000_000  # training seeds stay below this; evaluation seeds are drawn above it


class Hyperparams(StrictModel):
    """One environment's entry of an rl-zoo3 hyperparameter file (the keys fin-env reads; the rest go to the algo)."""

    n_envs: int = Field(default=1, ge=1, le=64, description="Parallel environments.")
    n_timesteps: float = Field(gt=0, description="Total training steps.")
    policy: str = Field(default="MlpPolicy", description="SB3 policy class name.")
    normalize: bool | dict[str, Any] = Field(default=False, description="VecNormalize (True or its kwargs).")
    policy_kwargs: dict[str, Any] | str = Field(
        default_factory=dict, description="Policy kwargs as a mapping (a zoo 'dict(...)' string is parsed safely)."
    )
    env_kwargs: dict[str, Any] = Field(default_factory=dict, description="gym.make kwargs (e.g. degradation).")
    env_wrapper: str | dict[str, dict[str, Any]] | None = Field(
        default=None, description="One wrapper as a dotted class path, or {dotted path: kwargs} (rl-zoo3 form)."
    )
    vec_env_wrapper: str | dict[str, dict[str, Any]] | None = Field(
        default=None,
        description="One SB3 VecEnvWrapper (dotted path or {path: kwargs}), inside VecNormalize (rl-zoo3 form).",
    )
    callback: str | dict[str, dict[str, Any]] | list[str | dict[str, dict[str, Any]]] | None = Field(
        default=None, description="SB3 callbacks by dotted path, or {dotted path: kwargs} (rl-zoo3 form)."
    )
    algo_kwargs: dict[str, Any] = Field(default_factory=dict, description="Everything else, passed to the algorithm.")


_ZOO_ONLY = {
    "env_wrapper",
    "vec_env_wrapper",
    "callback",
    "frame_stack",
    "monitor_kwargs",
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "policy_kwargs",
    "env_kwargs",
}


def _parse_dict_call(text: str) -> dict[str, Any]:
    """Parse rl-zoo's ``dict(net_arch=[64, 64], ...)`` strings without eval (literals and nested dict() only)."""
    import ast

    def convert(node: ast.AST) -> Any:
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
            return {kw.arg: convert(kw.value) for kw in node.keywords}
        return ast.literal_eval(node)

    try:
        tree = ast.parse(text.strip(), mode="eval")
        value = convert(tree.body)
    except (SyntaxError, ValueError) as exc:
        raise ConfigError(f"policy_kwargs {text!r}: only literals and dict(...) are accepted ({exc})") from None
    if not isinstance(value, dict):
        raise ConfigError(f"policy_kwargs {text!r}: must be a mapping")
    return value


def load_hyperparams(algo: str, env_id: str, conf_file: str | Path | None = None) -> Hyperparams:
    """The entry for ``env_id`` (or ``default``) of ``configs/<algo>.yml`` or ``conf_file``, validated."""
    path = Path(conf_file) if conf_file else CONFIG_DIR / f"{algo}.yml"
    if not path.is_file():
        raise ConfigError(f"hyperparameter file {str(path)!r} does not exist")
    data = require_mapping(read_yaml(path) or {}, path, "a hyperparameter file (env ID → entry)")
    if env_id in data:
        entry = data[env_id]
    elif "default" in data:
        entry = data["default"]
    else:
        raise ConfigError(f"{path}: no entry for {env_id!r} (and no 'default'); entries: {sorted(data)}")
    if not isinstance(entry, dict):
        raise ConfigError(f"{path}: the entry for {env_id!r} must be a mapping")
    known = {k: v for k, v in entry.items() if k in _ZOO_ONLY}
    unsupported = sorted({"frame_stack"} & set(known))
    if unsupported:
        raise ConfigError(f"{path}: {env_id}: {unsupported} are not supported by fin-env train (use rl_zoo3.train)")
    known.pop("monitor_kwargs", None)
    for key in ("env_wrapper", "vec_env_wrapper"):
        if isinstance(known.get(key), list):
            if len(known[key]) != 1:
                raise ConfigError(f"{path}: {env_id}: {key}: fin-env train takes one wrapper")
            known[key] = known[key][0]
    known["algo_kwargs"] = {k: v for k, v in entry.items() if k not in _ZOO_ONLY}
    try:
        params = Hyperparams.model_validate(known)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(f"{path}: {env_id}", exc)) from None
    if isinstance(params.policy_kwargs, str):
        params = params.model_copy(update={"policy_kwargs": _parse_dict_call(params.policy_kwargs)})
    resolve_schedules(params.algo_kwargs, f"{path}: {env_id}")  # a bad schedule fails here, before any training
    return params


SCHEDULED = ("learning_rate", "clip_range", "clip_range_vf")  # algo kwargs that may be rl-zoo3's "lin_<value>"


class LinearSchedule:
    """rl-zoo3's ``lin_<value>``: ``value`` at the start of training, falling linearly to 0 at the end.

    SB3 calls a schedule with the remaining progress (1 → 0); a class rather than a closure so saved models load.
    """

    def __init__(self, initial: float) -> None:
        self.initial = initial

    def __call__(self, progress_remaining: float) -> float:
        """The value at ``progress_remaining`` (1 at the start of training, 0 at the end)."""
        return progress_remaining * self.initial

    def __repr__(self) -> str:
        return f"LinearSchedule({self.initial!r})"


def resolve_schedules(algo_kwargs: dict[str, Any], where: str = "algo_kwargs") -> dict[str, Any]:
    """``algo_kwargs`` with every ``lin_<value>`` string of ``SCHEDULED`` replaced by a ``LinearSchedule``."""
    resolved = dict(algo_kwargs)
    for key in SCHEDULED:
        value = resolved.get(key)
        if not isinstance(value, str):
            continue
        try:
            if not value.startswith("lin_"):
                raise ValueError
            initial = float(value[len("lin_") :])
        except ValueError:
            raise ConfigError(
                f"{where}: {key} = {value!r}: a number or 'lin_<number>' (linear decay to 0) is allowed"
            ) from None
        if not initial > 0:
            raise ConfigError(f"{where}: {key} = {value!r}: the initial value must be > 0")
        resolved[key] = LinearSchedule(initial)
    return resolved


def resolve_wrapper(spec: str | dict[str, dict[str, Any]] | None) -> tuple[Any, dict[str, Any]]:
    """(wrapper class, kwargs) of an ``env_wrapper`` or ``vec_env_wrapper`` entry, imported by dotted path."""
    import importlib

    if spec is None:
        return None, {}
    dotted, kwargs = (spec, {}) if isinstance(spec, str) else next(iter(spec.items()))
    module_name, _, attr = dotted.rpartition(".")
    try:
        return getattr(importlib.import_module(module_name), attr), dict(kwargs or {})
    except (ImportError, AttributeError, ValueError):
        raise ConfigError(f"{dotted!r}: no such class (a dotted path to a wrapper, callback or policy class)") from None


def resolve_policy(name: str) -> Any:
    """An algorithm's policy: SB3's name for one (``MlpPolicy``) as it is, a dotted path imported as a class."""
    if "." not in name:
        return name
    policy, _ = resolve_wrapper(name)
    return policy


def _next_run_dir(root: Path, env_id: str) -> Path:
    runs = [
        int(m.group(1)) for p in root.glob(f"{env_id}_*") if (m := re.fullmatch(rf"{re.escape(env_id)}_(\d+)", p.name))
    ]
    return root / f"{env_id}_{max(runs, default=0) + 1}"


def _latest_complete_checkpoint(folder: Path, with_stats: bool) -> Path | None:
    """The newest ``rl_model_<n>_steps.zip`` that a killed run finished writing, or None.

    SB3's ``CheckpointCallback`` writes the model, then its VecNormalize statistics: a run killed in between (or in
    the middle of the zip) leaves a checkpoint that cannot be resumed, so the one before it is taken.
    """
    from agents.policies import checkpoint_vecnormalize_path

    ckpts = sorted(folder.glob("rl_model_*_steps.zip"), key=lambda p: int(p.stem.split("_")[-2]), reverse=True)
    for ckpt in ckpts:
        if zipfile.is_zipfile(ckpt) and (not with_stats or checkpoint_vecnormalize_path(ckpt).is_file()):
            return ckpt
    return None


def _latest_run_dir(root: Path, env_id: str) -> Path | None:
    runs = sorted(
        (int(m.group(1)), p)
        for p in root.glob(f"{env_id}_*")
        if (m := re.fullmatch(rf"{re.escape(env_id)}_(\d+)", p.name))
    )
    return runs[-1][1] if runs else None


VEC_ENVS = ("auto", "dummy", "native")


def _training_env(
    env_id: str,
    params: Hyperparams,
    seed: int,
    run_dir: Path | None,
    vec_env: str,
    vec_kwargs: dict[str, Any],
    n_envs: int | None = None,
) -> Any:
    """A VecEnv of the run: the native vector env (``VecMonitor``) or a ``DummyVecEnv`` (``Monitor`` per env).

    ``run_dir`` None: no monitor file (the evaluation env). ``n_envs`` overrides the config's. The config's
    ``vec_env_wrapper`` wraps either (VecNormalize goes outside it).
    """
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecMonitor

    if vec_env not in VEC_ENVS:
        raise ConfigError(f"--vec-env {vec_env!r}: use one of {list(VEC_ENVS)}")
    has_native = gym.spec(env_id).vector_entry_point is not None
    if vec_env == "native" and not has_native:
        raise ConfigError(f"--vec-env native: {env_id} has no native vector env (Straight, Turn and Climb do)")
    if vec_env == "native" and params.env_wrapper is not None:
        raise ConfigError("--vec-env native: env_wrapper wraps single envs; use --vec-env dummy with it")
    venv: Any
    native = None
    if vec_env == "native" or (vec_env == "auto" and has_native and params.env_wrapper is None):
        native = _native_vec_env(env_id, n_envs or params.n_envs, seed, params.env_kwargs, strict=vec_env == "native")
    if native is not None:
        if run_dir is None:
            venv = VecMonitor(native)
        else:
            (run_dir / "monitor").mkdir(parents=True, exist_ok=True)
            monitor = str(run_dir / "monitor" / "monitor.csv")
            venv = VecMonitor(native, filename=monitor, info_keywords=("is_success",))
    else:
        monitor_dir = None if run_dir is None else str(run_dir / "monitor")
        venv = make_vec_env(env_id, n_envs=n_envs or params.n_envs, seed=seed, monitor_dir=monitor_dir, **vec_kwargs)
    wrapper, kwargs = resolve_wrapper(params.vec_env_wrapper)
    return venv if wrapper is None else wrapper(venv, **kwargs)


def _native_vec_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any], strict: bool) -> Any:
    """The native SB3 vector env, or None (with a warning) for a configuration it does not run unless ``strict``."""
    from fin_env.envs.sb3 import make_sb3_vec_env
    from fin_env.envs.vector import NativeUnsupported

    try:
        return make_sb3_vec_env(env_id, n_envs, seed=seed, env_kwargs=env_kwargs)
    except NativeUnsupported as error:
        if strict:
            raise ConfigError(f"--vec-env native: {error}") from error
        warnings.warn(f"{error}; training on a DummyVecEnv of single envs", stacklevel=3)
        return None


def _configured_callbacks(spec: Any) -> list[Any]:
    """The config's ``callback`` entries (one, or a list; each a dotted path or {path: kwargs}), instantiated."""
    specs = [] if spec is None else spec if isinstance(spec, list) else [spec]
    out = []
    for entry in specs:
        cls, kwargs = resolve_wrapper(entry)
        try:
            out.append(cls(**kwargs))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"callback {entry!r}: {exc}") from None
    return out


def _residual_meta(env_id: str, params: Hyperparams) -> dict[str, Any] | None:
    """``residual.yml`` of a run that learns a residual on the controller (either residual wrapper), else None."""
    import inspect

    from agents.residual import Residual, ResidualActionWrapper, ResidualVecEnv

    for spec in (params.env_wrapper, params.vec_env_wrapper):
        wrapper, kwargs = resolve_wrapper(spec)
        if wrapper is not None and issubclass(wrapper, (ResidualActionWrapper, ResidualVecEnv)):
            defaults = inspect.signature(wrapper).parameters  # the wrapper's own defaults
            shape = Residual(
                **{
                    key: kwargs.get(key, defaults[key].default)
                    for key in ("scale", "common_mode", "deadzone", "history", "critic_degradation")
                    if key in defaults  # the single env's wrapper has no critic_degradation
                }
            )
            return {"env": env_id, **shape.meta()}
    return None


def _check_critic_view(
    env_id: str, params: Hyperparams, policy: Any, residual: dict[str, Any] | None, n_fins: int
) -> None:
    """A residual's critic-only degradation features and an ``AsymmetricPolicy`` come together, of one width."""
    from agents.asymmetric import AsymmetricPolicy, critic_width

    asymmetric = isinstance(policy, type) and issubclass(policy, AsymmetricPolicy)
    wanted = critic_width(n_fins) if residual is not None and residual.get("critic_degradation") else 0
    kwargs = params.policy_kwargs if isinstance(params.policy_kwargs, dict) else {}
    if wanted and not asymmetric:
        raise ConfigError(
            f"{env_id}: the residual's critic_degradation needs policy agents.asymmetric.AsymmetricPolicy "
            f"(with {params.policy} the actor would see the degradation, which a deployed policy does not have)"
        )
    if asymmetric and kwargs.get("critic_features") != wanted:
        raise ConfigError(
            f"{env_id}: policy_kwargs critic_features = {kwargs.get('critic_features')!r}: must be {wanted}, the "
            f"degradation features of a {n_fins}-fin vehicle (the residual wrapper needs critic_degradation: true)"
        )


class TrainResult(StrictModel):
    """Where a training run wrote its files, and how long it took."""

    run_dir: str
    model_path: str
    timesteps: int
    wall_time_s: float
    resumed_from: str | None = None


def train(
    algo: str,
    env_id: str,
    n_timesteps: int | None = None,
    seed: int = 0,
    log_folder: str | Path = "logs",
    tensorboard_log: str | Path | None = None,
    progress: bool = False,
    resume: bool = False,
    conf_file: str | Path | None = None,
    eval_freq: int = 10_000,
    eval_episodes: int = 10,
    save_freq: int = 10_000,
    verbose: int = 0,
    vec_env: str = "auto",
) -> TrainResult:
    """Train and save in rl-zoo3's layout; see the module docstring.

    ``vec_env``: ``native`` trains on the native vector env (``fin_env.envs.sb3``, one process, batched kernels,
    ``VecMonitor``), ``dummy`` on SB3's ``DummyVecEnv`` of single envs (``Monitor`` each); ``auto`` picks native when
    the env has one and no ``env_wrapper`` is configured. Both give the same episodes for the same seed.
    """
    import gymnasium as gym
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.callbacks import RewardTermsCallback, SameEpisodesEvalCallback, SaveBestVecNormalize
    from agents.policies import checkpoint_vecnormalize_path

    cls: Any = algorithm_class(algo)  # an unknown --algo fails here, before any file is written
    if env_id not in gym.registry:
        raise ConfigError(f"unknown environment {env_id!r}")
    if not 0 <= seed < TRAIN_SEED_LIMIT:
        raise ConfigError(f"--seed {seed}: training seeds must lie in [0, {TRAIN_SEED_LIMIT}) (evaluation uses above)")
    params = load_hyperparams(algo, env_id, conf_file)
    configured = _configured_callbacks(params.callback)  # a bad callback or policy fails before any file is written
    policy = resolve_policy(params.policy)
    total = int(n_timesteps if n_timesteps is not None else params.n_timesteps)
    root = Path(log_folder) / algo
    run_dir, checkpoint = None, None
    if resume:
        run_dir = _latest_run_dir(root, env_id)
        if run_dir is None:
            raise ConfigError(f"--resume: no earlier run under {root}/{env_id}_*")
        checkpoint = _latest_complete_checkpoint(run_dir / "checkpoints", bool(params.normalize))
        if checkpoint is None:
            raise ConfigError(f"--resume: {run_dir} has no complete checkpoint yet")
    run_dir = run_dir or _next_run_dir(root, env_id)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yml").write_text(yaml.safe_dump({env_id: params.model_dump()}, sort_keys=True))
    (run_dir / "args.yml").write_text(
        yaml.safe_dump({"algo": algo, "env": env_id, "n_timesteps": total, "seed": seed, "resume": resume})
    )
    wrapper, wrapper_kwargs = resolve_wrapper(params.env_wrapper)
    vec_kwargs: dict[str, Any] = {
        "env_kwargs": params.env_kwargs,
        "wrapper_class": wrapper,
        "wrapper_kwargs": wrapper_kwargs,
    }
    env = _training_env(env_id, params, seed, run_dir, vec_env, vec_kwargs)
    eval_seed = seed + TRAIN_SEED_LIMIT // 2
    eval_env = _training_env(env_id, params, eval_seed, None, vec_env, vec_kwargs, n_envs=1)
    residual = _residual_meta(env_id, params)
    _check_critic_view(env_id, params, policy, residual, len(env.get_attr("fin_names", indices=[0])[0]))
    if residual is not None:
        earlier = run_dir / "residual.yml"
        if resume and earlier.is_file():  # a fault gate fitted on the run (fin-env fit-gate) stays with it
            gate = (yaml.safe_load(earlier.read_text()) or {}).get("gate")
            if gate is not None:
                residual["gate"] = gate
        earlier.write_text(yaml.safe_dump(residual))
    norm_kwargs = params.normalize if isinstance(params.normalize, dict) else {}
    if params.normalize:
        if checkpoint is not None:
            env = VecNormalize.load(str(checkpoint_vecnormalize_path(checkpoint)), env)
        else:
            env = VecNormalize(env, **norm_kwargs)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False, **norm_kwargs)
    if checkpoint is not None:
        model = cls.load(
            checkpoint, env=env, device="cpu", tensorboard_log=str(tensorboard_log) if tensorboard_log else None
        )
    else:
        model = cls(
            policy,
            env,
            seed=seed,
            verbose=verbose,
            device="cpu",
            policy_kwargs=params.policy_kwargs,
            tensorboard_log=str(tensorboard_log) if tensorboard_log else None,
            **resolve_schedules(params.algo_kwargs),
        )
    per_env = max(1, params.n_envs)
    callbacks = [*configured]
    callbacks += [
        RewardTermsCallback(),
        CheckpointCallback(
            save_freq=max(1, save_freq // per_env),
            save_path=str(run_dir / "checkpoints"),
            save_vecnormalize=bool(params.normalize),
        ),
        SameEpisodesEvalCallback(
            eval_env,
            eval_seed,
            best_model_save_path=str(run_dir),
            log_path=str(run_dir),
            eval_freq=max(1, eval_freq // per_env),
            n_eval_episodes=eval_episodes,
            deterministic=True,
            verbose=verbose,
            callback_on_new_best=SaveBestVecNormalize(str(run_dir)) if params.normalize else None,
        ),
    ]
    start = time.perf_counter()
    remaining = max(0, total - model.num_timesteps) if checkpoint is not None else total
    model.learn(
        total_timesteps=remaining,
        callback=CallbackList(callbacks),
        progress_bar=progress,
        reset_num_timesteps=checkpoint is None,
        tb_log_name=f"{env_id}_{algo}",
    )
    wall = time.perf_counter() - start
    model_path = run_dir / f"{env_id}.zip"
    model.save(model_path)
    if params.normalize:
        env.save(str(run_dir / "vecnormalize.pkl"))
    env.close()
    eval_env.close()
    result = TrainResult(
        run_dir=str(run_dir),
        model_path=str(model_path),
        timesteps=int(model.num_timesteps),
        wall_time_s=wall,
        resumed_from=str(checkpoint) if checkpoint else None,
    )
    (run_dir / "result.yml").write_text(yaml.safe_dump(result.model_dump(), sort_keys=True))  # the run finished
    return result
