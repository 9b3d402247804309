"""The robustness benchmark: grid end to end, CSV schema, determinism, common random numbers, seeds, errors."""

from __future__ import annotations

import csv
import io
import json
import pickle
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from agents.robustness import (
    CSV_COLUMNS,
    DEFAULT_CONFIG,
    TRAINING_SEED_LIMIT,
    BootstrapConfig,
    RobustnessConfig,
    _Actor,
    build_cells,
    check_policies,
    evaluation_seeds,
    load_robustness_config,
    resolve_policy_name,
    rows_to_csv,
    run_grid,
    run_robustness,
    traces_to_csv,
)
from agents.robustness_cells import CellResult, _CellJob, _run_cell
from agents.robustness_report import bootstrap_ci
from fin_env.cli import main
from fin_env.config import ConfigError

STRAIGHT = "FinUUV-Straight-v0"
SMALL = {
    "policies": ["membership", "random"],
    "tasks": [STRAIGHT],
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


def _read_csv(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(path.read_text())))


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, Any]]:
    """2 severities × 1 task × 3 episodes × (membership, random), through the CLI with --jobs 1."""
    root = tmp_path_factory.mktemp("robustness")
    config = root / "small.yaml"
    config.write_text(yaml.safe_dump(SMALL))
    out = root / "out"
    import contextlib

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        rc = main(["robustness", "--config", str(config), "--out", str(out), "--jobs", "1", "--json"])
    assert rc == 0
    return config, out, json.loads(buffer.getvalue())


