"""Registry of the sub-commands that live outside :mod:`rrt_inhand.cli` (kept import-light:
each registers its parser and imports its heavy module only when run)."""

from __future__ import annotations

EXTENSIONS: list = []
