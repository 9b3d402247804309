"""Hyperparameter search for PPO on a FinUUV environment: Optuna locally, or Ray Tune with its Optuna searcher.

The search starts from the environment's entry in ``configs/ppo.yml`` (or ``conf_file``): trial 0 is that entry's
values (where they lie in the space), every trial keeps the entry's other settings (``n_envs``, ``normalize``,
``env_kwargs`` with its training degradation, ``n_epochs``, ``log_std_init``, ...), and the best trial's values are
written back into a copy of the entry: an rl-zoo3-format YAML keyed by env ID that ``fin-env train -conf`` reads.

Search space (``SEARCH_SPACE``; one definition, sampled through Optuna's define-by-run API by both backends):

============== ============================================ =====================================================
parameter      range                                        note
============== ============================================ =====================================================
learning_rate  log-uniform [1e-5, 1e-3]
n_steps        {128, 256, 512, 1024, 2048}                  per env; values whose rollout (n_steps × n_envs)
                                                            exceeds the steps between evaluations are dropped
batch_size     {64, 128, 256, 512}                          capped at the rollout size
gamma          uniform [0.95, 0.999]
gae_lambda     uniform [0.8, 0.99]
ent_coef       {0, 1e-4, 1e-3, 1e-2}
clip_range     {0.1, 0.2, 0.3}
net_width      {32, 64, 128}                                every hidden layer of ``policy_kwargs.net_arch``
                                                            (the entry's depth is kept)
============== ============================================ =====================================================

A trial trains ``steps_per_trial`` steps with the trial's values and evaluates the deterministic policy
``evaluations`` times, evenly spaced (``eval_episodes`` episodes each, the same seeds every time: training seed +
500 000, inside the training-seed range and disjoint from the robustness benchmark's evaluation seeds). The
objective is the mean evaluation reward at the end. Bad trials stop early on their intermediate rewards: Optuna's
``MedianPruner`` (``backend="optuna"``) or Ray Tune's ``ASHAScheduler`` (``backend="ray"``). The best trial is the
best of those that ran to the end.

Outputs in ``out``: ``best_ppo.yml`` (the configuration), ``trials.csv`` (one row per trial: state, evaluations,
timesteps, final reward, values) and, with Ray, Tune's own results under ``ray_results/``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import sys
import time
from collections.abc import Generator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, ValidationError, model_validator

from fin_env.config import ConfigError, StrictModel, format_validation_error

__all__ = [
    "BACKENDS",
    "SEARCH_SPACE",
    "Evaluation",
    "Param",
    "SearchSpace",
    "TuneSettings",
    "TrialSetup",
    "load_tune_settings",
    "run_trial",
    "tune",
    "zoo_entry",
]

BACKENDS = ("optuna", "ray")
ALGOS = ("ppo",)
METRIC = "mean_reward"
OPTUNA_EXTRA = 'pip install "fin-env[ray]"'  # the extra that brings Optuna (and Ray Tune)


# --------------------------------------------------------------------------------------------------------------------
# search space


@dataclass(frozen=True)
class Param:
    """One searched hyperparameter: a (log-)uniform float range or a set of choices."""

    name: str
    kind: Literal["log", "uniform", "choice"]
    low: float = 0.0
    high: float = 0.0
    choices: tuple[float, ...] = ()
    note: str = ""

    def contains(self, value: Any) -> bool:
        """Whether ``value`` lies in this parameter's range (a start point outside it is left to the sampler)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False
        if self.kind == "choice":
            return value in self.choices
        return self.low <= value <= self.high


SEARCH_SPACE: tuple[Param, ...] = (
    Param("learning_rate", "log", 1e-5, 1e-3),
    Param("n_steps", "choice", choices=(128, 256, 512, 1024, 2048), note="per env; capped by the evaluation interval"),
    Param("batch_size", "choice", choices=(64, 128, 256, 512), note="capped at n_steps × n_envs"),
    Param("gamma", "uniform", 0.95, 0.999),
    Param("gae_lambda", "uniform", 0.8, 0.99),
    Param("ent_coef", "choice", choices=(0.0, 1e-4, 1e-3, 1e-2)),
    Param("clip_range", "choice", choices=(0.1, 0.2, 0.3)),
    Param("net_width", "choice", choices=(32, 64, 128), note="width of every hidden layer of net_arch"),
)