def test_small_grid_end_to_end_writes_csv_report_and_plots(small_run: tuple[Path, Path, dict[str, Any]]) -> None:
    _, out, result = small_run
    assert result["rows"] == 12 and result["cells"] == 2 and result["episodes_per_cell"] == 3
    for name in ("episodes.csv", "summary.csv", "trajectories.csv", "report.md", "config.yaml"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["severity_left_fin_efficiency.png", "trajectories_straight.png"]
    for png in out.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert not list(out.glob(".*tmp*")), "a temporary file was left behind"
    report = (out / "report.md").read_text()
    assert "## Summary: mean [95% CI]" in report and "## Paired differences against `membership`" in report
    assert "![severity_left_fin_efficiency](severity_left_fin_efficiency.png)" in report
    # one summary row per policy × cell, with mean inside its interval
    summary = _read_csv(out / "summary.csv")
    assert len(summary) == 4
    for row in summary:
        for metric in ("heading_rms_deg", "speed_error_rms_mps", "success", "return"):
            low, mean, high = (float(row[f"{metric}_{k}"]) for k in ("ci_low", "mean", "ci_high"))
            assert low <= mean <= high
    # the summary table lines in the report: header + rule + 4 rows
    assert sum(line.startswith("| `") for line in report.splitlines()) >= 4


def test_csv_schema_one_row_per_episode(small_run: tuple[Path, Path, dict[str, Any]]) -> None:
    _, out, _ = small_run
    text = (out / "episodes.csv").read_text()
    header = text.splitlines()[0].split(",")
    assert tuple(header) == CSV_COLUMNS
    for column in ("policy", "task", "degradation", "severity", "seed", "return", "success", "heading_rms_deg"):
        assert column in header
    for column in ("speed_error_rms_mps", "max_attitude_deg", "energy"):
        assert column in header
    rows = _read_csv(out / "episodes.csv")
    assert len(rows) == 2 * 2 * 3  # policies × cells × episodes
    keys = {(r["policy"], r["task"], r["degradation"], r["severity"], r["seed"]) for r in rows}
    assert len(keys) == len(rows)
    for r in rows:
        assert r["success"] in ("0", "1") and r["failed"] in ("0", "1")
        assert int(r["steps"]) == 75 and r["termination"] == "time_limit"  # Straight: TimeLimit at 75 cycles
        assert float(r["heading_rms_deg"]) >= 0 and float(r["max_attitude_deg"]) >= 0 and float(r["energy"]) > 0
        assert np.isclose(float(r["energy_per_cycle"]) * int(r["steps"]), float(r["energy"]))


def test_common_random_numbers_and_disjoint_seeds(small_run: tuple[Path, Path, dict[str, Any]]) -> None:
    config, out, _ = small_run
    cfg = load_robustness_config(config)
    expected = evaluation_seeds(cfg)
    rows = _read_csv(out / "episodes.csv")
    per_cell: dict[tuple[str, str, str], dict[str, list[int]]] = {}
    for r in rows:
        per_cell.setdefault((r["task"], r["degradation"], r["severity"]), {}).setdefault(r["policy"], []).append(
            int(r["seed"])
        )
    assert len(per_cell) == 2
    for seeds in per_cell.values():
        assert set(seeds) == {"membership", "random"}
        assert seeds["membership"] == seeds["random"] == expected  # same seeds for every policy in a cell
    # the random policy draws from the episode seed: identical action sequences in every cell
    energy = {(r["severity"], r["seed"]): r["energy"] for r in rows if r["policy"] == "random"}
    assert all(energy[("1", str(s))] == energy[("0.2", str(s))] for s in expected)
    assert min(expected) >= TRAINING_SEED_LIMIT == 1_000_000


def test_evaluation_seeds_are_disjoint_from_training_seeds() -> None:
    cfg = load_robustness_config(None)
    seeds = evaluation_seeds(cfg)
    assert seeds == list(range(10_000_000, 10_000_020))
    assert min(seeds) >= TRAINING_SEED_LIMIT
    with pytest.raises(ConfigError, match=r"seed_base.*1000000"):
        load_robustness_config(DEFAULT_CONFIG, seed_base=999_999)
    try:
        from agents.train import TRAIN_SEED_LIMIT
    except ImportError:  # pragma: no cover - the training module is optional here
        return
    assert TRAIN_SEED_LIMIT <= TRAINING_SEED_LIMIT


def test_shipped_grid_covers_every_task_and_every_degradation_kind() -> None:
    from typing import get_args

    from fin_env import ENV_IDS
    from fin_env.degradation import DegradationItem

    shipped = load_robustness_config(None)
    assert shipped == load_robustness_config(DEFAULT_CONFIG)
    assert shipped.episodes >= 20 and set(shipped.tasks) == set(ENV_IDS)
    assert shipped.policies[:2] == ["membership", "ppo-{task}"]
    every_kind = {item.model_fields["kind"].default for item in get_args(get_args(DegradationItem)[0])}
    assert len(every_kind) == 9
    cells = build_cells(shipped)
    for task in shipped.tasks:
        here = [c for c in cells if c.task == task]
        nominal = here[0]
        assert nominal.parameter == "efficiency" and nominal.severity == 1.0, task
        per_kind: dict[str, int] = {}
        for cell in here[1:]:
            per_kind[cell.items[0]["kind"]] = per_kind.get(cell.items[0]["kind"], 0) + 1
        # two or more severities besides nominal of every kind; a dead fin only where the vehicle has four fins
        expected = every_kind if task == "FinUUV-Hover-v0" else every_kind - {"dead_fin"}
        assert set(per_kind) == expected, task
        assert min(per_kind.values()) >= 2, (task, per_kind)
    assert cells[0].items == ({"kind": "fin_efficiency", "fin": "left", "efficiency": 1.0},)
    # `--tasks` runs the grid on a subset: the sweeps of those tasks only
    hover = build_cells(load_robustness_config(None, tasks=["FinUUV-Hover-v0"]))
    in_full = [(c.degradation, c.severity, c.items) for c in cells if c.task == "FinUUV-Hover-v0"]
    assert {c.task for c in hover} == {"FinUUV-Hover-v0"} and [
        (c.degradation, c.severity, c.items) for c in hover
    ] == in_full


def test_sweeps_limited_to_tasks_and_named_severities(tmp_path: Path) -> None:
    grid = {
        "policies": ["membership"],
        "tasks": [STRAIGHT, "FinUUV-Hover-v0"],
        "episodes": 1,
        "degradations": [
            {
                "name": "a",
                "item": {"kind": "drag_scale"},
                "parameter": "scale",
                "severities": [1.0],
                "tasks": [STRAIGHT],
            },
            {
                "name": "dead",
                "item": {"kind": "dead_fin"},
                "parameter": "fin",
                "severities": ["front_left", "rear_right"],
                "tasks": ["FinUUV-Hover-v0"],
            },
        ],
    }
    cells = build_cells(RobustnessConfig.model_validate(grid))
    assert [(c.task, c.severity) for c in cells] == [
        (STRAIGHT, 1.0),
        ("FinUUV-Hover-v0", "front_left"),
        ("FinUUV-Hover-v0", "rear_right"),
    ]
    bad = {**grid, "degradations": [{**grid["degradations"][1], "tasks": None}]}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(ConfigError, match=r"dead\), fin = front_left on FinUUV-Straight-v0: .*unknown fin"):
        load_robustness_config(path)
    with pytest.raises(ValueError, match=r"names are only allowed for parameter .fin."):
        RobustnessConfig.model_validate({**grid, "degradations": [{**grid["degradations"][0], "severities": ["x"]}]})
    missing = {**grid, "degradations": grid["degradations"][:1]}
    with pytest.raises(ValueError, match="every task needs at least one sweep"):
        RobustnessConfig.model_validate(missing)


def test_same_seeds_give_byte_identical_csv_and_jobs_2_matches_jobs_1(
    small_run: tuple[Path, Path, dict[str, Any]], tmp_path: Path
) -> None:
    config, out, _ = small_run
    cfg = load_robustness_config(config)
    again = run_grid(cfg, jobs=1)
    assert rows_to_csv(again.rows) == (out / "episodes.csv").read_text()
    parallel = run_robustness(cfg, tmp_path / "jobs2", jobs=2)
    assert Path(parallel["csv"]).read_bytes() == (out / "episodes.csv").read_bytes()
    assert Path(parallel["trajectories_csv"]).read_bytes() == (out / "trajectories.csv").read_bytes()
    assert Path(parallel["summary_csv"]).read_bytes() == (out / "summary.csv").read_bytes()


def test_a_stopped_run_resumes_from_its_checkpoints_with_the_same_result(
    small_run: tuple[Path, Path, dict[str, Any]], tmp_path: Path
) -> None:
    """A run stopped after its first cell leaves that cell on disk; the resumed run flies only the other one and
    writes the same CSV as the uninterrupted run. Another grid (one more episode) reuses nothing."""
    config, out, _ = small_run
    cfg = load_robustness_config(config)
    flown: list[Any] = []

    def stops_after_one(job_list: Sequence[_CellJob]) -> Iterator[CellResult]:
        for job in job_list:
            flown.append(job.cell.severity)
            yield _run_cell(job)
            raise KeyboardInterrupt  # stopped (Ctrl-C, a time limit) after its first cell

    def counting(job_list: Sequence[_CellJob]) -> Iterator[CellResult]:
        for job in job_list:
            flown.append(job.cell.severity)
            yield _run_cell(job)

    folder = tmp_path / "cells"
    with pytest.raises(KeyboardInterrupt):
        run_grid(cfg, backend=stops_after_one, checkpoint_dir=folder)
    assert len(list(folder.glob("*.pkl"))) == 1
    resumed = run_grid(cfg, backend=counting, checkpoint_dir=folder, resume=True)
    assert flown == [1.0, 0.2] and resumed.resumed_cells == 1
    assert rows_to_csv(resumed.rows) == (out / "episodes.csv").read_text()
    assert traces_to_csv(resumed) == (out / "trajectories.csv").read_text()
    assert len(list(folder.glob("*.pkl"))) == 2
    flown.clear()
    longer = load_robustness_config(config, episodes=4)
    assert run_grid(longer, backend=counting, checkpoint_dir=folder, resume=True).resumed_cells == 0
    assert flown == [1.0, 0.2]
    with pytest.raises(ConfigError, match="resume: needs a checkpoint folder"):
        run_grid(cfg, resume=True)


def test_cells_of_a_smaller_grid_resume_into_their_place_in_the_whole_grid(
    small_run: tuple[Path, Path, dict[str, Any]], tmp_path: Path
) -> None:
    """A run over the severe cell only (its first cell there) resumed into the whole grid: same rows, same order."""
    config, out, _ = small_run
    cfg = load_robustness_config(config)
    severe = RobustnessConfig.model_validate(
        {**SMALL, "degradations": [{**SMALL["degradations"][0], "severities": [0.2]}]}
    )
    folder = tmp_path / "cells"
    run_grid(severe, checkpoint_dir=folder)
    whole = run_grid(cfg, checkpoint_dir=folder, resume=True)
    assert whole.resumed_cells == 1
    assert rows_to_csv(whole.rows) == (out / "episodes.csv").read_text()
    assert traces_to_csv(whole) == (out / "trajectories.csv").read_text()


def test_cli_resume_of_a_finished_run_flies_nothing_and_writes_the_same_csv(
    small_run: tuple[Path, Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config, out, first = small_run
    assert first["resumed_cells"] == 0 and len(list((out / "cells").glob("*.pkl"))) == 2
    copy = tmp_path / "again"
    copy.mkdir()
    (copy / "cells").mkdir()
    for path in (out / "cells").glob("*.pkl"):
        (copy / "cells" / path.name).write_bytes(path.read_bytes())
    assert main(["robustness", "--config", str(config), "--out", str(copy), "--resume", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["resumed_cells"] == 2
    assert (copy / "episodes.csv").read_bytes() == (out / "episodes.csv").read_bytes()


def test_membership_heading_rms_grows_as_left_fin_efficiency_drops() -> None:
    cfg = load_robustness_config(
        None,
        policies=["membership"],
        tasks=[STRAIGHT],
        episodes=3,
        degradations=[
            {
                "name": "left_fin_efficiency",
                "item": {"kind": "fin_efficiency", "fin": "left"},
                "parameter": "efficiency",
                "severities": [1.0, 0.6, 0.2],
            }
        ],
    )
    rows = run_grid(cfg).rows
    heading = {s: np.array([r["heading_rms_deg"] for r in rows if r["severity"] == s]) for s in (1.0, 0.6, 0.2)}
    speed = {s: np.mean([r["speed_error_rms_mps"] for r in rows if r["severity"] == s]) for s in (1.0, 0.6, 0.2)}
    means = [heading[s].mean() for s in (1.0, 0.6, 0.2)]
    # measured (seeds 10 000 000-2): 1.36, 1.63, 3.81 deg; speed error 0.030, 0.039, 0.090 m/s
    assert means[0] < means[1] < means[2], means
    assert 1.0 < means[0] < 2.0 and means[2] > 2.0 * means[0], means
    assert np.all(heading[0.2] > heading[1.0])  # paired: worse on every seed
    assert speed[1.0] < speed[0.6] < speed[0.2]
    assert all(r["failed"] == 0 for r in rows)


def test_bootstrap_interval_brackets_the_mean_and_is_degenerate_for_constant_data() -> None:
    cfg = BootstrapConfig()
    mean, low, high = bootstrap_ci(np.random.default_rng(1).normal(5.0, 1.0, 40), cfg)
    assert low < mean < high and 4.3 < low and high < 5.9
    assert bootstrap_ci([1.0, 1.0, 1.0], cfg) == (1.0, 1.0, 1.0)
    assert bootstrap_ci([2.0], cfg) == (2.0, 2.0, 2.0)


def test_policy_names_expand_per_task() -> None:
    assert resolve_policy_name("ppo-{task}", STRAIGHT) == "ppo-straight"
    assert resolve_policy_name("sac-{task}", "FinUUV-Turn-v0") == "sac-turn"
    assert resolve_policy_name("membership", STRAIGHT) == "membership"


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"episods": 3}, r"episods: unknown field"),
        ({"episodes": 0}, r"episodes: .*greater than or equal to 1"),
        ({"tasks": ["FinUUV-Nope-v0"]}, r"unknown environment 'FinUUV-Nope-v0'"),
        (
            {
                "degradations": [
                    {"name": "x", "item": {"kind": "fin_efficiency", "fin": "left"}, "parameter": "efficiency"}
                ]
            },
            r"degradations\.0\.severities: required field is missing",
        ),
        (
            {
                "degradations": [
                    {
                        "name": "x",
                        "item": {"kind": "fin_efficiency", "fin": "left"},
                        "parameter": "efficiency",
                        "severities": [1.5],
                    }
                ]
            },
            r"degradations\.0 \(x\), efficiency = 1\.5 .*must lie in \[0\.0, 1\.0\]",
        ),
        (
            {
                "degradations": [
                    {
                        "name": "x",
                        "item": {"kind": "fin_efficiency", "fin": "top"},
                        "parameter": "efficiency",
                        "severities": [1],
                    }
                ]
            },
            r"unknown fin 'top'",
        ),
    ],
)
def test_bad_config_is_one_clear_config_error(tmp_path: Path, change: dict[str, Any], pattern: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({**SMALL, **change}))
    with pytest.raises(ConfigError, match=pattern) as info:
        load_robustness_config(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_cli_errors_are_one_line_with_status_2(
    tmp_path: Path, small_run: tuple[Path, Path, dict[str, Any]], capsys: pytest.CaptureFixture[str]
) -> None:
    config, _, _ = small_run
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**SMALL, "colour": "red"}))
    assert main(["robustness", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "colour: unknown field" in err
    args = ["robustness", "--config", str(config), "--policies", "membership,ppo-nowhere", "--out", str(tmp_path)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown policy 'ppo-nowhere'" in err
    assert not (tmp_path / "episodes.csv").exists()  # checked before any episode ran
    assert main(["robustness", "--config", str(config), "--jobs", "0", "--out", str(tmp_path)]) == 2
    assert "--jobs 0: must be ≥ 1" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="unknown policy 'nope.zip'"):
        check_policies(["nope.zip"], [STRAIGHT])


def test_a_model_zip_with_vecnormalize_is_evaluated_on_normalised_observations(tmp_path: Path) -> None:
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    env_id = "FinUUV-Turn-v0"
    vec = VecNormalize(make_vec_env(env_id, n_envs=1, seed=0), norm_reward=False)
    model = PPO("MlpPolicy", vec, n_steps=32, batch_size=32, seed=0, device="cpu")
    model.save(tmp_path / "tiny.zip")
    with (tmp_path / "vecnormalize.pkl").open("wb") as handle:
        pickle.dump(vec, handle)
    vec.close()
    env = gym.make(env_id)
    actor = _Actor(str(tmp_path / "tiny.zip"), env)
    assert actor.normalizer is not None
    calls: list[tuple[int, ...]] = []
    original = actor.normalizer.normalize_obs

    def spy(obs: np.ndarray) -> np.ndarray:
        calls.append(obs.shape)
        return np.asarray(original(obs))

    actor.normalizer.normalize_obs = spy
    obs, _ = env.reset(seed=10_000_000)
    actor.start(10_000_000)
    action = actor.act(obs)
    assert calls == [(1, obs.shape[0])] and action.shape == env.action_space.shape
    env.close()
    cfg = load_robustness_config(
        None,
        policies=[str(tmp_path / "tiny.zip")],
        tasks=[env_id],
        episodes=2,
        degradations=[{"name": "drag", "item": {"kind": "drag_scale"}, "parameter": "scale", "severities": [1.85]}],
    )
    rows = run_grid(cfg).rows
    assert [r["seed"] for r in rows] == [10_000_000, 10_000_001] and rows[0]["policy"] == str(tmp_path / "tiny.zip")


def test_robustness_records_every_episode_and_each_replays(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from fin_env.envs.record import read_recording
    from fin_env.envs.replay import replay_recording

    grid = {**SMALL, "episodes": 2, "policies": ["membership", "random"]}
    config = tmp_path / "grid.yaml"
    config.write_text(yaml.safe_dump(grid))
    argv = ["robustness", "--config", str(config), "--out", str(tmp_path / "out"), "--record", str(tmp_path / "rec")]
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["recordings"] == str(tmp_path / "rec")
    files = sorted(p.relative_to(tmp_path / "rec").as_posix() for p in (tmp_path / "rec").rglob("*.npz"))
    assert files == [
        f"straight/left_fin_efficiency_{s}/{p}_seed{seed}-0000.npz"
        for s in ("0.2", "1")
        for p in ("membership", "random")
        for seed in (10_000_000, 10_000_001)
    ]
    rows = _read_csv(tmp_path / "out" / "episodes.csv")
    path = tmp_path / "rec" / "straight" / "left_fin_efficiency_0.2" / "random_seed10000001-0000.npz"
    recording = read_recording(path)
    (row,) = [r for r in rows if r["policy"] == "random" and r["severity"] == "0.2" and r["episode"] == "1"]
    assert recording.header["seed"] == 10_000_001 and recording.steps == int(row["steps"])
    assert float(np.sum(recording.arrays["rewards"])) == pytest.approx(float(row["return"]), rel=1e-9)
    assert replay_recording(path).difference is None


_POOL_SCRIPT = """
import os, time
from agents.robustness import map_local
from fin_env.cli import terminate_unwinds
with terminate_unwinds():
    for _ in map_local([120.0, 120.0, 120.0], 2, run=time.sleep):
        pass
"""


def _descendants(pid: int) -> set[int]:
    """Live (not zombie) processes below ``pid``, from /proc."""
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z":
            parents[int(stat.parent.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_sigterm_to_a_pool_run_terminates_its_workers_instead_of_leaving_them_running() -> None:
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-c", _POOL_SCRIPT])
    try:
        deadline = time.monotonic() + 60.0
        while len(_descendants(proc.pid)) < 3 and time.monotonic() < deadline:  # the forkserver and two workers
            time.sleep(0.2)
        workers = _descendants(proc.pid)
        assert len(workers) >= 3, "the pool did not start"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 128 + signal.SIGTERM
        deadline = time.monotonic() + 15.0
        alive = workers
        while alive and time.monotonic() < deadline:  # without the stop, orphaned workers sleep on for 120 s
            time.sleep(0.2)
            alive = {pid for pid in workers if _state(pid) != "Z"}
        assert not alive, f"workers still running their 120 s cells: {sorted(alive)}"
    finally:
        if proc.poll() is None:
            proc.kill()


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"
