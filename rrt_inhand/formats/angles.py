"""One normalisation for every printed cone: ``cone``, ``modes``, ``show`` and the figures.

A cone is printed as ``[lo, hi]`` in degrees with ``lo`` in ``(-180, 180]`` and ``hi = lo +
width`` (so ``hi`` may exceed 180), the convention of the cone JSON (``docs/formats.md``,
MECHANICS.md section 5). Rounding happens before the normalisation, so a ``lo`` that rounds to
-180 is printed as 180. A direction is printed within 180 deg of its cone's middle, so one
inside the cone lies between the printed edges.
"""

from __future__ import annotations

import math

__all__ = ["cone_deg", "direction_deg"]


def cone_deg(lo: float, hi: float, digits: int = 6) -> tuple[float, float]:
    """``[lo, hi]`` (rad) as degrees, ``lo`` in ``(-180, 180]``, ``hi = lo + width``, rounded."""
    width = round(math.degrees(hi - lo), digits)
    a = round(math.degrees(lo), digits)
    a = math.fmod(a, 360.0)
    if a <= -180.0:
        a += 360.0
    elif a > 180.0:
        a -= 360.0
    a = round(a, digits) + 0.0  # no "-0.0"
    return a, round(a + width, digits)


def direction_deg(theta: float, lo_deg: float, hi_deg: float) -> float:
    """Direction ``theta`` (rad) in degrees, within 180 deg of the middle of the cone
    ``[lo_deg, hi_deg]`` printed by :func:`cone_deg`: a direction inside the cone (or on an
    edge, up to rounding) is printed between the printed edges."""
    mid = 0.5 * (lo_deg + hi_deg)
    return mid + (math.degrees(theta) - mid + 180.0) % 360.0 - 180.0
