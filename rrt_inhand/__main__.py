"""``python -m rrt_inhand`` = the ``rrt-inhand`` command."""

from .cli import entry

entry()
