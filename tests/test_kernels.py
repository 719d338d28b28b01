"""The arena's numba kernels (envs/kernels.py): compiled once, in the learner process, said while it
happens, and loaded from the cache afterwards."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from envs.kernels import COMPILE_NOTE, compile_kernels, kernels_are_cached

ROOT = Path(__file__).resolve().parents[1]


def test_once_compiled_the_kernels_are_cached_and_nothing_compiles_again():
    compile_kernels()
    assert kernels_are_cached()
    counts = []
    compile_kernels(counts.append)
    assert counts == []


@pytest.mark.slow
def test_a_fresh_install_says_it_is_compiling_then_later_runs_do_not(tmp_path):
    """A copy of the sources has no cache: its first run says so (about half a minute on 2 cores)."""
    for package in ("envs", "models", "league", "conf"):
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))

    def run(name: str) -> str:
        result = subprocess.run([sys.executable, "-m", "league.run", "+experiment=smoke", "model=small",
                                 "collector.total_frames=256", f"hydra.run.dir={tmp_path / name}"], cwd=tmp_path,
                                env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(tmp_path), "OMP_NUM_THREADS": "1"},
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=600)
        assert result.returncode == 0, result.stdout[-3000:]
        return result.stdout

    first = run("first")
    assert COMPILE_NOTE in first and "compiled the arena's kernels in" in first
    assert first.index("compiled the arena's kernels in") < first.index("update 1,")  # before training starts
    second = run("second")
    assert COMPILE_NOTE not in second and "done: 256 frames" in second
