"""``fin-env bench``: the JSON contract and that every figure is a measured positive rate (no timing thresholds)."""

from __future__ import annotations

import json

import pytest

from fin_env.bench import bench_envs


def test_bench_envs_reports_every_key_of_the_contract() -> None:
    result = bench_envs(
        vector_sizes=(1, 3), ppo_n_envs=2, repeats=1, ppo_steps=128, single_steps=60, vector_env_steps=60
    )
    for key in (
        "pendulum_steps_per_s",
        "single_steps_per_s",
        "ppo_pendulum_steps_per_s",
        "ppo_fin_steps_per_s",
        "sim_seconds_per_wall_second",
    ):
        assert result[key] > 0, key
    assert set(result["vector_steps_per_s"]) == {"1", "3"} and min(result["vector_steps_per_s"].values()) > 0
    assert result["sim_seconds_per_wall_second"] == pytest.approx(result["single_steps_per_s"] * result["cycle_s"])
    assert result["ppo_fin_over_pendulum"] == pytest.approx(
        result["ppo_fin_steps_per_s"] / result["ppo_pendulum_steps_per_s"]
    )
    (only,) = result["ppo_rounds"]  # one round: the paired ratio is that round's
    assert only["pendulum"] == result["ppo_pendulum_steps_per_s"] and only["fin"] == result["ppo_fin_steps_per_s"]
    assert result["ppo_fin_over_pendulum_paired"] == pytest.approx(only["fin"] / only["pendulum"])
    assert result["ppo_n_envs"] == 2
    rounds = result["vector_rounds"]  # Pendulum and the largest vector env alternated: 3 rounds at repeats = 1
    assert len(rounds) == 3 and min(min(r.values()) for r in rounds) > 0
    ratios = sorted(r["vector"] / r["pendulum"] for r in rounds)
    assert result["vector_over_pendulum_paired"] == {"3": pytest.approx(ratios[1])}


def _run(pendulum: float, single: float, v1024: float, ppo_ratio: float) -> dict:
    return {
        "env_id": "FinUUV-Straight-v0",
        "repeats": 3,
        "pendulum_steps_per_s": pendulum,
        "single_steps_per_s": single,
        "vector_steps_per_s": {"1": single * 2, "1024": v1024},
        "ppo_rounds": [{"pendulum": 1.0, "fin": ppo_ratio}],
        "ppo_fin_over_pendulum": ppo_ratio,
        "sim_seconds_per_wall_second": single * 0.4,
        "ppo_n_envs": 8,
    }


def test_median_of_runs_takes_medians_per_key_and_size_and_judges_the_targets_on_them() -> None:
    from fin_env.bench import median_of_runs

    runs = [_run(90e3, 9e3, 150e3, 0.95), _run(100e3, 12e3, 250e3, 0.80), _run(80e3, 11e3, 210e3, 0.85)]
    result = median_of_runs(runs)
    assert result["pendulum_steps_per_s"] == 90e3 and result["single_steps_per_s"] == 11e3
    assert result["vector_steps_per_s"] == {"1": 22e3, "1024": 210e3}
    assert result["ppo_fin_over_pendulum"] == 0.85  # the median of the runs' ratios
    assert result["env_id"] == "FinUUV-Straight-v0" and result["ppo_n_envs"] == 8 and "ppo_rounds" not in result
    assert result["n_runs"] == 3 and result["runs"] == runs
    targets = result["targets"]
    assert targets["single_steps_per_s"] == {"median": 11e3, "target": 10_000.0, "met": True}
    assert targets["sim_seconds_per_wall_second"]["met"] is True  # 4 400 ≥ 4 000
    assert targets["vector_steps_per_s.1024"] == {"median": 210e3, "target": 200_000.0, "met": True}
    assert targets["ppo_fin_over_pendulum"]["met"] is False
    with pytest.raises(ValueError, match="at least one run"):
        median_of_runs([])


