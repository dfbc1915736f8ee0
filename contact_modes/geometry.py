"""Planar geometry: the grasped object, environment surfaces and corners, the grasp.

Conventions (MECHANICS.md section 1): world x right, y up, gravity -y; angles counter-clockwise
positive, radians; lengths in metres, masses in kg, forces in N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .constants import GRAVITY  # noqa: F401 - part of this module's interface
from .errors import ModelError

Vec2 = tuple[float, float]


def rot(phi: float) -> np.ndarray:
    """Rotation matrix ``R(phi)`` (2x2) taking object-frame vectors to the world."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of the planar cross product, broadcasting over leading axes."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _vec2(key: str, value: object) -> Vec2:
    try:
        x, y = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ModelError(key, value, "a pair of numbers [x, y]") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ModelError(key, value, "finite numbers")
    return (x, y)


def _positive(key: str, value: object, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ModelError(key, value, "a number") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ModelError(key, value, "a non-negative number" if allow_zero else "a positive number")
    return v


def polygon_area(vertices: np.ndarray) -> float:
    """Signed area (m^2) of a polygon; positive when counter-clockwise."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _segments_cross(p1, p2, q1, q2) -> bool:
    d1 = cross2(p2 - p1, q1 - p1)
    d2 = cross2(p2 - p1, q2 - p1)
    d3 = cross2(q2 - q1, p1 - q1)
    d4 = cross2(q2 - q1, p2 - q1)
    return bool(d1 * d2 < 0 and d3 * d4 < 0)


def is_simple_polygon(vertices: np.ndarray) -> bool:
    """True when no two non-adjacent edges of the polygon cross."""
    n = len(vertices)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # adjacent through the closing edge
            if _segments_cross(vertices[i], vertices[(i + 1) % n], vertices[j], vertices[(j + 1) % n]):
                return False
    return True


def point_in_polygon(p: np.ndarray, vertices: np.ndarray, tol: float = 0.0) -> bool:
    """True when ``p`` lies inside the CCW polygon or within ``tol`` (m) of its boundary."""
    n = len(vertices)
    inside = False
    x, y = float(p[0]), float(p[1])
    for i in range(n):
        ax, ay = vertices[i]
        bx, by = vertices[(i + 1) % n]
        if (ay > y) != (by > y):
            xc = ax + (y - ay) * (bx - ax) / (by - ay)
            if xc > x:
                inside = not inside
    if inside or tol <= 0:
        return inside
    return distance_to_polygon_boundary(p, vertices) <= tol


def distance_to_polygon_boundary(p: np.ndarray, vertices: np.ndarray) -> float:
    """Distance (m) from ``p`` to the nearest edge of the polygon."""
    a = vertices
    b = np.roll(vertices, -1, axis=0)
    ab = b - a
    s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    closest = a + s[:, None] * ab
    return float(np.min(np.linalg.norm(closest - p, axis=1)))


@dataclass(frozen=True)
class ObjectModel:
    """The grasped object: a convex or simple CCW polygon in its own frame.

    ``vertices`` (m, object frame), ``mass`` (kg), ``com`` (m, object frame).
    """

    vertices: tuple[Vec2, ...]
    mass: float
    com: Vec2

    def __post_init__(self) -> None:
        try:
            verts = tuple(_vec2(f"object.vertices.{i}", v) for i, v in enumerate(self.vertices))
        except TypeError:
            raise ModelError("object.vertices", self.vertices, "a list of [x, y] pairs") from None
        if len(verts) < 3:
            raise ModelError("object.vertices", self.vertices, "at least 3 vertices")
        object.__setattr__(self, "vertices", verts)
        arr = np.array(verts)
        if not is_simple_polygon(arr):
            raise ModelError("object.vertices", self.vertices, "a simple (non-self-intersecting) polygon")
        if polygon_area(arr) <= 0:
            raise ModelError("object.vertices", self.vertices, "a counter-clockwise polygon")
        object.__setattr__(self, "mass", _positive("object.mass", self.mass))
        com = _vec2("object.com", self.com)
        object.__setattr__(self, "com", com)
        if not point_in_polygon(np.array(com), arr, tol=1e-9):
            raise ModelError("object.com", self.com, "a point inside the object polygon")

    @property
    def vertices_array(self) -> np.ndarray:
        """Vertices as an (n, 2) array (m, object frame)."""
        return np.array(self.vertices)

    def face(self, k: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Face ``k`` (vertex k to k+1): its start point, unit direction and length (m)."""
        v = self.vertices_array
        a, b = v[k % len(v)], v[(k + 1) % len(v)]
        length = float(np.linalg.norm(b - a))
        return a, (b - a) / length, length


@dataclass(frozen=True)
class Surface:
    """An environment half-plane: the points ``x`` with ``(x - point) . normal <= 0`` are solid.

    ``normal`` is the unit outward normal (pointing out of the environment, into free space),
    which is also the direction of the force the surface can push with. ``friction`` = mu.
    """

    name: str
    point: Vec2
    normal: Vec2
    friction: float

    def __post_init__(self) -> None:
        key = f"surfaces.{self.name}"
        if not isinstance(self.name, str) or not self.name:
            raise ModelError("surfaces.name", self.name, "a non-empty string")
        object.__setattr__(self, "point", _vec2(f"{key}.point", self.point))
        n = _vec2(f"{key}.normal", self.normal)
        if abs(math.hypot(*n) - 1.0) > 1e-6:
            raise ModelError(f"{key}.normal", self.normal, "a unit vector")
        object.__setattr__(self, "normal", n)
        object.__setattr__(
            self, "friction", _positive(f"{key}.friction", self.friction, allow_zero=True)
        )

    def signed_distance(self, p_world: np.ndarray) -> np.ndarray:
        """Signed distance (m) of world points ``(..., 2)`` from the surface; < 0 inside."""
        return (np.asarray(p_world) - np.array(self.point)) @ np.array(self.normal)


@dataclass(frozen=True)
class Corner:
    """An environment convex corner (a box edge seen in the plane) at ``point`` (m, world)."""

    name: str
    point: Vec2
    friction: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ModelError("corners.name", self.name, "a non-empty string")
        key = f"corners.{self.name}"
        object.__setattr__(self, "point", _vec2(f"{key}.point", self.point))
        object.__setattr__(
            self, "friction", _positive(f"{key}.friction", self.friction, allow_zero=True)
        )


@dataclass(frozen=True)
class GraspModel:
    """Parallel-jaw grasp (paper eq. 1; MECHANICS section 2).

    ``position`` (m, object frame) is the initial grasp centre, ``friction`` = mu_g, ``force``
    = N_g per finger (N), ``patch_radius`` (m), ``fingers`` patches, ``kappa`` (m, torque arm of
    the patch; default 0.6 * patch_radius).
    """

    position: Vec2
    friction: float
    force: float
    patch_radius: float = 0.01
    fingers: int = 2
    kappa: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec2("grasp.position", self.position))
        object.__setattr__(self, "friction", _positive("grasp.friction", self.friction))
        object.__setattr__(self, "force", _positive("grasp.force", self.force))
        object.__setattr__(self, "patch_radius", _positive("grasp.patch_radius", self.patch_radius))
        if not isinstance(self.fingers, int) or isinstance(self.fingers, bool) or self.fingers < 1:
            raise ModelError("grasp.fingers", self.fingers, "a positive integer")
        if self.kappa is None:
            object.__setattr__(self, "kappa", 0.6 * self.patch_radius)
        else:
            object.__setattr__(self, "kappa", _positive("grasp.kappa", self.kappa))

    @property
    def limit_force(self) -> float:
        """``F = fingers mu_g N_g`` (N): the largest force the grasp transmits."""
        return self.fingers * self.friction * self.force

    def tau(self, friction: float | None = None) -> np.ndarray:
        """Limit-surface semi-axes squared ``[F^2, F^2, (kappa F)^2]``, ``F = fingers mu_g N_g``."""
        mu = self.friction if friction is None else friction
        f = self.fingers * mu * self.force
        return np.array([f * f, f * f, (self.kappa * f) ** 2])
