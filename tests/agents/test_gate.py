"""The fault gate: features step by step and in bulk, the file, the latch, the gated residual, a tiny fit, the CLI."""

from __future__ import annotations

import dataclasses
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml

import fin_env  # noqa: F401  (registers the IDs)
from agents.gate import (
    FaultGate,
    GateFeatures,
    GateSwitch,
    controller_episodes,
    episode_features,
    fit_gate,
    gate_entry,
    gate_features,
    kind_seeds,
    kinds_of,
)
from agents.policies import TRAINED_DIR, load_trained_policy
from agents.residual import ResidualPolicy
from baselines.membership import MembershipController
from fin_env.cli import main
from fin_env.config import ConfigError

HOVER = "FinUUV-Hover-v0"


def _step_gate(d: int, horizon: int, fire_after: float, threshold: float = 0.5) -> FaultGate:
    """A hand-made gate whose logit is 50·(t/horizon − fire_after): it fires once the episode is that far on."""
    n = 3 * d + 1
    w1 = np.zeros((n, 1))
    w1[-1, 0] = 1.0
    return FaultGate(
        mean=np.zeros(n),
        std=np.ones(n),
        w1=w1 * 0.02,  # tanh stays linear: tanh(0.02·t/h) ≈ 0.02·t/h
        b1=np.zeros(1),
        w2=np.array([2500.0]),
        b2=-50.0 * fire_after,
        threshold=threshold,
        horizon=horizon,
        env=HOVER,
    )


