"""Numba JIT for the mechanics kernels (:mod:`contact_modes._kernel`, :mod:`contact_modes.sound`).

Compiled kernels are cached on disk (numba ``cache=True``: ``__pycache__`` beside the source, or
numba's user cache dir when that is read-only), so they compile once per install; numba compiles
each kernel on its first call.

``CONTACT_MODES_JIT`` chooses: ``now`` (the library default: numba's own way, silent),
``auto`` (what the ``rrt-inhand`` command line sets: the same, but a cold cache is announced
once on stderr, "compiling mechanics kernels, first run only", since the first run after an
install then spends about a minute compiling), ``off`` (never compile: pure Python, the same
results, slower; ``tests/test_cold_start.py``).

A background compiler (pure-Python kernels while another process compiles) was tried: the sound
cone's kernels call the other kernels, so they cannot compile until those are compiled, and the
pure-Python sound cone costs up to 12 s for one S2 state. So the cold cache compiles in process.
"""

from __future__ import annotations

import os
import sys

ENV = "CONTACT_MODES_JIT"
NOTICE = ("contact_modes: compiling mechanics kernels, first run only (about a minute; they are "
          "cached on disk for the next runs)")
_ANNOUNCED = [False]


def install(g: dict, names: tuple[str, ...]) -> None:
    """Replace the functions ``names`` in the module namespace ``g`` by their numba versions."""
    try:
        import numba
    except ImportError:  # pure-Python fallback: same results, slower
        return
    mode = os.environ.get(ENV, "now")
    if mode == "off":
        return
    jit = numba.njit(cache=True, fastmath=False)
    compiled = {name: jit(g[name]) for name in names}
    # kernels called only from other kernels have no cache entry of their own: the cache is
    # cold when none of the module's kernels has one
    if mode == "auto" and not _ANNOUNCED[0] and not any(_cached(compiled[n]) for n in names):
        _ANNOUNCED[0] = True
        print(NOTICE, file=sys.stderr, flush=True)
    g.update(compiled)


def _cached(dispatcher) -> bool:
    """Whether numba's on-disk cache holds an entry for ``dispatcher`` (numba internals: when
    they cannot be read, say yes and announce nothing)."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - unknown numba internals
        return True
