"""Scale-out (issue 8): robustness on Ray (same CSV as local, survives a killed worker) and hyperparameter search.

The Ray and tune runs are marked slow (run them with ``pytest -m slow tests/agents/test_ray.py``); they skip when
Ray or Optuna (the ``fin-env[ray]`` extra) is not installed.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import signal
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from agents.robustness import (
    CellResult,
    _CellJob,
    _run_cell,
    build_cells,
    load_robustness_config,
    rows_to_csv,
    run_grid,
    run_robustness,
    split_cell_job,
    traces_to_csv,
)
from fin_env.cli import main
from fin_env.config import ConfigError

STRAIGHT, TURN = "FinUUV-Straight-v0", "FinUUV-Turn-v0"
# 2 severities × 2 tasks × 3 episodes (× 2 policies): 4 cells, 24 rows
GRID = {
    "policies": ["membership", "random"],
    "tasks": [STRAIGHT, TURN],
    "episodes": 3,
    "degradations": [
        {
            "name": "left_fin_efficiency",
            "item": {"kind": "fin_efficiency", "fin": "left"},
            "parameter": "efficiency",
            "severities": [1.0, 0.2],
        }
    ],
}
OUTPUTS = ("episodes.csv", "trajectories.csv", "summary.csv")


def _run_cli(argv: list[str]) -> tuple[int, dict[str, Any]]:
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        rc = main(argv)
    text = buffer.getvalue()
    return rc, (json.loads(text) if rc == 0 else {})


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("grid") / "grid.yaml"
    path.write_text(yaml.safe_dump(GRID))
    return path


@pytest.fixture(scope="module")
def local_run(grid_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference: the local backend, in-process."""
    out = tmp_path_factory.mktemp("local")
    run_robustness(load_robustness_config(grid_file), out, jobs=1)
    return out


@pytest.fixture
def ray_2cpu() -> Any:
    """A fresh local Ray instance with 2 CPUs, shut down after the test."""
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        ray.shutdown()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()


