"""Numba JIT for the mechanics kernels (:mod:`contact_modes._kernel`) with a cold start that does
not block.

Compiled kernels are cached on disk (numba ``cache=True``: ``__pycache__`` beside the source, or
numba's user cache dir when that is read-only), so they compile once per install. While the
cache is cold (the first run after an install or an upgrade) the process does not wait ~7 s
for the compiler: it runs the same kernels in pure Python (the same floating-point operations
in the same order, so the same results: ``tests/test_cold_start.py``), and one background
process compiles exactly the kernel signatures this process calls into the cache; each kernel
switches to its compiled version as soon as the background process has it. That is announced
once on stderr ("compiling mechanics kernels, first run only"). The background process ends by
itself when its queue is done and this process has finished.

``CONTACT_MODES_JIT=now`` compiles in this process instead (the old behaviour, silent: the test
suite uses it), ``=off`` never compiles (pure Python).
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import time

ENV = "CONTACT_MODES_JIT"
NOTICE = ("contact_modes: compiling mechanics kernels, first run only (in the background; "
          "until they are ready this run uses the slower pure-Python kernels)")
_POLL_S = 0.25  # how often a cold process looks for finished kernels


def install(g: dict, names: tuple[str, ...]) -> None:
    """Replace the functions ``names`` in the module namespace ``g`` by their numba versions
    (cached ones at once, cold ones once compiled in the background)."""
    try:
        import numba
    except ImportError:  # pure-Python fallback: same results, slower
        return
    mode = os.environ.get(ENV, "auto")
    if mode == "off":
        return
    jit = numba.njit(cache=True, fastmath=False)
    compiled = {name: jit(g[name]) for name in names}
    cold = [] if mode == "now" else [n for n in names if not _cached(compiled[n])]
    for name in names:
        if name not in cold:
            g[name] = compiled[name]
    if cold:
        _Cold(g, {n: g[n] for n in cold}, compiled).install()


def _cached(dispatcher) -> bool:
    """Whether numba's on-disk cache holds a fresh entry for ``dispatcher`` (numba internals:
    when they cannot be read, say yes, i.e. compile in process as numba does)."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - unknown numba internals: fall back to numba's own way
        return True


def _argkey(a) -> tuple:
    """What numba dispatches on (cheaply): array dtype, rank, layout, writability; else type."""
    flags = getattr(a, "flags", None)
    if flags is None:
        return (type(a).__name__,)
    return (a.dtype.str, a.ndim, flags.c_contiguous, flags.writeable)


class _Cold:
    """Pure-Python kernels that record the signatures they are called with (outermost calls
    only: inner kernels compile with their callers), send them to one background compiler and
    switch to the compiled kernels once it acknowledges them."""

    def __init__(self, g: dict, python: dict, compiled: dict) -> None:
        self.g = g
        self.python = python
        self.compiled = compiled
        self.depth = 0
        self.keys: dict[str, tuple] = {}  # repr -> (name, argkeys), sent, not yet acknowledged
        self.sent: set[str] = set()
        self.waiting: dict[str, int] = {}  # name -> keys sent and not acknowledged
        self.worker: subprocess.Popen | None = None
        self.failed = False
        self.next_poll = 0.0
        self.buffer = b""

    def install(self) -> None:
        for name, f in self.python.items():
            self.g[name] = self._wrap(name, f)

    def _wrap(self, name: str, f):
        def kernel(*args):
            if self.depth == 0 and not self.failed:
                self._outer(name, args)
            self.depth += 1
            try:
                return f(*args)
            finally:
                self.depth -= 1

        kernel.__name__ = kernel.__qualname__ = name
        kernel.__doc__ = f.__doc__
        kernel.py_func = f
        return kernel

    def _outer(self, name: str, args: tuple) -> None:
        key = (name, tuple(_argkey(a) for a in args))
        r = repr(key)
        if r not in self.sent and self.g.get(name) is not self.compiled[name]:
            self.sent.add(r)
            self.keys[r] = key
            self.waiting[name] = self.waiting.get(name, 0) + 1
            self._send(key, args)
        now = time.monotonic()
        if self.worker is not None and now >= self.next_poll:
            self.next_poll = now + _POLL_S
            self._poll()

    def _start(self) -> None:
        print(NOTICE, file=sys.stderr, flush=True)
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env = dict(os.environ)
        env[ENV] = "now"
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self.worker = subprocess.Popen(
            [sys.executable, "-c", "from contact_modes import _jit; _jit.worker()"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            env=env, cwd=root, start_new_session=True)  # cwd: this contact_modes comes first
        os.set_blocking(self.worker.stdout.fileno(), False)

    def _send(self, key: tuple, args: tuple) -> None:
        try:
            if self.worker is None:
                self._start()
            data = pickle.dumps((key, args), protocol=pickle.HIGHEST_PROTOCOL)
            self.worker.stdin.write(len(data).to_bytes(8, "little") + data)
            self.worker.stdin.flush()
        except (OSError, ValueError, pickle.PicklingError):
            self.failed = True  # stay in pure Python; numba compiles on a later run

    def _poll(self) -> None:
        try:
            chunk = os.read(self.worker.stdout.fileno(), 65536)
        except BlockingIOError:
            return
        except OSError:
            chunk = b""
        if not chunk:  # the compiler ended early: keep pure Python
            self.failed = True
            return
        self.buffer += chunk
        *lines, self.buffer = self.buffer.split(b"\n")
        for line in lines:
            key = self.keys.pop(line.decode(), None)
            if key is None:
                continue
            name = key[0]
            self.waiting[name] -= 1
            if self.waiting[name] == 0:
                self.g[name] = self.compiled[name]
        if len(self.python) == sum(self.g[n] is self.compiled[n] for n in self.python):
            self.worker.stdin.close()  # all compiled: let the compiler end


def worker() -> None:
    """The background compiler: read ``(key, args)`` records from stdin, call the compiled
    kernel once with the args (numba compiles and caches it), acknowledge ``repr(key)`` on
    stdout; end at end of input."""
    from contact_modes import _kernel as K

    inp, out = sys.stdin.buffer, sys.stdout.buffer
    while True:
        head = inp.read(8)
        if len(head) < 8:
            return
        key, args = pickle.loads(inp.read(int.from_bytes(head, "little")))
        try:
            getattr(K, key[0])(*args)
        except Exception:  # noqa: BLE001, S110 - a kernel refusing the args still compiled
            pass
        if out is not None:
            try:
                out.write(repr(key).encode() + b"\n")
                out.flush()
            except OSError:  # the planning process has ended: keep compiling for the next run
                out = None