@dataclass(frozen=True)
class SearchSpace:
    """``SEARCH_SPACE`` fitted to a budget; called on an Optuna trial (define-by-run), returns the sampled values."""

    params: tuple[Param, ...]

    @classmethod
    def for_budget(cls, n_envs: int, steps_between_evaluations: int) -> SearchSpace:
        """The space with the ``n_steps`` choices whose rollout fits between two evaluations (the smallest if none)."""
        params = []
        for param in SEARCH_SPACE:
            if param.name == "n_steps":
                fits = tuple(c for c in param.choices if c * n_envs <= steps_between_evaluations)
                param = Param(param.name, param.kind, choices=fits or param.choices[:1], note=param.note)
            params.append(param)
        return cls(tuple(params))

    def __call__(self, trial: Any) -> dict[str, Any]:
        """Sample every parameter on an Optuna trial (or Ray's wrapper of one)."""
        values: dict[str, Any] = {}
        for p in self.params:
            if p.kind == "choice":
                values[p.name] = trial.suggest_categorical(p.name, list(p.choices))
            else:
                values[p.name] = trial.suggest_float(p.name, p.low, p.high, log=p.kind == "log")
        return values

    def start_point(self, base: dict[str, Any]) -> dict[str, Any]:
        """The base entry's values of the searched parameters, where they lie in the space (trial 0)."""
        values = dict(base.get("algo_kwargs", {}))
        widths = _net_widths(base.get("policy_kwargs", {}).get("net_arch"))
        if widths and len(set(widths)) == 1:
            values["net_width"] = widths[0]
        return {p.name: values[p.name] for p in self.params if p.name in values and p.contains(values[p.name])}


def _net_widths(net_arch: Any) -> list[int]:
    """Every hidden-layer width of an SB3 ``net_arch`` (a list, or a dict of ``pi``/``vf`` lists)."""
    if isinstance(net_arch, list):
        return [int(w) for w in net_arch]
    if isinstance(net_arch, dict):
        return [int(w) for layers in net_arch.values() for w in layers]
    return []


def _with_width(net_arch: Any, width: int) -> Any:
    """``net_arch`` with every hidden layer ``width`` wide (depth kept; two layers when there is none)."""
    if isinstance(net_arch, dict):
        return {key: [width] * len(layers) for key, layers in net_arch.items()}
    depth = len(net_arch) if isinstance(net_arch, list) and net_arch else 2
    return [width] * depth


# --------------------------------------------------------------------------------------------------------------------
# settings and one trial


class TuneSettings(StrictModel):
    """What ``tune`` searches with (validated; errors name the field, the value and the allowed range)."""

    algo: str = Field(default="ppo", description="RL algorithm: ppo.")
    env_id: str = Field(description="Environment ID (FinUUV-...).")
    trials: int = Field(default=20, ge=1, le=10_000, description="Trials, in [1, 10 000].")
    steps_per_trial: int = Field(default=50_000, ge=64, le=100_000_000, description="Training steps per trial.")
    evaluations: int = Field(default=5, ge=1, le=100, description="Evaluations per trial (pruning points), [1, 100].")
    eval_episodes: int = Field(default=5, ge=1, le=1000, description="Episodes per evaluation, in [1, 1000].")
    seed: int = Field(default=0, ge=0, lt=1_000_000, description="Training and sampler seed, in [0, 1 000 000).")
    backend: str = Field(default="optuna", description="optuna (local) or ray (Ray Tune + OptunaSearch + ASHA).")
    address: str | None = Field(default=None, description="Ray cluster to join (backend ray only).")
    cpus_per_trial: float = Field(default=1.0, gt=0, le=256, description="CPUs a Ray trial reserves, in (0, 256].")
    conf_file: str | None = Field(default=None, description="Start from this file's entry (default configs/ppo.yml).")

    @model_validator(mode="after")
    def _consistent(self) -> TuneSettings:
        if self.algo not in ALGOS:
            raise ValueError(f"algo = {self.algo!r}: the search space is PPO's; use one of {list(ALGOS)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend = {self.backend!r}: use one of {list(BACKENDS)}")
        if self.address is not None and self.backend != "ray":
            raise ValueError(f"address = {self.address!r}: only used with backend 'ray'")
        if self.steps_per_trial < self.evaluations:
            raise ValueError(f"steps_per_trial = {self.steps_per_trial}: must be ≥ evaluations = {self.evaluations}")
        return self


