"""Argument types and checks shared by the sub-commands (import-light: argparse only).

Every option is validated by the parser itself: a bad value is one line on stderr and exit 2,
before any work is done or any file is written.
"""

from __future__ import annotations

import argparse
import math
import os
import stat
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

from rrt_inhand.errors import UsageError

EXIT_OK, EXIT_ERROR, EXIT_INPUT, EXIT_NO_PLAN, EXIT_ROBOT, EXIT_MODE_BROKEN = 0, 1, 2, 3, 4, 5
EXIT_NOT_CERTIFIED, EXIT_TASK_MISSED = 3, 6

# bounds of the numeric options (README, "Bad input")
MAX_ABS_ANGLE_DEG = 360.0
MAX_TIME_LIMIT_S = 86_400.0
MAX_ITERATIONS = 10_000_000
MAX_RATE_HZ = 2000.0
MAX_SPEED = 1.0  # m/s
MAX_ACCEL = 10.0  # m/s^2
MAX_LENGTH = 10.0  # m


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message: str):
        print(f"rrt-inhand: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_INPUT)


def _number(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return v


def bounded(lo: float, hi: float, *, lo_open: bool = False, what: str = "") -> Callable[[str], float]:
    """A float option type in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""

    def parse(text: str) -> float:
        v = _number(text)
        if v > hi or v < lo or (lo_open and v == lo):
            left = "(" if lo_open else "["
            raise argparse.ArgumentTypeError(f"{text} is outside {left}{lo:g}, {hi:g}]{what}")
        return v

    parse.__name__ = "number"
    return parse


def integer(lo: int, hi: int) -> Callable[[str], int]:
    """An int option type in ``[lo, hi]``."""

    def parse(text: str) -> int:
        try:
            v = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{text} is outside [{lo}, {hi}]")
        return v

    parse.__name__ = "integer"
    return parse


angle_deg = bounded(-MAX_ABS_ANGLE_DEG, MAX_ABS_ANGLE_DEG, what=" deg")
length_m = bounded(-MAX_LENGTH, MAX_LENGTH, what=" m")
seed = integer(0, 2**32 - 1)


def add_state_options(s: argparse.ArgumentParser) -> None:
    """``--angle-deg A`` and ``--grasp X Y`` of the one-state queries."""
    s.add_argument("--angle-deg", type=angle_deg, default=None,
                   help="object angle (deg; default: the task's start angle)")
    s.add_argument("--grasp", type=length_m, nargs=2, metavar=("X", "Y"), default=None,
                   help="in-hand grasp centre, object frame (m; default: the scenario's)")


ROBUST_METHODS = ("sound", "vertex", "box")
DEFAULT_ROBUST = "sound"


def add_robust_method(s: argparse.ArgumentParser) -> None:
    s.add_argument("--robust-method", choices=ROBUST_METHODS, default=DEFAULT_ROBUST,
                   help="robust cone: sound = the certified worst case over the whole "
                        "uncertainty box (default); vertex = the paper's vertex rule (eq. 13, not "
                        "sound, for comparison); box = grid plus optimiser")


def output_path(*suffixes: str) -> Callable[[str], Path]:
    """An output file option: the suffix must be one of ``suffixes`` and the path, if it
    exists, a regular file (never a directory, device or FIFO: those are not replaced)."""

    def parse(text: str) -> Path:
        p = Path(text)
        if p.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(
                f"{text!r}: expected a file name ending in {' or '.join(suffixes)}")
        check_output_target(p)
        return p

    parse.__name__ = "file"
    return parse


def check_output_target(p: Path) -> None:
    """Raise :class:`argparse.ArgumentTypeError` unless ``p`` may be (re)written."""
    try:
        st = os.stat(p)
    except FileNotFoundError:
        parent = p.parent
        if parent.exists() and not parent.is_dir():
            raise argparse.ArgumentTypeError(f"{str(p)!r}: {str(parent)!r} is not a directory") from None
        return
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{str(p)!r}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise argparse.ArgumentTypeError(f"{str(p)!r} exists and is not a regular file; "
                                         "refusing to replace it")


def check_distinct(outputs: Iterable[Path | None], inputs: Iterable[str | Path | None]) -> None:
    """Refuse an output that is an input file or another output (same file on disk)."""
    seen: list[Path] = []
    ins = [Path(i) for i in inputs if i is not None and Path(i).is_file()]
    for o in outputs:
        if o is None:
            continue
        for i in ins:
            if o.exists() and os.path.samefile(o, i):
                raise UsageError(f"{str(o)!r} is an input file; refusing to overwrite it")
        if any(o.resolve() == s.resolve() for s in seen):
            raise UsageError(f"{str(o)!r} is named twice as an output")
        seen.append(o)


def progress(label: str) -> Callable[..., None]:
    """A stderr progress callback ``cb(i, n, detail="", force=False)``: redrawn in place on a
    terminal, about ten lines otherwise. ``n <= 0`` means no known total (a search bounded by
    time): ``label: i  detail``, at most one line a second off a terminal unless ``force`` (an
    event such as a solution found); ``i == n > 0`` is the end."""
    import time

    tty = sys.stderr.isatty()
    last = [-1, -math.inf]

    def cb(i: int, n: int, detail: str = "", force: bool = False) -> None:
        done = 0 < n <= i
        text = f"{label}: {i}/{n}" if n > 0 else f"{label}: {i}"
        text += f"  {detail}" if detail else ""
        if tty:
            print(f"\r\033[K{text}", end="\n" if done else "", file=sys.stderr, flush=True)
            return
        if n <= 0:
            now = time.monotonic()
            if force or now - last[1] >= 1.0:
                last[1] = now
                print(text, file=sys.stderr, flush=True)
            return
        step = max(1, n // 10)
        if i == n or i // step != last[0]:
            last[0] = i // step
            print(text, file=sys.stderr, flush=True)

    return cb
