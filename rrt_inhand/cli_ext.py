"""Registry of the sub-commands that live outside :mod:`rrt_inhand.cli` (kept import-light:
each registers its parser and imports its heavy module only when run)."""

from __future__ import annotations

from .cli_viz import register_figure, register_view

EXTENSIONS: list = []

# figure, view (viz is imported inside the command functions only)
EXTENSIONS += [register_figure, register_view]


# modes: feasible contact modes at one configuration (contact_modes.enumerate)
def register_modes(sub) -> None:
    from .modes_cmd import register_modes as _register

    _register(sub)


EXTENSIONS += [register_modes]
