"""``fin-env compile``: the machine code of a workload, kept under the tree's source hash for new caches to load."""

from __future__ import annotations

from pathlib import Path

import pytest

from fin_env import _cache
from fin_env._compile import JIT_ENABLED

_TINY = {
    "tiny": "from fin_env.sensing.sensors import accelerometer_sample\naccelerometer_sample(0.1, 0.0, 0.0196, 1.0)\n",
}


@pytest.mark.skipif(not JIT_ENABLED, reason="nothing is compiled in the Python reference")
def test_prebuild_keeps_a_workloads_machine_code_under_the_source_hash_and_drops_older_builds(tmp_path: Path) -> None:
    from agents.prebuild import prebuild

    root = tmp_path / "prebuilt"
    (root / "0123456789abcdef").mkdir(parents=True)  # another tree's build: removed
    lines: list[str] = []
    built = prebuild(jobs=1, progress=lines.append, workloads=_TINY, root=root)
    assert [p.name for p in root.iterdir()] == [_cache.prebuilt_dir().name] == [built["source_hash"]]
    indexes = sorted(p.name for p in (root / built["source_hash"]).rglob("*.nbi"))
    assert built["functions"] == len(indexes) == 1 and indexes[0].startswith("sensors.accelerometer_sample-")
    assert built["bytes"] > 0 and set(built["workload_s"]) == {"tiny"} and len(lines) == 1


def test_prebuild_rejects_a_failing_workload_and_bad_jobs(tmp_path: Path) -> None:
    from agents.prebuild import prebuild

    with pytest.raises(ValueError, match="jobs = 0"):
        prebuild(jobs=0, root=tmp_path)
    if JIT_ENABLED:
        with pytest.raises(RuntimeError, match="'broken' workload failed"):
            prebuild(jobs=1, workloads={"broken": "raise SystemExit(3)"}, root=tmp_path)
