"""The wheel: what it ships, and (slow) every command's shipped defaults from a wheel installed in a fresh venv."""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_and_data_folder_is_listed_for_the_wheel() -> None:
    on_disk = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for top in ("fin_env", "baselines", "agents")
        for init in (ROOT / top).rglob("__init__.py")
    }
    data = {"agents.configs", "agents.trained", "fin_env.vehicles"}
    assert set(PYPROJECT["packages"]) == on_disk | data
    assert PYPROJECT["package-dir"] == {"agents.configs": "configs"}  # the one copy of the shipped configs


def test_every_shipped_config_and_data_file_matches_a_package_data_glob() -> None:
    globs = PYPROJECT["package-data"]
    folders = {"agents.configs": ROOT / "configs", "agents.trained": ROOT / "agents" / "trained"}
    folders["fin_env.vehicles"] = ROOT / "fin_env" / "vehicles"
    folders["agents.export"] = ROOT / "agents" / "export" / "csrc"
    for package, folder in folders.items():
        files = {p.name for p in folder.iterdir() if p.is_file()}
        base = ROOT / "agents" / "export" if package == "agents.export" else folder
        matched = {p.name for pattern in globs[package] for p in base.glob(pattern)}
        assert files and files == matched, f"{folder}: not shipped: {sorted(files - matched)}"


def _run(argv: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=1800, check=False)
    assert result.returncode == 0, f"{argv}: exit {result.returncode}\n{result.stderr[-3000:]}"
    return result


@pytest.mark.slow
def test_installed_wheel_runs_train_robustness_and_paper_outside_the_checkout(tmp_path: Path) -> None:
    outer = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    # a copy of the tree, so the in-tree build leaves nothing in the checkout
    source = tmp_path / "source"
    ignore = shutil.ignore_patterns(".venv", ".git", "build", "dist", "*.egg-info", "__pycache__", ".*_cache", "logs")
    shutil.copytree(ROOT, source, ignore=ignore)
    wheels = tmp_path / "wheels"
    pip = [sys.executable, "-m", "pip"]
    _run([*pip, "wheel", str(source), "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels)], tmp_path, outer)
    (wheel,) = wheels.glob("fin_env-*.whl")
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path, outer)
    python = venv / "bin" / "python"
    _run([str(python), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)], tmp_path, outer)
    # then the dependencies (numpy, torch, SB3, ...) of this interpreter, as paths only: their folder's .pth files
    # (the checkout's editable install among them) are not processed, so fin_env can only come from the wheel
    purelib = _run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], tmp_path, outer)
    site_packages = Path(purelib.stdout.strip())
    (site_packages / "zz_deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    env = {**outer, "PATH": f"{venv / 'bin'}{os.pathsep}{outer['PATH']}", "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    work = tmp_path / "elsewhere"
    work.mkdir()
    probe = "import fin_env, agents.shipped as s; print(fin_env.__file__, s.CONFIG_DIR)"
    fin_env_file, config_dir = _run([str(python), "-c", probe], work, env).stdout.split()
    assert Path(fin_env_file).is_relative_to(site_packages) and Path(config_dir) == site_packages / "agents" / "configs"
    cli = str(venv / "bin" / "fin-env")  # the console script the wheel installed
    train = [cli, "train", "--algo", "ppo", "--env", "FinUUV-Straight-v0", "-n", "64", "--json"]
    trained = json.loads(_run(train, work, env).stdout)  # configs/ppo.yml from the wheel
    assert (work / trained["model_path"]).is_file()  # paths are relative to where the command ran
    swept = json.loads(_run([cli, "robustness", "--episodes", "1", "--json"], work, env).stdout)
    assert swept["rows"] == 2 * swept["cells"] and (work / swept["report"]).is_file()  # the shipped grid, both policies
    assert json.loads(_run([cli, "paper", "--json"], work, env).stdout)["total"] == 11
