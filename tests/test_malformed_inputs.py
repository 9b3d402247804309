"""Every file a user hands in, malformed: one line naming the file, the line or field and the problem; exit 2."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from fin_env.cli import main
from fin_env.config.vehicle import VEHICLE_DIR
from fin_env.envs.record import ARRAYS, HEADER_KEYS, RECORDING_FORMAT

TRAINED = Path(__file__).resolve().parent.parent / "agents" / "trained"
TRAIN = ["train", "--algo", "ppo", "--env", "FinUUV-Straight-v0", "-n", "64", "-conf"]
EVALUATE = ["evaluate", "--env", "FinUUV-Straight-v0", "--episodes", "1", "--policy"]


def _text(name: str, text: str) -> Callable[[Path], Path]:
    def write(folder: Path) -> Path:
        (folder / name).write_text(text)
        return folder / name

    return write


def _binary(name: str) -> Callable[[Path], Path]:
    def write(folder: Path) -> Path:
        (folder / name).write_bytes(b"\xff\xfe\x00 not text")
        return folder / name

    return write


def _csv_vehicle(folder: Path) -> Path:
    """A vehicle whose max-thrust set is a CFD/tank table with a bad number on line 3."""
    (folder / "tank.csv").write_text("phase,fx_n,fz_n\n0.0,0.1,0.0\n0.25,abc,0.1\n")
    source = (VEHICLE_DIR / "two_fin.yaml").read_text()
    block = re.search(r"    max_thrust:\n(?:      .*\n)+", source)
    assert block is not None
    (folder / "tank_vehicle.yaml").write_text(source.replace(block.group(0), "    max_thrust:\n      path: tank.csv\n"))
    return folder / "tank_vehicle.yaml"


def _zip(name: str, members: dict[str, str]) -> Callable[[Path], Path]:
    def write(folder: Path) -> Path:
        with zipfile.ZipFile(folder / name, "w") as archive:
            for member, text in members.items():
                archive.writestr(member, text)
        return folder / name

    return write


def _beside_bundled_model(name: str, data: bytes) -> Callable[[Path], Path]:
    """The bundled ppo-straight model with a malformed companion file ``name`` next to it."""

    def write(folder: Path) -> Path:
        shutil.copy(TRAINED / "ppo-straight.zip", folder / "ppo-straight.zip")
        (folder / name).write_bytes(data)
        return folder / "ppo-straight.zip"

    return write


def _npz(name: str, **arrays: object) -> Callable[[Path], Path]:
    def write(folder: Path) -> Path:
        np.savez(folder / name, **arrays)  # type: ignore[arg-type]
        return folder / name

    return write


# (command before the file, the file, what the message must say besides the file's path)
CASES = {
    "vehicle-yaml-syntax": (
        ["thrust-drag", "--vehicle"],
        _text("v.yaml", "name: x\nhull: [1, 2\n"),
        r":3:1: not valid YAML: .*line 2, column 7",
    ),
    "vehicle-yaml-not-a-mapping": (
        ["thrust-drag", "--vehicle"],
        _text("v.yaml", "- 1\n- 2\n"),
        "must be a mapping of fields, got list",
    ),
    "vehicle-yaml-binary": (["thrust-drag", "--vehicle"], _binary("v.yaml"), "not a UTF-8 text file"),
    "vehicle-yaml-field": (
        ["thrust-drag", "--vehicle"],
        _text("v.yaml", "base: two_fin\nmunk_scale: 2\n"),
        "munk_scale: .*got 2",
    ),
    "force-csv": (["thrust-drag", "--vehicle"], _csv_vehicle, r"max_thrust.*tank\.csv:3: not a number"),
    "grid-yaml-syntax": (["robustness", "--config"], _text("g.yaml", "episodes: [1, 2\n"), ":2:1: not valid YAML"),
    "grid-yaml-field": (["robustness", "--config"], _text("g.yaml", "episodes: 3\nbogus: 1\n"), "bogus: unknown field"),
    "grid-yaml-binary": (["robustness", "--config"], _binary("g.yaml"), "not a UTF-8 text file"),
    "zoo-yaml-syntax": (
        TRAIN,
        _text("z.yml", "FinUUV-Straight-v0:\n  n_envs: [4\n"),
        r":3:1: not valid YAML: .*line 2, column 11",
    ),
    "zoo-yaml-not-a-mapping": (TRAIN, _text("z.yml", "just a string\n"), "must be a mapping of fields, got str"),
    "zoo-yaml-field": (
        TRAIN,
        _text("z.yml", "FinUUV-Straight-v0:\n  n_envs: many\n  n_timesteps: 64\n"),
        "n_envs: .*got 'many'",
    ),
    "model-zip-not-a-zip": (EVALUATE, _text("m.zip", "not a zip"), "not a PPO, SAC or RecurrentPPO model.*zip-file"),
    "model-zip-bad-data": (EVALUATE, _zip("m.zip", {"data": "{not json"}), "not a PPO, SAC or RecurrentPPO model"),
    "model-residual-yaml": (
        EVALUATE,
        _beside_bundled_model("residual.yml", b"scale: [0.3\n"),
        "residual.yml:2:1: not valid YAML",
    ),
    "model-residual-fields": (
        EVALUATE,
        _beside_bundled_model("residual.yml", b"scale: 0.3\n"),
        "residual.yml: needs 'env'",
    ),
    "model-residual-deadzone": (
        EVALUATE,
        _beside_bundled_model("residual.yml", b"env: FinUUV-Straight-v0\nscale: 0.3\ndeadzone: 1.5\n"),
        r"residual.yml: residual deadzone = 1.5 must be in \[0, 1\)",
    ),
    "recording-not-npz": (["replay"], _text("e.npz", "not an episode"), "not a fin-env episode recording"),
    "recording-missing-arrays": (["replay"], _npz("e.npz", header=np.array("{}")), "missing .*'actions'"),
    "recording-header-json": (
        ["replay"],
        _npz("e.npz", header=np.array("{"), infos=np.array("[]"), **dict.fromkeys(ARRAYS, np.zeros(1))),
        "header or infos are not valid JSON",
    ),
    "recording-version": (
        ["replay"],
        _npz(
            "e.npz",
            header=np.array(
                json.dumps({**dict.fromkeys(HEADER_KEYS), "format": RECORDING_FORMAT, "format_version": 99})
            ),
            infos=np.array("[]"),
            **dict.fromkeys(ARRAYS, np.zeros(1)),
        ),
        "format_version = 99; this fin-env reads 1",
    ),
    "model-vecnormalize": (
        EVALUATE,
        _beside_bundled_model("ppo-straight_vecnormalize.pkl", b"\x80\x04junk"),
        "_vecnormalize.pkl: not a VecNormalize pickle",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_malformed_file_is_one_line_naming_it_and_exit_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    command, make_file, message = CASES[case]
    path = make_file(tmp_path)
    out = ["--out", str(tmp_path / "out")] if command[0] == "robustness" else []
    logs = ["-f", str(tmp_path / "logs")] if command[0] == "train" else []
    assert main([*command, str(path), *out, *logs]) == 2  # returned, so no exception (and no traceback) escaped
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"fin-env {command[0]}: error: ") and str(tmp_path) in err
    assert re.search(message, err), err
    assert not (tmp_path / "logs").exists()  # nothing was started


def test_the_console_script_exits_2_without_a_traceback(tmp_path: Path) -> None:
    conf = _text("z.yml", "FinUUV-Straight-v0:\n  n_envs: [4\n")(tmp_path)
    argv = [sys.executable, "-m", "fin_env.cli", *TRAIN, str(conf), "-f", str(tmp_path / "logs")]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert f"{conf}:3:1: not valid YAML" in result.stderr