def test_the_streaming_features_equal_the_bulk_ones_across_episode_starts() -> None:
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(2, 9, 4))
    valid = np.ones((2, 9), dtype=bool)
    bulk = episode_features(obs, valid, horizon=8)
    # by hand at step 2 of episode 0: the observation, the mean and std of steps 0-2, 2/8
    first = obs[0, :3]
    expected = np.concatenate([obs[0, 2], first.mean(axis=0), first.std(axis=0), [2 / 8]])
    np.testing.assert_allclose(bulk[0, 2], expected, rtol=1e-12, atol=1e-12)
    streaming = GateFeatures(horizon=8)
    for t in range(9):  # both rows start together; row 1 starts again at t = 5 (its second episode)
        batch = np.stack([obs[0, t], obs[1, t] if t < 5 else obs[1, t - 5]])
        starts = streaming.starting(batch, None if t else np.ones(2, bool))
        if t == 5:
            starts = np.array([False, True])
        row = streaming.update(batch, starts)
        np.testing.assert_allclose(row[0], bulk[0, t], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(row[1], bulk[1, t if t < 5 else t - 5], rtol=1e-10, atol=1e-12)


def test_the_switch_fires_once_and_stays_fired_until_its_episode_ends() -> None:
    switch = GateSwitch(_step_gate(d=2, horizon=10, fire_after=0.35))
    obs = np.zeros((2, 2))
    fired = [switch.update(obs, None if t else np.ones(2, bool)).tolist() for t in range(6)]
    assert fired == [[False, False]] * 4 + [[True, True]] * 2  # step 4 is the first past 0.35 of 10
    assert switch.update(obs, np.array([True, False])).tolist() == [False, True]  # row 0 starts afresh
    with pytest.raises(ValueError, match="reads 7 features .* this observation has 3 values"):
        switch.update(np.zeros((2, 3)), None)


def test_a_gate_file_round_trips_and_bad_files_name_the_problem(tmp_path: Path) -> None:
    gate = dataclasses.replace(_step_gate(d=3, horizon=75, fire_after=0.5), info={"seed": 4, "held_out": {}})
    loaded = FaultGate.load(gate.save(tmp_path / "g.npz"))
    features = gate_features(np.ones((5, 3)), np.ones((5, 3)), np.zeros((5, 3)), np.arange(5) * 10.0, 75)
    np.testing.assert_array_equal(loaded.probability(features), gate.probability(features))
    assert (loaded.threshold, loaded.horizon, loaded.env, loaded.info) == (0.5, 75, HOVER, gate.info)
    with pytest.raises(ConfigError, match="no such file"):
        FaultGate.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", format=np.array(1), weights=np.zeros(3))
    with pytest.raises(ConfigError, match="not a fin-env gate file"):
        FaultGate.load(tmp_path / "other.npz")
    np.savez(tmp_path / "future.npz", format=np.array(99))
    with pytest.raises(ConfigError, match="format 99, this fin-env reads 1"):
        FaultGate.load(tmp_path / "future.npz")


GATED_BUNDLES = {  # each gated bundle with a fault and an episode seed its gate fires on within a few steps
    "ppo-hover": (HOVER, {"kind": "dead_fin", "fin": "front_left"}, 3),
    "ppo-waypoint": ("FinUUV-Waypoint-v0", {"kind": "stuck_fin", "fin": "left", "thrust": 0.0}, 4),
}


def _fly(policy: ResidualPolicy, env_id: str, fault: dict[str, Any], seed: int) -> list[np.ndarray]:
    env = gym.make(env_id, degradation=fault)
    obs, _ = env.reset(seed=seed)
    actions, start = [], True
    for _ in range(12):
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        actions.append(action)
        obs, *_ = env.step(action)
    return actions


@pytest.mark.parametrize("name", sorted(GATED_BUNDLES))
def test_the_gated_bundle_flies_the_controller_until_its_gate_fires_then_the_residual(name: str) -> None:
    env_id, fault, seed = GATED_BUNDLES[name]
    bundled = load_trained_policy(name)
    assert isinstance(bundled, ResidualPolicy) and bundled.gate is not None  # the bundle ships with its gate
    vehicle, residual = bundled.controller.vehicle, bundled.residual
    never = ResidualPolicy(bundled.model, vehicle, residual, env_id, dataclasses.replace(bundled.gate, threshold=1.0))
    always = ResidualPolicy(bundled.model, vehicle, residual, env_id, dataclasses.replace(bundled.gate, threshold=-1.0))
    ungated = ResidualPolicy(bundled.model, vehicle, residual, env_id)
    controller = MembershipController(vehicle)
    gated_actions, never_actions = _fly(bundled, env_id, fault, seed), _fly(never, env_id, fault, seed)
    env = gym.make(env_id, degradation=fault)
    obs, _ = env.reset(seed=seed)
    for t, action in enumerate(never_actions):  # a gate that never fires: the controller's commands, bit for bit
        base, _ = controller.predict(obs[None], episode_start=np.array([t == 0]))
        np.testing.assert_array_equal(action, base[0])
        obs, *_ = env.step(action)
    flown = [np.array(_fly(policy, env_id, fault, seed)) for policy in (always, ungated)]
    np.testing.assert_array_equal(*flown)
    # the bundle's gate fires within the 12 steps: before it, the controller's commands; after, the residual's
    differs = [not np.array_equal(a, b) for a, b in zip(gated_actions, never_actions, strict=True)]
    assert any(differs) and not differs[0]


def test_a_tiny_fit_never_fires_on_its_negative_training_episodes_and_is_reproducible() -> None:
    negatives = {"nominal": [], "drag": {"kind": "drag_scale", "scale": 1.8}}
    kinds = {"dead": {"kind": "dead_fin", "fin": "random"}}, negatives
    gate = fit_gate(HOVER, *kinds, episodes=3, seed=2, hidden=4, iterations=30, held_out=2)
    again = fit_gate(HOVER, *kinds, episodes=3, seed=2, hidden=4, iterations=30, held_out=0)
    np.testing.assert_array_equal(gate.w1, again.w1)
    assert gate.threshold == again.threshold
    # the negatives' seeds, as fit_gate draws them: kind j from seed·10⁶ + 100 000·(positive kinds + 1) + 10 000·j
    for j, degradation in enumerate(kinds[1].values()):
        obs, valid = controller_episodes(HOVER, degradation, 3, 2_000_000 + 200_000 + 10_000 * j)
        assert gate.probability(episode_features(obs, valid, gate.horizon))[valid].max() <= gate.threshold
    assert set(gate.info["held_out"]) == {"dead", "nominal", "drag"}
    assert gate.info["held_out"]["nominal"]["positive"] == 0.0
    with pytest.raises(ConfigError, match="hidden = 0: must be an integer ≥ 1"):
        fit_gate(HOVER, *kinds, hidden=0)


def test_fit_gate_cli_attaches_the_gate_to_a_policy_and_names_config_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name in ("ppo-hover.zip", "ppo-hover_vecnormalize.pkl", "ppo-hover_residual.yml"):
        shutil.copy(TRAINED_DIR / name, tmp_path / name)
    residual = tmp_path / "ppo-hover_residual.yml"
    meta = yaml.safe_load(residual.read_text())
    meta.pop("gate", None)
    residual.write_text(yaml.safe_dump(meta))
    entry = {
        "episodes": 2,
        "hidden": 4,
        "iterations": 10,
        "held_out": 1,
        "positives": {"dead": {"kind": "dead_fin", "fin": "random"}},
        "negatives": {"nominal": []},
    }
    conf = tmp_path / "gate.yml"
    conf.write_text(yaml.safe_dump({HOVER: entry}))
    policy = str(tmp_path / "ppo-hover.zip")
    argv = ["fit-gate", "--env", HOVER, "-conf", str(conf), "--policy", policy, "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["gate"] == str(tmp_path / "ppo-hover_gate.npz") and result["residual_file"] == str(residual)
    assert yaml.safe_load(residual.read_text())["gate"] == "ppo-hover_gate.npz"
    assert set(result["held_out"]) == {"dead", "nominal"}
    loaded = load_trained_policy(policy)
    assert isinstance(loaded, ResidualPolicy) and loaded.gate is not None
    assert loaded.gate.threshold == result["threshold"]
    assert main(["evaluate", "--policy", policy, "--env", HOVER, "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1
    from agents.export.network import unwrap_residual

    with pytest.raises(ConfigError, match="fault gate cannot be exported yet"):
        unwrap_residual(loaded)
    conf.write_text(yaml.safe_dump({HOVER: {**entry, "layers": 2}}))
    assert main(argv) == 2
    assert "unknown key(s) ['layers']" in capsys.readouterr().err
    assert main(["fit-gate", "--env", "FinUUV-Straight-v0", "-conf", str(conf), "--out", str(tmp_path / "s.npz")]) == 2
    assert "no fault gate for 'FinUUV-Straight-v0'" in capsys.readouterr().err
    conf.write_text(yaml.safe_dump({HOVER: entry}))
    assert main(["fit-gate", "--env", HOVER, "-conf", str(conf)]) == 2
    assert "needs --out" in capsys.readouterr().err


def test_a_run_s_gate_survives_train_resume(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], residual_conf: Callable[..., Path]
) -> None:
    conf = residual_conf({"scale": 0.25}, policy_kwargs={"net_arch": [16]})
    argv = ["train", "--algo", "ppo", "--env", "FinUUV-Turn-v0", "-conf", str(conf), "-f", str(tmp_path / "logs")]
    argv += ["--vec-env", "dummy", "--eval-freq", "128", "--save-freq", "128", "--json"]
    assert main(argv) == 0
    run = Path(json.loads(capsys.readouterr().out)["run_dir"])
    d = int(np.prod(gym.make("FinUUV-Turn-v0").observation_space.shape or (0,)))
    dataclasses.replace(_step_gate(d, 100, 0.1), env="FinUUV-Turn-v0").save(run / "gate.npz")
    meta = yaml.safe_load((run / "residual.yml").read_text())
    (run / "residual.yml").write_text(yaml.safe_dump({**meta, "gate": "gate.npz"}))
    assert main([*argv[:-1], "--resume", "--n-timesteps", "384", "--json"]) == 0
    capsys.readouterr()
    assert yaml.safe_load((run / "residual.yml").read_text()) == {**meta, "gate": "gate.npz"}
    loaded = load_trained_policy(str(run / "FinUUV-Turn-v0.zip"))
    assert isinstance(loaded, ResidualPolicy) and loaded.gate is not None and loaded.gate.env == "FinUUV-Turn-v0"
    # a gate of another task is refused with both names
    dataclasses.replace(_step_gate(d, 100, 0.1), env=HOVER).save(run / "gate.npz")
    with pytest.raises(ConfigError, match="fitted on FinUUV-Hover-v0, the policy on FinUUV-Turn-v0"):
        load_trained_policy(str(run / "FinUUV-Turn-v0.zip"))


def test_a_cached_grid_cell_is_keyed_on_the_files_that_load_with_the_model(tmp_path: Path) -> None:
    from agents.policy_files import policy_files
    from agents.robustness_checkpoint import _policy_identity

    names = ("ppo-hover.zip", "ppo-hover_vecnormalize.pkl", "ppo-hover_residual.yml", "ppo-hover_gate.npz")
    for name in names:
        shutil.copy(TRAINED_DIR / name, tmp_path / name)
    model = tmp_path / "ppo-hover.zip"
    assert policy_files(model) == [tmp_path / name for name in names]
    before = _policy_identity(str(model), HOVER)
    gate = FaultGate.load(tmp_path / "ppo-hover_gate.npz")
    dataclasses.replace(gate, threshold=0.5).save(tmp_path / "ppo-hover_gate.npz")  # a refitted gate, same name
    refitted = _policy_identity(str(model), HOVER)
    assert refitted != before
    residual = tmp_path / "ppo-hover_residual.yml"
    meta = yaml.safe_load(residual.read_text())
    residual.write_text(yaml.safe_dump({k: v for k, v in meta.items() if k != "gate"}))
    assert len(policy_files(model)) == 3 and _policy_identity(str(model), HOVER) not in (before, refitted)


def test_every_kind_s_training_and_held_out_episodes_have_seeds_of_their_own() -> None:
    train, held = kind_seeds(seed=3, n_positive=6, n_negative=8, episodes=200, held_out=60)
    blocks = [range(start, start + 200) for start in train] + [range(start, start + 60) for start in held]
    seeds = [s for block in blocks for s in block]
    assert len(set(seeds)) == len(seeds) and min(seeds) >= 3_000_000 and max(seeds) < 4_000_000
    assert train[:2] == [3_000_000, 3_010_000] and train[6] == 3_700_000  # the shipped gate's training layout
    assert held[:2] == [3_500_000, 3_510_000]
    train, held = kind_seeds(seed=0, n_positive=5, n_negative=8, episodes=200, held_out=60)  # held-out skips 600k
    blocks = [range(start, start + 200) for start in train] + [range(start, start + 60) for start in held]
    seeds = [s for block in blocks for s in block]
    assert len(set(seeds)) == len(seeds) and max(seeds) < 1_000_000 and held[10] == 680_000
    with pytest.raises(ConfigError, match="do not fit one seed's"):
        kind_seeds(0, 30, 30, 10, 10)
    with pytest.raises(ConfigError, match="episodes = 10001: at most 10000 per fault kind"):
        kind_seeds(0, 1, 1, 10_001, 10)


def test_every_shipped_gate_entry_parses_and_fits_its_seed_layout() -> None:
    """configs/gate.yml: each task's keys, its fault kinds as degradation items of its vehicle, its seed blocks."""
    from agents.shipped import CONFIG_DIR
    from fin_env.config import read_yaml
    from fin_env.degradation import parse_degradation

    tasks = read_yaml(CONFIG_DIR / "gate.yml")
    assert {HOVER, "FinUUV-Waypoint-v0"} <= set(tasks)
    for env_id in tasks:
        entry = gate_entry(env_id)
        env = gym.make(env_id)
        fins = env.unwrapped.fin_names  # type: ignore[attr-defined]
        env.close()
        kinds = {key: kinds_of(entry, key, env_id) for key in ("positives", "negatives")}
        for spec in (*kinds["positives"].values(), *kinds["negatives"].values()):
            parse_degradation(spec, fins)
        kind_seeds(0, len(kinds["positives"]), len(kinds["negatives"]), entry["episodes"], entry["held_out"])