@dataclass(frozen=True)
class TrialSetup:
    """Everything a trial needs besides its sampled values (picklable: it travels to Ray workers)."""

    env_id: str
    base: dict[str, Any]  # the starting entry, as Hyperparams.model_dump()
    steps_per_trial: int
    evaluations: int
    eval_episodes: int
    seed: int

    def hyperparams(self, values: dict[str, Any]) -> dict[str, Any]:
        """The base entry with the trial's ``values`` (a ``Hyperparams.model_dump()``-shaped mapping)."""
        params = {**self.base, "algo_kwargs": dict(self.base["algo_kwargs"])}
        values = dict(values)
        width = values.pop("net_width", None)
        if width is not None:
            kwargs = dict(params["policy_kwargs"])
            kwargs["net_arch"] = _with_width(kwargs.get("net_arch"), int(width))
            params["policy_kwargs"] = kwargs
        params["algo_kwargs"].update(values)
        algo = params["algo_kwargs"]
        if "batch_size" in algo and "n_steps" in algo:  # a minibatch cannot exceed the rollout
            algo["batch_size"] = min(int(algo["batch_size"]), int(algo["n_steps"]) * int(params["n_envs"]))
        return params


@dataclass(frozen=True)
class Evaluation:
    """One intermediate evaluation of a trial."""

    step: int  # 1, 2, ... evaluations
    timesteps: int
    mean_reward: float
    std_reward: float


