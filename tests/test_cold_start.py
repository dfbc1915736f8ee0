"""Cold start (issue 14): with a cold numba cache the kernels run in pure Python while one
background process compiles them; the results are the same bytes as compiled kernels give."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from contact_modes._jit import NOTICE

pytestmark = pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs /proc")

ROOT = Path(__file__).resolve().parents[1]


def _plan(tmp_path: Path, name: str, tag: str, **env) -> subprocess.CompletedProcess:
    out = tmp_path / f"{name}-{tag}.json"
    r = subprocess.run([sys.executable, "-m", "rrt_inhand", "plan", name, "--out", str(out),
                        "--tree", str(tmp_path / f"{name}-{tag}-tree.json"), "--seed", "3",
                        "--time-limit", "120"],
                       cwd=ROOT, env={**os.environ, **env}, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return r


@pytest.mark.parametrize("name", ["s1-single-pivot", "m2-edge-pivot-onto-table"])
def test_pure_python_kernels_give_the_same_bytes_as_compiled_ones(tmp_path, name):
    """The fallback is exact: same plan and tree files with ``CONTACT_MODES_JIT=off`` (pure
    Python) and ``=now`` (numba), for a vertex contact (S1) and a corner contact (m2)."""
    _plan(tmp_path, name, "off", CONTACT_MODES_JIT="off")
    _plan(tmp_path, name, "now", CONTACT_MODES_JIT="now")
    for suffix in (".json", "-tree.json"):
        a = (tmp_path / f"{name}-off{suffix}").read_bytes()
        b = (tmp_path / f"{name}-now{suffix}").read_bytes()
        assert a == b and len(a) > 1000


def _index_files(cache: Path) -> set[str]:
    return {p.name for p in cache.rglob("*.nbi")}


def test_cold_cache_announced_once_then_warm(tmp_path):
    cache = tmp_path / "numba-cache"
    cold = _plan(tmp_path, "s1-single-pivot", "cold", NUMBA_CACHE_DIR=str(cache),
                 CONTACT_MODES_JIT="auto")
    assert cold.stderr.count(NOTICE) == 1
    assert "compiling mechanics kernels, first run only" in NOTICE
    names = _index_files(cache)
    assert any(n.startswith("_kernel.robust_batch") for n in names)
    assert any(n.startswith("sound.sound_batch") for n in names)
    warm = _plan(tmp_path, "s1-single-pivot", "warm", NUMBA_CACHE_DIR=str(cache),
                 CONTACT_MODES_JIT="auto")
    assert NOTICE not in warm.stderr
    a = (tmp_path / "s1-single-pivot-cold.json").read_bytes()
    assert a == (tmp_path / "s1-single-pivot-warm.json").read_bytes()
