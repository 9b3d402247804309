"""Where numba's on-disk cache of our compiled functions lives: one directory per hash of all our sources.

numba checks a cached function against its own file only (modification time and size), so a kernel that calls
into another file keeps running the old machine code after that file changes: with a warm cache a sign flipped in
``dynamics/lanes.py`` reached the plant tests but not the vector env, whose kernels were loaded from their cache.
Here every compiled function of ``fin_env`` and ``baselines`` is cached under

    <cache root>/<source hash>/<package folder>/

where the source hash covers the bytes of every ``.py`` file of both packages (and the numba version): any edit
anywhere moves every function to a fresh, empty directory, and entries of another source tree (another checkout,
an older install) are never read, because they sit under another hash. Processes of one tree (a process pool,
``SubprocVecEnv`` or Ray workers on the same machine) compute the same hash and share the directory; numba writes
each entry to a temporary file and renames it, so concurrent writers are safe.

The cache root is ``$NUMBA_CACHE_DIR`` when set, else ``fin_env/__pycache__/numba`` in the installed tree (removed
by ``make clean`` with the other ``__pycache__`` folders), else, when that is not writable, a ``fin-env-numba``
folder under ``$XDG_CACHE_HOME`` (``~/.cache``). Functions of other packages keep numba's own locators. The in-tree
root keeps the folders of the ``KEEP_OTHER_TREES`` newest other hashes besides this tree's and removes older ones
when a new one starts (``prune_other_trees``); a root named by ``$NUMBA_CACHE_DIR`` is never pruned.

**Compiled ahead of time.** ``fin-env compile`` (run by ``make install``; ``agents.prebuild``) compiles the kernels
that the envs, the native vector env, the controller and the paper table use into ``fin_env/_prebuilt/<source hash>``
inside the installed package. A process whose cache directory has not been seeded yet copies those entries into it
before its first compile (once per cache directory; entries it already has are kept), so a new cache (a CI run, a
``SubprocVecEnv`` or Ray worker with its own ``NUMBA_CACHE_DIR``, a user's first step) starts with machine code
instead of compiling it. The prebuilt entries are keyed like any other: a tree whose sources differ has another hash
and never reads them, and numba itself recompiles an entry built for another CPU. ``FIN_ENV_PREBUILT=0`` ignores
them (``fin-env bench --cold`` uses it to time the compile from nothing).
"""

from __future__ import annotations

import functools
import glob
import hashlib
import os
import shutil
from pathlib import Path
from typing import Any

__all__ = [
    "PREBUILT_ROOT",
    "SOURCE_ROOTS",
    "cache_dir",
    "install_cache_locator",
    "prebuilt_dir",
    "prune_other_trees",
    "seed_from_prebuilt",
    "source_hash",
]

_TREE = Path(__file__).resolve().parent.parent
SOURCE_ROOTS = tuple(p for p in (_TREE / "fin_env", _TREE / "baselines") if p.is_dir())
PREBUILT_ROOT = _TREE / "fin_env" / "_prebuilt"  # written by ``fin-env compile``; read-only at run time
_SEEDED = ".seeded"  # marker: this cache directory has taken the prebuilt entries (or there were none to take)


def source_hash(roots: tuple[Path, ...] = SOURCE_ROOTS, salt: str = "") -> str:
    """SHA-256 (first 16 hex digits) over the relative path and bytes of every ``.py`` file under ``roots``."""
    digest = hashlib.sha256(salt.encode())
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root.parent)).encode() + b"\0")
            digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


@functools.cache
def _this_tree_hash() -> str:
    import numba

    return source_hash(SOURCE_ROOTS, salt=f"numba {numba.__version__}")


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.touch()
        probe.unlink()
    except OSError:
        return False
    return True


@functools.cache
def _cache_root() -> Path:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    in_tree = _TREE / "fin_env" / "__pycache__" / "numba"
    if _writable(in_tree):
        return in_tree
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "fin-env-numba"


def cache_dir() -> Path:
    """This tree's cache directory: ``<cache root>/<source hash>``."""
    return _cache_root() / _this_tree_hash()


def prebuilt_dir() -> Path:
    """Where ``fin-env compile`` puts this tree's machine code: ``PREBUILT_ROOT / <source hash>``."""
    return PREBUILT_ROOT / _this_tree_hash()


