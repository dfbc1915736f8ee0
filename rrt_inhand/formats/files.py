"""Reading and writing the project's files safely.

Inputs: regular files only (never a FIFO, device or directory, which could block or be
endless), at most :data:`MAX_FILE_BYTES`, UTF-8. Outputs: written to a temporary file in the
same folder and renamed over the target, and only over a regular file (or a new name), so a
failed write never leaves half a file and never replaces a device, a FIFO or a directory.
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

MAX_FILE_BYTES = 10 * 1024 * 1024
MAX_NESTING = 32  # JSON/TOML nesting depth the formats accept


def read_text_file(path: str | Path, what: str, error: Callable[[str], Exception]) -> str:
    """The text of a regular UTF-8 file of at most 10 MB; ``error(message)`` is raised
    otherwise (the message names the file and what is wrong)."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise error(f"{p}: no such {what} file") from None
    except OSError as exc:
        raise error(f"{p}: cannot read the {what} file ({exc.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{p}: is a directory, expected a {what} file")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{p}: not a regular file (a FIFO, socket or device), expected a {what} file")
    if st.st_size > MAX_FILE_BYTES:
        raise error(f"{p}: {st.st_size} bytes, a {what} file is at most {MAX_FILE_BYTES} bytes")
    try:
        with open(p, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise error(f"{p}: cannot read the {what} file ({exc.strerror})") from None
    if len(data) > MAX_FILE_BYTES:
        raise error(f"{p}: a {what} file is at most {MAX_FILE_BYTES} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{p}: not UTF-8 text, expected a {what} file") from None


def nesting_depth(value: object, limit: int = MAX_NESTING) -> int:
    """Nesting depth of lists/dicts in ``value`` (stops counting past ``limit``)."""
    depth, level = 0, [value]
    while level and depth <= limit:
        nxt = []
        for v in level:
            if isinstance(v, dict):
                nxt.extend(v.values())
            elif isinstance(v, list):
                nxt.extend(v)
        if not nxt:
            break
        depth += 1
        level = nxt
    return depth


def read_json_file(path: str | Path, what: str, error: Callable[[str], Exception]):
    """The JSON value of a file (see :func:`read_text_file`); NaN/Infinity are refused."""
    text = read_text_file(path, what, error)

    def no_constants(name: str):
        raise ValueError(f"{name} is not a number JSON allows")

    try:
        value = json.loads(text, parse_constant=no_constants)
    except (json.JSONDecodeError, ValueError, RecursionError) as exc:
        raise error(f"{path}: not valid JSON ({exc})") from None
    if nesting_depth(value) > MAX_NESTING:
        raise error(f"{path}: nested deeper than {MAX_NESTING} levels")
    return value


def check_writable(path: str | Path) -> Path:
    """Raise :class:`OSError`-free ``ValueError`` unless ``path`` is new or a regular file."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        return p
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{p} exists and is not a regular file; refusing to replace it")
    return p


def atomic_write(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and rename (never a half-written file).

    Only a new name or an existing regular file is replaced (``ValueError`` otherwise).
    """
    p = check_writable(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file normal permissions
        check_writable(p)  # the target may have changed while we wrote
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
