"""numba's cache of our kernels: one directory per hash of every source, shared by processes of the same tree."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fin_env import _cache
from fin_env._compile import JIT_ENABLED, jit


def test_the_source_hash_changes_with_any_source_file(tmp_path: Path) -> None:
    tree = tmp_path / "tree"
    shutil.copytree(_cache.SOURCE_ROOTS[0], tree / "fin_env", ignore=shutil.ignore_patterns("__pycache__"))
    roots = (tree / "fin_env",)
    before = _cache.source_hash(roots)
    assert _cache.source_hash(roots) == before  # a pure function of the bytes
    rows = tree / "fin_env" / "envs" / "rows.py"  # not compiled itself, but its constants are frozen into kernels
    rows.write_text(rows.read_text() + "\n# an edit\n")
    assert _cache.source_hash(roots) != before
    assert _cache.source_hash(roots, salt="numba 0.0") != _cache.source_hash(roots)


@pytest.mark.skipif(not JIT_ENABLED, reason="the cache belongs to the compiled path")
def test_our_kernels_are_cached_under_the_tree_hash_and_other_functions_are_not() -> None:
    from fin_env.dynamics import integrate

    kernel = next(v for v in vars(integrate).values() if hasattr(v, "stats") and hasattr(v, "py_func"))
    assert Path(kernel.stats.cache_path).is_relative_to(_cache.cache_dir() / "fin_env" / "dynamics")
    assert _cache.cache_dir().name == _cache._this_tree_hash()

    def foreign(x: float) -> float:
        return x + 1.0

    compiled = jit(foreign)  # a function outside fin_env and baselines: numba's own locators
    assert not Path(compiled.stats.cache_path).is_relative_to(_cache.cache_dir())


@pytest.mark.skipif(not JIT_ENABLED, reason="the cache belongs to the compiled path")
def test_a_worker_process_of_the_same_tree_uses_the_same_cache_directory() -> None:
    script = "from fin_env._cache import cache_dir; print(cache_dir())"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert Path(done.stdout.strip()) == _cache.cache_dir()


def _fake_entries(folder: Path, stem: str, data: bytes) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{stem}.nbi").write_bytes(b"index " + data)
    (folder / f"{stem}.1.nbc").write_bytes(b"data " + data)


def test_a_new_cache_takes_the_prebuilt_entries_once_and_keeps_its_own(tmp_path: Path) -> None:
    source, target = tmp_path / "prebuilt", tmp_path / "cache"
    _fake_entries(source / "fin_env" / "dynamics", "step-10.py311", b"prebuilt")
    _fake_entries(source / "fin_env" / "sensing", "sense-20.py311", b"prebuilt")
    _fake_entries(target / "fin_env" / "sensing", "sense-20.py311", b"own")  # compiled here before: kept
    assert _cache.seed_from_prebuilt(target, source) == 1
    assert (target / "fin_env" / "dynamics" / "step-10.py311.1.nbc").read_bytes() == b"data prebuilt"
    assert (target / "fin_env" / "dynamics" / "step-10.py311.nbi").read_bytes() == b"index prebuilt"
    assert (target / "fin_env" / "sensing" / "sense-20.py311.nbi").read_bytes() == b"index own"
    assert not list(target.rglob("*.tmp"))
    _fake_entries(source / "baselines", "act-30.py311", b"later")
    assert _cache.seed_from_prebuilt(target, source) == 0  # seeded once: a marker, not a scan per process
    assert _cache.seed_from_prebuilt(tmp_path / "other", tmp_path / "nothing") == 0  # nothing prebuilt


_COMPILE = """
import json, sys
from pathlib import Path
from fin_env import _cache
from fin_env.coldstart import CompileRecorder
if len(sys.argv) > 1:
    _cache.seed_from_prebuilt(_cache.cache_dir(), Path(sys.argv[1]) / _cache.cache_dir().name)
rec = CompileRecorder.install()
from fin_env.sensing.sensors import accelerometer_sample
x = accelerometer_sample(0.1234, 0.01, 0.0196, 1.0)
ours = {k: v for k, v in rec.counts().items() if k.startswith("fin_env.")}  # not numba's own overloads
print(json.dumps({"x": x, "compiled": ours}))
"""


@pytest.mark.skipif(not JIT_ENABLED, reason="the cache belongs to the compiled path")
def test_a_cache_seeded_from_prebuilt_machine_code_loads_it_instead_of_compiling(tmp_path: Path) -> None:
    import json
    import os

    def run(cache: Path, *argv: str) -> dict[str, object]:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "FIN_ENV_PREBUILT": "0"}
        done = subprocess.run([sys.executable, "-c", _COMPILE, *argv], capture_output=True, text=True, env=env)
        assert done.returncode == 0, done.stderr[-2000:]
        return json.loads(done.stdout.strip().splitlines()[-1])

    name = "fin_env.sensing.sensors.accelerometer_sample"
    built = run(tmp_path / "built")  # the prebuild: compiles into its own cache
    assert built["compiled"] == {name: 1}
    unseeded = run(tmp_path / "unseeded")
    assert unseeded["compiled"] == {name: 1}  # a new cache compiles again...
    seeded = run(tmp_path / "seeded", str(tmp_path / "built"))
    assert seeded["compiled"] == {}  # ...unless seeded: loaded, the same machine code's answer
    assert seeded["x"] == built["x"] == unseeded["x"]


def test_the_in_tree_cache_keeps_the_newest_folders_of_other_trees_and_removes_the_rest(tmp_path: Path) -> None:
    import os

    names = [f"{i:016x}" for i in range(6)]
    for age, name in enumerate(names):  # names[0] the newest
        folder = tmp_path / name / "fin_env"
        folder.mkdir(parents=True)
        (folder / "kernel.nbi").write_bytes(b"x")
        os.utime(tmp_path / name, (1e9 - age * 100, 1e9 - age * 100))
    (tmp_path / "not-a-hash").mkdir()
    current = names[5]  # the oldest folder is this tree's: never removed
    removed = _cache.prune_other_trees(tmp_path, current, keep=2)
    assert sorted(p.name for p in removed) == sorted(names[2:5])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([names[0], names[1], current, "not-a-hash"])
    assert _cache.prune_other_trees(tmp_path, current, keep=2) == []