def test_bench_cli_runs_each_run_in_its_own_process_and_forwards_the_options(monkeypatch, capsys) -> None:
    import json
    import subprocess
    from types import SimpleNamespace

    from fin_env.cli import main

    calls = []
    outputs = iter([_run(90e3, 9e3, 150e3, 0.95), _run(100e3, 12e3, 250e3, 0.80)])

    def fake_run(command, **kwargs):
        calls.append(command)
        return SimpleNamespace(returncode=0, stdout=json.dumps(next(outputs)), stderr="")

    monkeypatch.setattr(subprocess, "run", fake_run)
    assert main(["bench", "--json", "--runs", "2", "--ppo-n-envs", "16", "--repeats", "5"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert len(calls) == 2 and all(c[c.index("--ppo-n-envs") + 1] == "16" for c in calls)
    assert all(c[c.index("--repeats") + 1] == "5" and "--json" in c and "--runs" not in c for c in calls)
    assert result["single_steps_per_s"] == 10.5e3 and len(result["runs"]) == 2

    def failing(command, **kwargs):
        return SimpleNamespace(returncode=1, stdout="", stderr="boom")

    monkeypatch.setattr(subprocess, "run", failing)
    assert main(["bench", "--json", "--runs", "2"]) == 1
    assert "bench run 1 of 2 failed (1): boom" in capsys.readouterr().err
    assert main(["bench", "--plant", "--runs", "2"]) == 2
    assert "--runs applies to the env bench" in capsys.readouterr().err


def test_compile_recorder_subtracts_nested_compiles_from_their_caller(monkeypatch) -> None:
    from fin_env import coldstart
    from fin_env.coldstart import CompileRecorder

    clock = iter([0.0, 1.0, 4.0, 10.0])  # outer starts at 0, inner runs 1 → 4, outer ends at 10
    monkeypatch.setattr(coldstart.time, "perf_counter", lambda: next(clock))
    recorder = CompileRecorder()
    recorder._start("outer")
    recorder._start("inner")
    recorder._end()
    recorder._end()
    assert recorder.times() == {"outer": 7.0, "inner": 3.0}
    assert list(recorder.times()) == ["outer", "inner"]  # largest first
    assert recorder.counts() == {"outer": 1, "inner": 1}


def test_bench_cold_rejects_plant_and_no_runs(capsys) -> None:
    from fin_env.cli import main
    from fin_env.coldstart import bench_cold

    assert main(["bench", "--cold", "--plant"]) == 2
    assert "--cold" in capsys.readouterr().err
    with pytest.raises(ValueError, match="runs must be at least 1"):
        bench_cold(0)


@pytest.mark.parametrize(("argv", "runs", "prebuilt"), [([], 3, True), (["--runs", "1", "--no-prebuilt"], 1, False)])
def test_bench_cold_takes_three_runs_unless_told_and_skips_prebuilt_code(monkeypatch, capsys, argv, runs, prebuilt):
    from fin_env import coldstart
    from fin_env.cli import main

    seen: dict[str, object] = {}

    def fake(n: int, paper: bool, progress: object, prebuilt: bool) -> dict[str, object]:
        seen.update(runs=n, prebuilt=prebuilt)
        return {"cold_first_step_s": 1.0, "prebuilt": prebuilt, "n_runs": n}

    monkeypatch.setattr(coldstart, "bench_cold", fake)
    assert main(["bench", "--cold", "--json", *argv]) == 0
    assert seen == {"runs": runs, "prebuilt": prebuilt}
    assert json.loads(capsys.readouterr().out)["n_runs"] == runs


def test_bench_against_times_two_trees_in_alternated_pairs() -> None:
    """This tree against itself (two worker interpreters): every pair's ratio recorded, the figures their medians."""
    import statistics
    from pathlib import Path

    from fin_env.bench_against import bench_against

    root = Path(__file__).resolve().parent.parent
    result = bench_against(
        root, num_envs=3, pairs=3, sessions=1, vector_steps=2, single_steps=5, pendulum_steps=20, ppo_steps=64,
        ppo_n_envs=2,
    )  # fmt: skip
    assert result["tree"] == result["against"] == str(root)
    assert result["pairs"] == 3 and result["sessions"] == 1 and result["num_envs"] == 3 and result["ppo_n_envs"] == 2
    for env in ("vector", "single", "ppo"):
        ratios = result[f"{env}_ratios"]
        assert len(ratios) == 3 and min(ratios) > 0
        assert result[f"{env}_ratio"] == statistics.median(ratios)
        low, high = result[f"{env}_ratio_ci95"]
        assert min(ratios) <= low <= high <= max(ratios)
        assert set(result[f"{env}_over_pendulum"]) == {"tree", "against"}
        assert min(result[f"{env}_over_pendulum"].values()) > 0
    assert min(result["vector_ms_per_step"].values()) > 0 and min(result["single_us_per_step"].values()) > 0


def test_bench_against_names_a_tree_that_is_not_fin_env_and_refuses_other_modes(tmp_path, capsys) -> None:
    from fin_env.cli import main

    assert main(["bench", "--against", str(tmp_path)]) == 2
    assert f"--against: {str(tmp_path)!r} is not a fin-env source tree" in capsys.readouterr().err
    assert main(["bench", "--against", str(tmp_path), "--plant"]) == 2
    assert "drop --plant, --mpc, --cold and --runs" in capsys.readouterr().err
    from fin_env.bench_against import bench_against

    with pytest.raises(ValueError, match="pairs must be at least 1, got 0"):
        bench_against(tmp_path, pairs=0)
    with pytest.raises(ValueError, match=r"sessions must be at most pairs \(2\), got 3"):
        bench_against(tmp_path, pairs=2, sessions=3)


def test_the_pairs_are_split_over_the_sessions_as_evenly_as_they_divide() -> None:
    from fin_env.bench_against import session_pairs

    assert session_pairs(60, 4) == [15, 15, 15, 15]
    assert session_pairs(7, 3) == [3, 2, 2]
    assert session_pairs(3, 3) == [1, 1, 1]


def test_median_ci95_is_a_seeded_bootstrap_interval_around_the_median() -> None:
    from fin_env.bench_against import median_ci95

    assert median_ci95([1.2] * 9) == [1.2, 1.2]
    values = [0.8, 0.9, 0.95, 1.0, 1.0, 1.05, 1.1, 1.3, 1.9]
    low, high = median_ci95(values)
    assert low < 1.0 < high and 0.8 <= low and high <= 1.9
    assert median_ci95(values) == [low, high]  # seeded
    wide = median_ci95([0.5, 2.0] * 5)
    assert wide[1] - wide[0] > high - low


def test_bench_against_ratios_are_this_trees_rate_over_the_others_from_fresh_workers_per_session(monkeypatch) -> None:
    """Workers that take fixed times: this tree's vector blocks twice as fast, its single env as fast, PPO slower."""
    from pathlib import Path

    import fin_env.bench_against as ba

    root = Path(__file__).resolve().parent.parent
    seconds = {
        "tree": {"vector": 1.0, "single": 2.0, "pendulum": 0.5, "ppo_pendulum": 4.0, "ppo_fin": 8.0},
        "against": {"vector": 2.0, "single": 2.0, "pendulum": 0.5, "ppo_pendulum": 4.0, "ppo_fin": 4.0},
    }
    started, calls = [], []

    class FakeWorker:
        def __init__(self, tree, env_id, num_envs, ppo_n_envs, ppo_steps) -> None:
            self.side = ("tree", "against")[len(started) % 2]  # bench_against starts this tree's worker first
            started.append(self.side)

        def ready(self) -> None:
            pass

        def time(self, name: str, k: int) -> float:
            calls.append((self.side, name))
            return seconds[self.side][name]

        def close(self) -> None:
            pass

    monkeypatch.setattr(ba, "_Worker", FakeWorker)
    result = ba.bench_against(root, num_envs=10, pairs=5, sessions=2, vector_steps=4, single_steps=100,
                              pendulum_steps=1000, ppo_steps=64, ppo_n_envs=2)  # fmt: skip
    assert started == ["tree", "against"] * 2  # a fresh pair of workers per session
    assert result["vector_ratio"] == 2.0 and result["single_ratio"] == 1.0 and result["ppo_ratio"] == 0.5
    assert result["vector_ratios"] == [2.0] * 5 and result["vector_ratio_ci95"] == [2.0, 2.0]
    # vector: 4 steps × 10 envs in 1 s = 40 env-steps/s over Pendulum's 1000 / 0.5 s = 2000 steps/s
    assert result["vector_over_pendulum"] == {"tree": 0.02, "against": 0.01}
    assert result["ppo_over_pendulum"] == {"tree": 0.5, "against": 1.0}
    assert result["vector_ms_per_step"] == {"tree": 250.0, "against": 500.0}
    # pairs alternate which tree goes first
    firsts = [calls[i][0] for i in range(0, len(calls), 10)]
    assert firsts == ["tree", "against", "tree", "against", "tree"]


def test_a_bench_worker_that_fails_names_its_tree_and_error(tmp_path) -> None:
    from fin_env.bench_against import _Worker

    tree = tmp_path / "broken"
    (tree / "fin_env").mkdir(parents=True)
    (tree / "fin_env" / "__init__.py").write_text("raise ImportError('this tree is broken')\n")
    worker = _Worker(tree, "FinUUV-Straight-v0", 2, 0, 64)
    failed = r"(?s)the bench worker of .*broken stopped: .*ImportError: this tree is broken"
    with pytest.raises(RuntimeError, match=failed):
        worker.ready()
    worker.close()
