"""Which backend runs the mechanics kernels (:mod:`contact_modes._kernel`,
:mod:`contact_modes.sound`): the compiled C library, numba, or plain Python.

``CONTACT_MODES_JIT`` chooses:

- ``native`` (the default): the C ports built by ``pip install`` (:mod:`contact_modes.native`).
  Nothing compiles at run time. When this install has no built library (a build without a C
  compiler), numba runs instead, as with ``numba``.
- ``auto``: the same as ``native`` (the name earlier versions used).
- ``numba`` (or ``now``): numba's JIT, cached on disk (``__pycache__`` beside the source, or
  numba's user cache dir when that is read-only), compiled on the first call.
- ``off``: never compile: pure Python, the same results, much slower.

When numba has to compile (no built library, a cold numba cache) and ``CONTACT_MODES_ANNOUNCE=1``
(which the ``rrt-inhand`` command line sets), that is announced once on stderr, "compiling
mechanics kernels, first run only", since it then takes about two minutes.

All three give the same bits (``tests/test_native.py``, ``tests/test_cold_start.py``).
"""

from __future__ import annotations

import os
import sys

ENV = "CONTACT_MODES_JIT"
ANNOUNCE_ENV = "CONTACT_MODES_ANNOUNCE"
NOTICE = ("contact_modes: compiling mechanics kernels, first run only (about two minutes; they are "
          "cached on disk for the next runs)")
MODES = ("native", "auto", "numba", "now", "off")
_ANNOUNCED = [False]
_BACKEND: list[str] = []


def backend() -> str:
    """The backend of this process: ``"native"``, ``"numba"`` or ``"python"`` (chosen once)."""
    if not _BACKEND:
        mode = os.environ.get(ENV, "native")
        if mode not in MODES:
            from .errors import BackendError

            raise BackendError(f"{ENV}={mode!r}: expected one of {', '.join(MODES)}")
        chosen = "python"
        if mode in ("native", "auto"):
            from . import native

            if native.available(sound=True):
                chosen = "native"
        if chosen == "python" and mode != "off" and _numba_importable():
            chosen = "numba"
        _BACKEND.append(chosen)
    return _BACKEND[0]


def _numba_importable() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def install(g: dict, names: tuple[str, ...], native_names: tuple[str, ...]) -> None:
    """Replace the kernels in the module namespace ``g``: ``native_names`` by the C library's
    wrappers, or all of ``names`` by their numba versions, as :func:`backend` says."""
    chosen = backend()
    if chosen == "python":
        return
    if chosen == "native":
        from . import native

        g.update({name: getattr(native, name) for name in native_names})
        return
    import numba

    announce = os.environ.get(ANNOUNCE_ENV) == "1"
    jit = numba.njit(cache=True, fastmath=False)
    compiled = {name: jit(g[name]) for name in names}
    # kernels called only from other kernels have no cache entry of their own: the cache is
    # cold when none of the module's kernels has one
    if announce and not _ANNOUNCED[0] and not any(_cached(compiled[n]) for n in names):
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
