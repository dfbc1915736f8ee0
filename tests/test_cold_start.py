"""Cold start (issue 14) and the three kernel backends: the C library built at install (the
default: nothing compiles at run time), numba (compiles on a cold cache, announced on stderr by
the command line) and pure Python. All three give the same bytes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from contact_modes import native
from contact_modes._jit import NOTICE

ROOT = Path(__file__).resolve().parents[1]

needs_native = pytest.mark.skipif(not native.available(sound=True),
                                  reason="the C kernels are not built in this install")


def _plan(tmp_path: Path, name: str, tag: str, **env) -> subprocess.CompletedProcess:
    out = tmp_path / f"{name}-{tag}.json"
    r = subprocess.run([sys.executable, "-m", "rrt_inhand", "plan", name, "--out", str(out),
                        "--tree", str(tmp_path / f"{name}-{tag}-tree.json"), "--seed", "3",
                        "--time-limit", "120"],
                       cwd=ROOT, env={**os.environ, **env}, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr
    return r


@needs_native
@pytest.mark.parametrize("name", ["s1-single-pivot", "m2-edge-pivot-onto-table"])
def test_all_backends_give_the_same_bytes(tmp_path, name):
    """The same plan and tree files from the C kernels, numba and pure Python, for a vertex
    contact with an uncertainty box (S1: sound cones) and a corner contact (m2)."""
    for tag in ("native", "numba", "off"):
        _plan(tmp_path, name, tag, CONTACT_MODES_JIT=tag)
    for suffix in (".json", "-tree.json"):
        a = (tmp_path / f"{name}-native{suffix}").read_bytes()
        assert len(a) > 1000
        for tag in ("numba", "off"):
            assert (tmp_path / f"{name}-{tag}{suffix}").read_bytes() == a, (tag, suffix)


def _index_files(cache: Path) -> set[str]:
    return {p.name for p in cache.rglob("*.nbi")}


@needs_native
def test_native_backend_compiles_nothing(tmp_path):
    """The default backend: no notice and not one numba cache entry written on a cold cache."""
    cache = tmp_path / "numba-cache"
    r = _plan(tmp_path, "s1-single-pivot", "native", NUMBA_CACHE_DIR=str(cache),
              CONTACT_MODES_JIT="native")
    assert NOTICE not in r.stderr
    assert _index_files(cache) == set()


def test_numba_cold_cache_announced_once_then_warm(tmp_path):
    cache = tmp_path / "numba-cache"
    cold = _plan(tmp_path, "s1-single-pivot", "cold", NUMBA_CACHE_DIR=str(cache),
                 CONTACT_MODES_JIT="numba")
    assert cold.stderr.count(NOTICE) == 1
    assert "compiling mechanics kernels, first run only" in NOTICE
    names = _index_files(cache)
    assert any(n.startswith("_kernel.robust_batch") for n in names)
    assert any(n.startswith("sound.sound_batch") for n in names)
    warm = _plan(tmp_path, "s1-single-pivot", "warm", NUMBA_CACHE_DIR=str(cache),
                 CONTACT_MODES_JIT="numba")
    assert NOTICE not in warm.stderr
    a = (tmp_path / "s1-single-pivot-cold.json").read_bytes()
    assert a == (tmp_path / "s1-single-pivot-warm.json").read_bytes()


def test_unknown_backend_is_a_clear_error():
    msg = "CONTACT_MODES_JIT='fast': expected one of native, auto, numba, now, off"
    env = {**os.environ, "CONTACT_MODES_JIT": "fast"}
    r = subprocess.run([sys.executable, "-c", "import contact_modes"], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert f"BackendError: {msg}" in r.stderr
    # the command line: one line and the bad-input exit code, no traceback
    r = subprocess.run([sys.executable, "-m", "rrt_inhand", "cone", "s1-single-pivot",
                        "--angle-deg", "60"], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=120)
    assert (r.returncode, r.stderr) == (2, f"rrt-inhand: error: {msg}\n")


def test_plan_does_not_import_scipy_optimize(tmp_path):
    """Only the comparison method ``box`` and a guard that fires need scipy.optimize (0.45-0.58 s
    to import, measured): a plain S1 plan and its certificate run without it."""
    code = ("import sys\n"
            "from rrt_inhand.cli import main\n"
            f"rc = main(['plan', 's1-single-pivot', '--out', {str(tmp_path / 'p.json')!r}])\n"
            "assert rc == 0, rc\n"
            "assert 'scipy.optimize' not in sys.modules\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads((tmp_path / "p.json").read_text())["stats"]["certified"] is True