def run_trial(setup: TrialSetup, values: dict[str, Any]) -> Generator[Evaluation, None, None]:
    """Train PPO with ``values`` and yield each intermediate evaluation (stop iterating to stop the trial).

    The environments are built the way ``fin-env train`` builds them (``make_vec_env``, the entry's wrapper and
    ``env_kwargs``, ``VecNormalize`` when ``normalize``); torch runs on one thread.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecNormalize, sync_envs_normalization

    import fin_env  # noqa: F401  (registers the IDs in a fresh worker)
    from agents.train import TRAIN_SEED_LIMIT, _configured_callbacks, resolve_schedules, resolve_wrapper

    params = setup.hyperparams(values)
    wrapper, wrapper_kwargs = resolve_wrapper(params["env_wrapper"])
    vec_wrapper, vec_wrapper_kwargs = resolve_wrapper(params.get("vec_env_wrapper"))
    callbacks = _configured_callbacks(params.get("callback"))
    vec_kwargs: dict[str, Any] = {
        "env_kwargs": params["env_kwargs"],
        "wrapper_class": wrapper,
        "wrapper_kwargs": wrapper_kwargs,
    }
    eval_seed = setup.seed + TRAIN_SEED_LIMIT // 2
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    env: Any = make_vec_env(setup.env_id, n_envs=params["n_envs"], seed=setup.seed, **vec_kwargs)
    eval_env: Any = make_vec_env(setup.env_id, n_envs=1, seed=eval_seed, **vec_kwargs)
    if vec_wrapper is not None:  # inside VecNormalize, as in fin-env train
        env, eval_env = vec_wrapper(env, **vec_wrapper_kwargs), vec_wrapper(eval_env, **vec_wrapper_kwargs)
    try:
        normalize = params["normalize"]
        if normalize:
            norm_kwargs = normalize if isinstance(normalize, dict) else {}
            env = VecNormalize(env, **norm_kwargs)
            eval_env = VecNormalize(eval_env, training=False, norm_reward=False, **norm_kwargs)
        model = PPO(
            params["policy"],
            env,
            seed=setup.seed,
            verbose=0,
            device="cpu",
            policy_kwargs=params["policy_kwargs"],
            **resolve_schedules(params["algo_kwargs"]),
        )
        model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-<date> folder in /tmp per learn() call
        for step in range(1, setup.evaluations + 1):
            target = step * setup.steps_per_trial // setup.evaluations
            if target > model.num_timesteps:
                model.learn(
                    total_timesteps=target - model.num_timesteps,
                    reset_num_timesteps=False,
                    callback=CallbackList(callbacks) if callbacks else None,
                )
            if normalize:
                sync_envs_normalization(env, eval_env)
            eval_env.seed(eval_seed)  # the same episodes at every evaluation and in every trial
            scores: Any = evaluate_policy(model, eval_env, n_eval_episodes=setup.eval_episodes, deterministic=True)
            mean, std = scores
            yield Evaluation(step, int(model.num_timesteps), float(mean), float(std))
    finally:
        env.close()
        eval_env.close()
        torch.set_num_threads(threads)


# --------------------------------------------------------------------------------------------------------------------
# backends


@dataclass
class _TrialRecord:
    number: int
    state: str  # complete, pruned (stopped early) or failed
    values: dict[str, Any]
    evaluations: int
    timesteps: int
    mean_reward: float


def _require_optuna(what: str) -> Any:
    try:
        import optuna
    except ImportError:
        raise ConfigError(f"{what} needs Optuna, an optional extra: {OPTUNA_EXTRA}") from None
    return optuna


def _search_optuna(settings: TuneSettings, setup: TrialSetup, space: SearchSpace) -> list[_TrialRecord]:
    optuna = _require_optuna("fin-env tune --backend optuna")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    progress: dict[int, Evaluation] = {}

    def objective(trial: Any) -> float:
        last: Evaluation | None = None
        with contextlib.closing(run_trial(setup, space(trial))) as evaluations:
            for evaluation in evaluations:
                last = progress[trial.number] = evaluation
                trial.report(evaluation.mean_reward, evaluation.step)
                if evaluation.step < setup.evaluations and trial.should_prune():  # the last one saves nothing
                    raise optuna.TrialPruned()
        assert last is not None
        return last.mean_reward

    study = optuna.create_study(
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=settings.seed),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=max(1, min(5, settings.trials // 2)), n_warmup_steps=0),
    )
    start = space.start_point(setup.base)
    if start:
        study.enqueue_trial(start)
    study.optimize(objective, n_trials=settings.trials, catch=())
    states = {"COMPLETE": "complete", "PRUNED": "pruned", "FAIL": "failed"}
    records = []
    for t in study.trials:
        last = progress.get(t.number)
        records.append(
            _TrialRecord(
                t.number,
                states.get(t.state.name, t.state.name.lower()),
                dict(t.params),
                last.step if last else 0,
                last.timesteps if last else 0,
                last.mean_reward if last else math.nan,
            )
        )
    return records


def _ray_trainable(config: dict[str, Any], setup: TrialSetup) -> None:
    """A Ray Tune function trainable: one trial, one ``tune.report`` per evaluation."""
    from ray import tune

    for evaluation in run_trial(setup, config):
        tune.report({METRIC: evaluation.mean_reward, "timesteps": evaluation.timesteps, "evaluation": evaluation.step})


def _search_ray(settings: TuneSettings, setup: TrialSetup, space: SearchSpace, out: Path) -> list[_TrialRecord]:
    from agents.ray_backend import ray_session, require_ray

    require_ray("fin-env tune --backend ray")
    _require_optuna("fin-env tune --backend ray")
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    start = space.start_point(setup.base)
    searcher = OptunaSearch(
        space=space, metric=METRIC, mode="max", points_to_evaluate=[start] if start else None, seed=settings.seed
    )
    scheduler = ASHAScheduler(
        time_attr="training_iteration", max_t=settings.evaluations, grace_period=1, reduction_factor=2
    )
    with ray_session(settings.address) as _, contextlib.redirect_stdout(sys.stderr):  # Tune's tables: not on stdout
        tuner = tune.Tuner(
            tune.with_resources(tune.with_parameters(_ray_trainable, setup=setup), {"cpu": settings.cpus_per_trial}),
            tune_config=tune.TuneConfig(
                metric=METRIC, mode="max", search_alg=searcher, scheduler=scheduler, num_samples=settings.trials
            ),
            run_config=tune.RunConfig(
                name=f"{settings.algo}_{settings.env_id}",
                storage_path=str((out / "ray_results").resolve()),
                verbose=0,
            ),
        )
        grid = tuner.fit()
    records = []
    for number in range(len(grid)):
        result = grid[number]
        metrics = result.metrics or {}
        done = int(metrics.get("evaluation", 0))
        state = "failed" if result.error else ("complete" if done >= settings.evaluations else "pruned")
        config = result.config or {}
        values = {p.name: config[p.name] for p in space.params if p.name in config}
        records.append(
            _TrialRecord(
                number,
                state,
                values,
                done,
                int(metrics.get("timesteps", 0)),
                float(metrics.get(METRIC, math.nan)),
            )
        )
    return records


# --------------------------------------------------------------------------------------------------------------------
# the search


def _builtin(value: Any) -> Any:
    """Plain YAML types for numpy scalars and tuples, at any depth."""
    if hasattr(value, "item") and not isinstance(value, list | dict | str):
        return value.item()
    if isinstance(value, dict):
        return {k: _builtin(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_builtin(v) for v in value]
    return value


def zoo_entry(params: dict[str, Any]) -> dict[str, Any]:
    """A ``Hyperparams.model_dump()``-shaped mapping as an rl-zoo3 entry (algorithm kwargs at the top level)."""
    optional = ("env_wrapper", "vec_env_wrapper", "callback")
    entry = {k: v for k, v in params.items() if k != "algo_kwargs" and not (k in optional and v is None)}
    entry.update(params["algo_kwargs"])
    return _builtin(entry)


def _trials_csv(records: list[_TrialRecord], space: SearchSpace) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    names = [p.name for p in space.params]
    writer.writerow(["trial", "state", "evaluations", "timesteps", METRIC, *names])
    for r in records:
        writer.writerow(
            [
                r.number,
                r.state,
                r.evaluations,
                r.timesteps,
                f"{r.mean_reward:.6g}",
                *(r.values.get(n, "") for n in names),
            ]
        )
    return buffer.getvalue()


def tune(settings: TuneSettings, out: str | Path) -> dict[str, Any]:
    """Search, then write ``best_<algo>.yml`` and ``trials.csv`` into ``out``; see the module docstring.

    Returns:
        ``env, backend, trials, complete, pruned, failed, best_trial, best_mean_reward, best_values, steps_per_trial,
        evaluations, wall_time_s`` and the paths ``config`` (the YAML) and ``trials_csv``.

    Raises:
        ConfigError: an unknown environment, a bad starting entry, the extra not installed, or no trial that ran
            to the end.
    """
    import gymnasium as gym

    import fin_env  # noqa: F401  (registers the IDs)
    from agents.train import load_hyperparams
    from fin_env.trajectory import atomic_write_text

    if settings.env_id not in gym.registry:
        known = [k for k in gym.registry if k.startswith("FinUUV")]
        raise ConfigError(f"--env {settings.env_id!r}: unknown environment; use one of {known}")
    base = load_hyperparams(settings.algo, settings.env_id, settings.conf_file).model_dump()
    setup = TrialSetup(
        settings.env_id, base, settings.steps_per_trial, settings.evaluations, settings.eval_episodes, settings.seed
    )
    space = SearchSpace.for_budget(int(base["n_envs"]), settings.steps_per_trial // settings.evaluations)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    if settings.backend == "ray":
        records = _search_ray(settings, setup, space, out)
    else:
        records = _search_optuna(settings, setup, space)
    wall = time.perf_counter() - start
    atomic_write_text(out / "trials.csv", _trials_csv(records, space))
    finished = [r for r in records if r.state == "complete" and math.isfinite(r.mean_reward)]
    if not finished:
        raise ConfigError(f"no trial of {len(records)} ran to the end; see {out / 'trials.csv'}")
    best = max(finished, key=lambda r: r.mean_reward)
    entry = zoo_entry(setup.hyperparams(best.values))
    header = (
        f"# fin-env tune ({settings.backend}): the best of {len(records)} trials for {settings.env_id}, trial "
        f"{best.number}: mean reward {best.mean_reward:.4g} over {settings.eval_episodes} episodes after "
        f"{best.timesteps} steps.\n# Train with: fin-env train --algo {settings.algo} --env {settings.env_id} "
        f"-conf {out / f'best_{settings.algo}.yml'}\n"
    )
    path = out / f"best_{settings.algo}.yml"
    atomic_write_text(path, header + yaml.safe_dump({settings.env_id: entry}, sort_keys=False))
    load_hyperparams(settings.algo, settings.env_id, path)  # what fin-env train will read: fail here, not there
    count = {s: sum(r.state == s for r in records) for s in ("complete", "pruned", "failed")}
    return {
        "env": settings.env_id,
        "backend": settings.backend,
        "trials": len(records),
        **count,
        "best_trial": best.number,
        "best_mean_reward": best.mean_reward,
        "best_values": _builtin(best.values),
        "steps_per_trial": settings.steps_per_trial,
        "evaluations": settings.evaluations,
        "wall_time_s": round(wall, 2),
        "config": str(path),
        "trials_csv": str(out / "trials.csv"),
    }


def load_tune_settings(**values: Any) -> TuneSettings:
    """``TuneSettings`` from keyword values (``None`` values take the defaults).

    Raises:
        ConfigError: naming the field, the value and the allowed range.
    """
    try:
        return TuneSettings.model_validate({k: v for k, v in values.items() if v is not None})
    except ValidationError as exc:
        raise ConfigError(format_validation_error("tune settings", exc)) from None