def seed_from_prebuilt(target: Path | None = None, source: Path | None = None) -> int:
    """Copy prebuilt entries from ``source`` (default ``prebuilt_dir()``) into ``target`` (default ``cache_dir()``).

    A function's entries (its index ``.nbi`` and data ``.nbc`` files) are copied only where ``target`` has no index
    for that function, so nothing compiled or loaded there before is replaced. Each file goes to a temporary name
    first and is renamed into place, the data before the index that names it (processes that seed the same
    directory at once each write whole files). A marker file then keeps ``target`` from being seeded again.

    Returns:
        How many functions' entries were copied (0 when ``source`` does not exist or ``target`` was seeded before).
    """
    target = cache_dir() if target is None else target
    source = prebuilt_dir() if source is None else source
    if not source.is_dir() or (target / _SEEDED).exists():
        return 0
    copied = 0
    for index in sorted(source.rglob("*.nbi")):
        folder = target / index.parent.relative_to(source)
        if (folder / index.name).exists():
            continue
        stem = index.name[: -len(".nbi")]
        try:
            folder.mkdir(parents=True, exist_ok=True)
            for entry in [*index.parent.glob(f"{glob.escape(stem)}.*.nbc"), index]:
                partial = folder / f".{entry.name}.{os.getpid()}.tmp"
                shutil.copyfile(entry, partial)
                os.replace(partial, folder / entry.name)
        except OSError:  # the prebuilt folder replaced under us (fin-env compile running): compile that one instead
            continue
        copied += 1
    try:
        target.mkdir(parents=True, exist_ok=True)
        (target / _SEEDED).touch()
    except OSError:
        pass
    return copied


KEEP_OTHER_TREES = 3  # the in-tree cache keeps this many folders of other source hashes (the newest), besides ours


def prune_other_trees(root: Path, current: str, keep: int = KEEP_OTHER_TREES) -> list[Path]:
    """Remove the hash folders of ``root`` other than ``current`` and the ``keep`` most recently created ones.

    Every edit of the sources starts a new folder (about 20 MB once the tests have run); this keeps the in-tree
    cache from growing with each one. Folders another process is still using (a run started before an edit) lose
    their files at worst, and that process compiles what it has not loaded yet. Errors are ignored.

    Returns:
        The folders removed.
    """
    try:
        others = [p for p in root.iterdir() if p.is_dir() and p.name != current and len(p.name) == 16]
        others.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return []
    removed = others[keep:]
    for folder in removed:
        shutil.rmtree(folder, ignore_errors=True)
    return removed


def _ours(py_file: str) -> Path | None:
    """``py_file`` relative to the tree when it lies in one of ``SOURCE_ROOTS``, else None."""
    path = Path(py_file).resolve()
    for root in SOURCE_ROOTS:
        if path.is_relative_to(root):
            return path.relative_to(_TREE)
    return None


def install_cache_locator() -> None:
    """Put the per-source-hash locator first in numba's list (once; a user's ``NUMBA_CACHE_LOCATOR_CLASSES`` wins)."""
    from numba.core import caching

    classes: list[Any] = caching.CacheImpl._locator_classes
    if any(getattr(c, "_fin_env", False) for c in classes):
        return

    class SourceHashCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
        """Our functions under ``cache_dir() / <their folder>``; others are left to numba's locators."""

        _fin_env = True

        def __init__(self, py_func: Any, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            relative = _ours(py_file)
            assert relative is not None
            self._cache_path = str(cache_dir() / relative.parent)

        def get_cache_path(self) -> str:
            return self._cache_path

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if _ours(py_file) is None:
                return None
            return super().from_function(py_func, py_file)

    classes.insert(0, SourceHashCacheLocator)
    root, fresh = _cache_root(), not (cache_dir() / _SEEDED).exists()
    if fresh and root == _TREE / "fin_env" / "__pycache__" / "numba":  # never in a cache directory a user chose
        prune_other_trees(root, _this_tree_hash())
    if os.environ.get("FIN_ENV_PREBUILT", "1") not in ("0", "false", "no") and _writable(cache_dir()):
        seed_from_prebuilt()
