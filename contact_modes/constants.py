"""The project's constants, in one place (SI units; conventions in docs/conventions.md)."""

from __future__ import annotations

import math

GRAVITY = 9.81
"""Gravitational acceleration (m/s^2), along -y of the world."""

TWO_PI = 2.0 * math.pi

DEG = math.pi / 180.0
"""One degree (rad)."""

MAX_STEP = DEG
"""The largest rotation of one exported plan step (rad): the plan format's 1 deg step."""
