"""``python -m rrt_inhand`` = the ``rrt-inhand`` command."""

from rrt_inhand.cli import entry

entry()
