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
