"""fin-env export: ONNX and C (float32, int8) against SB3's torch policy, the CLI's errors, the AVR build (slow)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from agents.export.network import extract_network, reference_action
from agents.export.report import fly_reference
from agents.policies import load_trained_policy
from fin_env.cli import main

ENV = "FinUUV-Straight-v0"
LEFT_04 = [{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.4}]
needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on this machine")
onnx = pytest.importorskip("onnx", reason="onnx not installed (pip install 'fin-env[export]')")
ort = pytest.importorskip("onnxruntime", reason="onnxruntime not installed (pip install 'fin-env[export]')")


@pytest.fixture(scope="module")
def straight() -> tuple[object, np.ndarray, np.ndarray]:
    """The bundled residual ppo-straight and 40 steps of one seeded episode it flew (observations, controller)."""
    policy = load_trained_policy("ppo-straight")
    obs, ctrl = fly_reference(policy, ENV, seed=3, steps=40)
    assert ctrl is not None and len(obs) == 40
    return policy, obs, ctrl


@pytest.fixture(scope="module")
def straight_export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from agents.export.c_policy import write_c
    from agents.export.onnx_export import write_onnx

    out = tmp_path_factory.mktemp("ppo-straight")
    net = extract_network(load_trained_policy("ppo-straight"), "ppo-straight")
    write_onnx(net, out / "model.onnx")
    write_c(net, out)
    return out


def test_onnx_matches_torch_on_an_episode_and_records_its_design(straight, straight_export: Path) -> None:
    policy, obs, ctrl = straight
    model = onnx.load(str(straight_export / "model.onnx"))
    onnx.checker.check_model(model, full_check=True)
    assert model.opset_import[0].version >= 17
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["fin_env.kind"] == "residual" and float(meta["fin_env.residual_scale"]) == 0.3
    assert (meta["fin_env.obs_dim"], meta["fin_env.act_dim"], meta["fin_env.env_id"]) == ("26", "6", ENV)
    session = ort.InferenceSession(str(straight_export / "model.onnx"), providers=["CPUExecutionProvider"])
    (actions,) = session.run(["action"], {"obs": obs, "controller_action": ctrl})
    expected = reference_action(policy, obs, ctrl)
    assert np.max(np.abs(actions - expected)) <= 1e-5
    assert np.max(np.abs(actions - ctrl)) > 1e-3  # the residual is not zero: the check compares a real correction


@needs_cc
def test_c_float_matches_torch_and_int8_stays_within_0_005(straight, straight_export: Path) -> None:
    from agents.export.c_runtime import CLibrary

    policy, obs, ctrl = straight
    expected = reference_action(policy, obs, ctrl)
    c_float = CLibrary(straight_export, "float", build_dir=straight_export / "build")
    assert np.max(np.abs(c_float.command(obs, ctrl) - expected)) <= 1e-5
    q8 = CLibrary(straight_export, "int8", build_dir=straight_export / "build")
    error = np.max(np.abs(q8.command(obs, ctrl) - expected))
    assert 0.0 < error <= 5e-3  # int8 is not bit-exact, but a command moves by under half a percent of its range


@needs_cc
def test_c_export_falls_back_to_the_controller_on_a_non_finite_observation(straight, straight_export: Path) -> None:
    import ctypes

    from agents.export.c_runtime import CLibrary

    _, obs, ctrl = straight
    for variant, name in (("float", "fin_policy_residual"), ("int8", "fin_policy_q8_residual")):
        library = CLibrary(straight_export, variant, build_dir=straight_export / "build")
        bad = obs[5].copy()
        bad[2] = np.nan
        action = np.zeros(6, np.float32)
        p = ctypes.POINTER(ctypes.c_float)
        status = getattr(library.lib, name)(bad.ctypes.data_as(p), ctrl[5].ctypes.data_as(p), action.ctypes.data_as(p))
        assert status == 1
        np.testing.assert_array_equal(action, np.clip(ctrl[5], -1, 1))


@pytest.mark.parametrize("algo", ["ppo", "sac"])
@needs_cc
def test_a_plain_model_zip_exports_its_own_clipping_or_squashing(algo: str, tmp_path: Path) -> None:
    import gymnasium as gym
    from stable_baselines3 import PPO, SAC

    from agents.export.c_policy import write_c
    from agents.export.c_runtime import CLibrary
    from agents.export.onnx_export import write_onnx

    cls = PPO if algo == "ppo" else SAC
    model = cls("MlpPolicy", gym.make(ENV), policy_kwargs={"net_arch": [16, 8]}, seed=0, device="cpu")
    if algo == "ppo":  # a Gaussian mean beyond the action space on two commands, so the clipping is exercised
        with __import__("torch").no_grad():
            model.policy.action_net.bias.copy_(__import__("torch").tensor([3.0, -3.0, 0.5, 0.0, 0.0, 0.0]))
    model.save(tmp_path / f"{algo}-tiny.zip")
    loaded = load_trained_policy(str(tmp_path / f"{algo}-tiny.zip"))
    net = extract_network(loaded, "tiny")
    assert net.residual_scale is None and net.squash == (algo == "sac")
    obs = np.random.default_rng(0).normal(size=(30, net.obs_dim)).astype(np.float32)
    expected = reference_action(loaded, obs)
    if algo == "ppo":
        assert np.all(expected[:, 0] == 1.0) and np.all(expected[:, 1] == -1.0)
    write_onnx(net, tmp_path / "model.onnx")
    (actions,) = ort.InferenceSession(str(tmp_path / "model.onnx")).run(["action"], {"obs": obs})
    write_c(net, tmp_path)
    c_actions = CLibrary(tmp_path, "float", build_dir=tmp_path / "build").command(obs)
    assert np.max(np.abs(actions - expected)) <= 1e-5
    assert np.max(np.abs(c_actions - expected)) <= 1e-5


@needs_cc
def test_exported_forms_fly_the_same_episode_through_evaluate(straight_export: Path) -> None:
    from agents.evaluation import evaluate

    torch = evaluate("ppo-straight", ENV, episodes=1, seed=4)
    for path in (straight_export / "model.onnx", straight_export):
        exported = evaluate(str(path), ENV, episodes=1, seed=4)
        for key in ("success_rate", "mean_heading_error_deg", "mean_speed_error_mps", "mean_reward"):
            assert round(exported[key], 3) == round(torch[key], 3), (path, key)


@needs_cc
def test_export_command_end_to_end_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "exp"
    assert main(["export", "--policy", "ppo-straight", "--out", str(out), "--quantize", "int8", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["macs_per_step"] == 26 * 128 + 128 * 128 + 128 * 6
    assert result["param_bytes_float32"] > 3 * result["param_bytes_int8"]
    assert result["max_abs_diff_onnx_vs_torch"] <= 1e-5 and result["max_abs_diff_c_float_vs_torch"] <= 1e-5
    for key in ("torch", "onnxruntime", "c_float", "c_int8"):
        assert result[f"us_per_call_{key}"] > 0
    names = {Path(f).name for f in result["files"]}
    assert {"model.onnx", "fin_policy.h", "fin_policy.c", "fin_policy_q8.h", "fin_policy_q8.c", "export.json"} <= names
    assert {"fin_controller.c", "fin_pipeline.c", "fin_membership.c", "fin_pipeline_config.h"} <= names


@needs_cc
def test_the_whole_c_controller_flies_the_torch_policys_episode(tmp_path: Path) -> None:
    """evaluate --policy DIR: the C pipeline builds the observation from raw samples, then controller and policy."""
    from agents.evaluation import evaluate
    from agents.export.controller_c import ControllerPolicy

    assert main(["export", "--policy", "ppo-straight", "--out", str(tmp_path), "--format", "c", "--json"]) == 0
    import gymnasium as gym

    from agents.evaluation import load_policy

    assert isinstance(load_policy(str(tmp_path), gym.make(ENV)), ControllerPolicy)
    torch = evaluate("ppo-straight", ENV, episodes=1, seed=5, degradation=LEFT_04)
    exported = evaluate(str(tmp_path), ENV, episodes=1, seed=5, degradation=LEFT_04)
    for key in ("success_rate", "mean_heading_error_deg", "mean_speed_error_mps", "mean_reward"):
        assert round(exported[key], 3) == round(torch[key], 3), key


def test_membership_export_says_its_network_is_absent(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", "--policy", "membership", "--out", str(tmp_path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["network"] is None and "pipeline" in result["note"]
    assert {"fin_pipeline.c", "fin_membership.c", "fin_membership_config.h"} <= {Path(f).name for f in result["files"]}
    assert not (tmp_path / "fin_policy.c").exists() and not (tmp_path / "model.onnx").exists()


@needs_cc
def test_membership_c_controller_flies_the_python_controllers_episode(tmp_path: Path) -> None:
    from agents.evaluation import evaluate
    from agents.export.controller_c import CController, controller_episode, write_controller
    from fin_env.config import load_vehicle

    write_controller(tmp_path, ENV)
    c = CController.build_controller(tmp_path, load_vehicle("two_fin"), "membership")
    flown = controller_episode(ENV, 6, c, degradation=LEFT_04)
    python = evaluate("membership", ENV, episodes=1, seed=6, degradation=LEFT_04)
    assert round(flown["return"], 3) == round(python["mean_reward"], 3)
    assert round(flown["mean_heading_error_deg"], 4) == round(python["mean_heading_error_deg"], 4)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--policy", "ppo-straight", "--format", "tflite"], "--format tflite"),
        (["--policy", "ppo-straight", "--quantize", "int4"], "--quantize int4"),
        (["--policy", "ppo-straight", "--target", "esp32"], "--target esp32"),
        (["--policy", "ppo-straight", "--format", "onnx", "--target", "atmega2560"], "add c to --format"),
        (["--policy", "random"], "no network"),
        (["--policy", "no-such-policy"], "unknown policy"),
        (["--policy", "ppo-straight", "--verify", "2"], "--quantize int8"),
    ],
)
def test_export_errors_exit_2_with_one_line(
    extra: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["export", "--out", str(tmp_path / "x"), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err


def test_missing_avr_tools_name_the_debian_packages(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # no avr-gcc, avr-size or simavr here
    argv = ["export", "--policy", "ppo-straight", "--out", str(tmp_path / "x"), "--target", "atmega2560"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "gcc-avr avr-libc simavr" in err


@needs_cc
def test_evaluate_rejects_an_export_of_another_vehicle(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", "--policy", "ppo-straight", "--out", str(tmp_path), "--format", "c", "--json"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--policy", str(tmp_path), "--env", "FinUUV-Hover-v0", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "four_fin" in err and "two_fin" in err


def test_evaluate_rejects_a_folder_that_is_not_an_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", "--policy", str(tmp_path), "--episodes", "1"]) == 2
    assert "not a fin-env C export" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("avr-gcc") is None, reason="avr-gcc not installed (Debian: gcc-avr avr-libc simavr)")
@pytest.mark.skipif(shutil.which("simavr") is None, reason="simavr not installed (Debian: simavr)")
def test_atmega2560_build_fits_and_computes_what_the_host_does(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["export", "--policy", "ppo-straight", "--out", str(tmp_path), "--target", "atmega2560", "--json"]
    assert main(argv) == 0
    avr = json.loads(capsys.readouterr().out)["avr"]
    assert avr["policy_flash_bytes"] > 20480  # the int8 weights are in flash
    assert avr["policy_cycles_median"] > 20480  # at least a cycle per multiply-accumulate
    assert avr["policy_max_abs_diff_vs_host"] <= 1e-5
    # the whole controller (pipeline, membership controller, int8 policy): the vehicle's memory, the same commands
    assert avr["controller_firmware_flash_bytes"] < 256 * 1024 and avr["controller_firmware_sram_bytes"] < 8 * 1024
    assert avr["controller_flash_bytes"] > avr["policy_flash_bytes"]
    assert avr["controller_cycles_median"] > avr["policy_cycles_median"]
    assert avr["controller_max_abs_diff_vs_host"] <= 1e-5


@pytest.mark.slow
@needs_cc
def test_verify_meets_the_acceptance_on_two_episodes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["export", "--policy", "ppo-straight", "--out", str(tmp_path), "--quantize", "int8", "--verify", "2"]
    assert main([*argv, "--json"]) == 0
    verify = json.loads(capsys.readouterr().out)["verify"]
    for cell in ("nominal", "left_fin_0.4"):
        row = verify[cell]
        assert row["steps"] > 100
        assert row["max_abs_diff_onnx_vs_torch"] <= 1e-5 and row["max_abs_diff_c_float_vs_torch"] <= 1e-5
        assert row["metrics_equal_3_decimals"]
        assert abs(row["int8_vs_float_mean_heading_error_deg_rel"]) <= 0.05
        assert abs(row["int8_vs_float_mean_speed_error_mps_rel"]) <= 0.05


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("avr-gcc") is None, reason="avr-gcc not installed (Debian: gcc-avr avr-libc simavr)")
@pytest.mark.skipif(shutil.which("simavr") is None, reason="simavr not installed (Debian: simavr)")
def test_atmega2560_build_of_the_membership_controller(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["export", "--policy", "membership", "--out", str(tmp_path), "--target", "atmega2560", "--json"]
    assert main(argv) == 0
    avr = json.loads(capsys.readouterr().out)["avr"]
    assert avr["controller_firmware_flash_bytes"] < 256 * 1024 and avr["controller_firmware_sram_bytes"] < 8 * 1024
    assert avr["controller_steps_timed"] == 8 and avr["controller_cycles_median"] > 0
    assert avr["controller_max_abs_diff_vs_host"] <= 1e-5


def test_the_dead_zone_is_exported_as_the_residual_applies_it(straight, tmp_path: Path) -> None:
    """A wide dead zone (0.02) on the bundled network: ONNX and C give Residual.command's action, zeroed and not."""
    import dataclasses

    from agents.export.c_policy import write_c
    from agents.export.onnx_export import write_onnx
    from agents.residual import Residual, ResidualPolicy

    policy, obs, ctrl = straight
    wide = ResidualPolicy(policy.model, policy.controller.vehicle, Residual(0.3, deadzone=0.02), policy.env_id)
    net = dataclasses.replace(extract_network(policy, "ppo-straight"), residual_deadzone=0.02)
    write_onnx(net, tmp_path / "model.onnx")
    expected = reference_action(wide, obs, ctrl)
    learner = reference_action(policy.model, obs)
    assert np.any(np.abs(learner) <= 0.02) and np.any(np.abs(learner) > 0.02)  # both sides of the dead zone occur
    session = ort.InferenceSession(str(tmp_path / "model.onnx"), providers=["CPUExecutionProvider"])
    (actions,) = session.run(["action"], {"obs": obs, "controller_action": ctrl})
    assert np.max(np.abs(actions - expected)) <= 1e-5
    assert np.max(np.abs(net.forward(obs, ctrl) - expected)) <= 1e-5
    if shutil.which("cc"):
        from agents.export.c_runtime import CLibrary

        write_c(net, tmp_path)
        c_float = CLibrary(tmp_path, "float", build_dir=tmp_path / "build")
        assert np.max(np.abs(c_float.command(obs, ctrl) - expected)) <= 1e-5