def _alive(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie awaiting its parent's wait() is not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.is_file() and stat.read_text().rsplit(")", 1)[-1].split()[0] == "Z")


def _keys(csv_text: str) -> list[tuple[str, ...]]:
    rows = list(csv.DictReader(io.StringIO(csv_text)))
    return [(r["policy"], r["task"], r["degradation"], r["severity"], r["episode"], r["seed"]) for r in rows]


# --------------------------------------------------------------------------------------------------------------------
# the seam and the errors (fast, no Ray needed)


def test_episode_batches_through_a_custom_backend_give_the_same_csv_and_traces(
    grid_file: Path, local_run: Path
) -> None:
    cfg = load_robustness_config(grid_file)
    jobs_seen: list[_CellJob] = []

    def batched(job_list: Any) -> Any:
        for job in job_list:
            for part in split_cell_job(job, 2):
                jobs_seen.append(part)
                yield _run_cell(part)

    grid = run_grid(cfg, backend=batched)
    assert [(j.first_episode, len(j.seeds)) for j in jobs_seen[:2]] == [(0, 2), (2, 1)] and len(jobs_seen) == 8
    assert rows_to_csv(grid.rows) == (local_run / "episodes.csv").read_text()
    assert traces_to_csv(grid) == (local_run / "trajectories.csv").read_text()
    with pytest.raises(ConfigError, match="episodes_per_task = 0: must be ≥ 1"):
        split_cell_job(jobs_seen[0], 0)


def test_without_ray_the_commands_fail_with_one_error_naming_the_extra(
    grid_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    monkeypatch.setitem(sys.modules, "optuna", None)
    argv = ["robustness", "--config", str(grid_file), "--backend", "ray", "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == 'fin-env robustness: error: --backend ray needs Ray, an optional extra: pip install "fin-env[ray]"'
    assert not (tmp_path / "r" / "episodes.csv").exists()
    for backend in ("ray", "optuna"):
        argv = ["tune", "--env", STRAIGHT, "--trials", "1", "--backend", backend, "--out", str(tmp_path / "t")]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "needs" in err and 'pip install "fin-env[ray]"' in err, err


def test_bad_backend_settings_name_the_field_value_and_range(
    grid_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from agents.tune import load_tune_settings

    argv = ["robustness", "--config", str(grid_file), "--address", "auto", "--out", str(tmp_path)]
    assert main(argv) == 2
    assert "--address 'auto': only used with --backend ray" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="--backend 'dask': use one of"):
        run_grid(load_robustness_config(grid_file), backend="dask")
    cases = [
        ({"trials": 0}, r"trials: Input should be greater than or equal to 1 \(got 0\)"),
        ({"seed": 1_000_000}, r"seed: Input should be less than 1000000"),
        ({"algo": "sac"}, r"algo = 'sac': the search space is PPO's; use one of \['ppo'\]"),
        ({"backend": "dask"}, r"backend = 'dask': use one of \['optuna', 'ray'\]"),
        ({"address": "auto"}, r"address = 'auto': only used with backend 'ray'"),
        ({"steps_per_trial": 100, "evaluations": 200}, r"evaluations: .*less than or equal to 100"),
    ]
    for change, pattern in cases:
        with pytest.raises(ConfigError, match=pattern):
            load_tune_settings(env_id=STRAIGHT, **change)


def test_search_space_starts_from_the_zoo_entry_and_fits_the_budget(tmp_path: Path) -> None:
    from agents.train import load_hyperparams
    from agents.tune import SEARCH_SPACE, SearchSpace, TrialSetup, zoo_entry

    names = [p.name for p in SEARCH_SPACE]
    for name in ("learning_rate", "n_steps", "batch_size", "gamma", "gae_lambda", "ent_coef", "net_width"):
        assert name in names
    conf = tmp_path / "ppo.yml"
    conf.write_text(
        "FinUUV-Climb-v0:\n  n_envs: 4\n  n_timesteps: 3.0e+5\n  normalize: true\n  n_steps: 512\n  batch_size: 256\n"
        "  n_epochs: 10\n  gamma: 0.98\n  gae_lambda: 0.95\n  learning_rate: 3.0e-4\n  clip_range: 0.2\n"
        "  ent_coef: 0.0\n  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}\n"
        "FinUUV-Straight-v0:\n  n_timesteps: 1.0e+6\n  learning_rate: lin_3e-4\n"
    )
    base = load_hyperparams("ppo", "FinUUV-Climb-v0", conf).model_dump()
    full = SearchSpace.for_budget(4, 10_000)
    assert full.start_point(base) == {
        "learning_rate": 3e-4,
        "n_steps": 512,
        "batch_size": 256,
        "gamma": 0.98,
        "gae_lambda": 0.95,
        "ent_coef": 0.0,
        "clip_range": 0.2,
        "net_width": 64,
    }
    scheduled = load_hyperparams("ppo", STRAIGHT, conf).model_dump()  # lin_3e-4: a schedule, not a point
    assert scheduled["algo_kwargs"]["learning_rate"] == "lin_3e-4"
    assert "learning_rate" not in full.start_point(scheduled)
    tiny = SearchSpace.for_budget(4, 1024)  # rollouts of 4 envs must fit 1024 steps between evaluations
    n_steps = next(p for p in tiny.params if p.name == "n_steps")
    assert n_steps.choices == (128, 256) and "n_steps" not in tiny.start_point(base)
    setup = TrialSetup(STRAIGHT, base, 2048, 2, 2, 0)
    params = setup.hyperparams({"n_steps": 16, "batch_size": 512, "net_width": 32, "learning_rate": 1e-4})
    assert params["algo_kwargs"]["batch_size"] == 64  # capped at n_steps × n_envs
    assert params["policy_kwargs"] == {"net_arch": [32, 32], "log_std_init": -1.0}
    entry = zoo_entry(params)
    assert entry["learning_rate"] == 1e-4 and entry["n_epochs"] == 10 and "algo_kwargs" not in entry
    assert entry["env_kwargs"] == base["env_kwargs"] and "env_wrapper" not in entry and "callback" not in entry


# --------------------------------------------------------------------------------------------------------------------
# Ray backend of the robustness benchmark


@pytest.mark.slow
def test_local_and_ray_backends_write_identical_csvs(grid_file: Path, local_run: Path, tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    assert not ray.is_initialized()
    # the --address-less path: fin-env starts a local Ray instance with --jobs 2 CPUs, and shuts it down after
    rc, result = _run_cli(
        [
            "robustness",
            "--config",
            str(grid_file),
            "--backend",
            "ray",
            "--jobs",
            "2",
            "--out",
            str(tmp_path / "ray"),
            "--json",
        ]
    )
    assert rc == 0 and result["backend"] == "ray" and result["rows"] == 24 and result["cells"] == 4
    assert not ray.is_initialized()
    for name in OUTPUTS:
        assert (tmp_path / "ray" / name).read_bytes() == (local_run / name).read_bytes(), name
    text = (tmp_path / "ray" / "episodes.csv").read_text()
    assert len(_keys(text)) == 24 == len(set(_keys(text)))


@pytest.mark.slow
def test_ray_tasks_of_episode_batches_give_the_same_csv(
    grid_file: Path, local_run: Path, tmp_path: Path, ray_2cpu: Any
) -> None:
    from agents.ray_backend import RayBackend

    backend = RayBackend(episodes_per_task=2)  # 8 tasks: episodes (0, 1) and (2,) of every cell
    assert (
        len(
            backend.tasks(
                [_CellJob(c, ("membership",), (1, 2, 3), 0) for c in build_cells(load_robustness_config(grid_file))]
            )
        )
        == 8
    )
    run_robustness(load_robustness_config(grid_file), tmp_path, backend=backend)
    assert ray_2cpu.is_initialized()  # an initialised Ray is used, and left running
    for name in OUTPUTS:
        assert (tmp_path / name).read_bytes() == (local_run / name).read_bytes(), name


@pytest.mark.slow
def test_a_killed_worker_is_retried_and_no_row_is_lost_or_duplicated(
    grid_file: Path, local_run: Path, tmp_path: Path, ray_2cpu: Any
) -> None:
    from agents.ray_backend import RayBackend

    marker = tmp_path / "killed"

    def die_once(job: _CellJob) -> CellResult:
        """The first task to start kills its own worker process (SIGKILL, as the OOM killer or a lost node would)."""
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return _run_cell(job)
        os.write(fd, f"{os.getpid()} {job.cell.task} {job.cell.severity}".encode())
        os.close(fd)
        os.kill(os.getpid(), signal.SIGKILL)
        raise AssertionError("unreachable")

    cfg = load_robustness_config(grid_file)
    grid = run_grid(cfg, backend=RayBackend(max_retries=2, cell_fn=die_once))
    pid, task, severity = marker.read_text().split()
    assert not _alive(int(pid))  # the worker really is gone
    text = rows_to_csv(grid.rows)
    assert text == (local_run / "episodes.csv").read_text()  # same rows, same values, same order
    keys = _keys(text)
    assert len(keys) == 24 == len(set(keys))
    assert sum(k[1] == task and float(k[3]) == float(severity) for k in keys) == 6  # the killed cell, once
    # without retries the same kill loses the cell, and the sweep says so instead of writing a short CSV
    marker.unlink()
    with pytest.raises(ray_2cpu.exceptions.RayError):
        run_grid(cfg, backend=RayBackend(max_retries=0, cell_fn=die_once))


# --------------------------------------------------------------------------------------------------------------------
# hyperparameter search


def _tune_and_train(backend: str, tmp_path: Path) -> dict[str, Any]:
    from agents.train import load_hyperparams

    out = tmp_path / "tune"
    argv = ["tune", "--algo", "ppo", "--env", STRAIGHT, "--trials", "4", "--backend", backend, "-n", "2048"]
    rc, result = _run_cli([*argv, "--evaluations", "2", "--eval-episodes", "2", "--out", str(out), "--json"])
    assert rc == 0
    assert result["trials"] == 4 and result["complete"] + result["pruned"] == 4 and result["failed"] == 0
    assert result["complete"] >= 1
    trials = list(csv.DictReader(io.StringIO((out / "trials.csv").read_text())))
    assert len(trials) == 4
    # trial 0 is configs/ppo.yml's entry where it lies in the space: its learning_rate is a schedule (lin_3e-4),
    # not a point of the float range, and its n_steps 256 × 8 envs does not fit 1024 steps between evaluations (only
    # 128 does), so those two are sampled
    first = trials[0]
    assert (float(first["gamma"]), float(first["gae_lambda"]), float(first["ent_coef"])) == (0.98, 0.95, 0.0)
    assert (int(first["n_steps"]), int(first["batch_size"]), int(first["net_width"])) == (128, 512, 128)
    assert 1e-5 <= float(first["learning_rate"]) <= 1e-3
    best = max((t for t in trials if t["state"] == "complete"), key=lambda t: float(t["mean_reward"]))
    assert int(best["trial"]) == result["best_trial"]
    # the YAML: rl-zoo3 format keyed by env ID, the zoo entry with the best values
    path = Path(result["config"])
    assert path == out / "best_ppo.yml"
    data = yaml.safe_load(path.read_text())
    assert list(data) == [STRAIGHT]
    params = load_hyperparams("ppo", STRAIGHT, path)
    assert params.algo_kwargs["learning_rate"] == pytest.approx(result["best_values"]["learning_rate"])
    assert params.algo_kwargs["n_steps"] == result["best_values"]["n_steps"]
    assert params.policy_kwargs["net_arch"] == [result["best_values"]["net_width"]] * 2
    assert params.normalize is True and params.env_kwargs["degradation"][0]["fin"] == "random"
    # ... and fin-env train accepts it
    logs = tmp_path / "logs"
    train = ["train", "--algo", "ppo", "--env", STRAIGHT, "-conf", str(path), "-n", "1024", "-f", str(logs)]
    rc, trained = _run_cli([*train, "--eval-freq", "1024", "--save-freq", "1024", "--json"])
    assert rc == 0 and trained["timesteps"] >= 1024 and Path(trained["model_path"]).is_file()
    used = yaml.safe_load((Path(trained["run_dir"]) / "config.yml").read_text())[STRAIGHT]
    assert used["algo_kwargs"]["gamma"] == pytest.approx(result["best_values"]["gamma"])
    return result


@pytest.mark.slow
def test_four_trial_optuna_search_writes_a_yaml_that_fin_env_train_accepts(tmp_path: Path) -> None:
    pytest.importorskip("optuna")
    _tune_and_train("optuna", tmp_path)


@pytest.mark.slow
def test_four_trial_ray_tune_search_writes_a_yaml_that_fin_env_train_accepts(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    pytest.importorskip("optuna")
    result = _tune_and_train("ray", tmp_path)
    assert result["backend"] == "ray" and not ray.is_initialized()  # the local instance it started is shut down
    assert list((tmp_path / "tune" / "ray_results").glob("ppo_FinUUV-Straight-v0/*"))  # Tune's own results
