"""meshcat scene primitives and the scenario drawing (environment, object, finger pads, camera).

Frames (MECHANICS.md section 1): the plane of motion is the world x-y plane, x right, y up,
metres. meshcat's z axis is the depth axis out of that plane, toward the camera. Everything
this package draws sits under the node ``/meshcat/rrt_inhand`` whose transform moves the view
centre to the viewer's origin, because meshcat 0.3.2's orbit controls always orbit the viewer
origin (the camera target cannot be set from Python). The camera looks along -z with world +y
up on the screen.

Drawing goes through a :class:`Canvas`: a ``meshcat.Visualizer`` whose window records every
command instead of sending it, so the same recording becomes a static HTML page
(:mod:`viz.html`) or is replayed into a live server (:mod:`viz.viewer`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np
import umsgpack

from contact_modes import Scenario
from contact_modes.geometry import rot
from rrt_inhand.errors import ScenarioError
from rrt_inhand.formats.scenario import scenario_from_dict

ROOT = "rrt_inhand"
"""Name of the node (under meshcat's ``/meshcat``) that holds every drawing of this package."""

DEFAULT_PALETTE = (0x1F77B4, 0xFF7F0E, 0x2CA02C, 0x9467BD, 0x8C564B, 0x17BECF, 0xBCBD22,
                   0x7F7F7F, 0xE377C2, 0x003F5C)
"""Contact-mode colours of tree edges, in order of first appearance of a mode (0xRRGGBB)."""


def _check_color(name: str, value: object) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 0xFFFFFF:
        raise ValueError(f"Style.{name}: got {value!r}, expected an int colour 0xRRGGBB")


@dataclass(frozen=True)
class Style:
    """Colours (0xRRGGBB) and sizes (m) of the meshcat drawing.

    Sizes given as ``None`` scale with the drawing: ``slab_thickness`` and ``contact_radius``
    with the view height, ``cone_radius`` with the object's size. ``solution_width`` is the
    width of the emphasised solution ribbon as a fraction of the view height (WebGL draws
    lines one pixel wide, so the solution path is a triangle ribbon). ``aspect`` is the
    width/height ratio the camera is fitted for (the viewer adapts to the window).
    """

    object_color: int = 0x3B6FB6
    outline_color: int = 0x1A1A1A
    environment_color: int = 0x9E9E9E
    corner_color: int = 0x5E5E5E
    pad_color: int = 0x404040
    contact_color: int = 0xFF8C00
    cone_color: int = 0x2CA02C
    cone_opacity: float = 0.45
    nominal_cone_color: int = 0x8C8C8C
    nominal_cone_opacity: float = 0.3
    force_color: int = 0xD62728
    gravity_color: int = 0xF0A000
    start_color: int = 0x009E73
    goal_color: int = 0x7F3FBF
    marker_color: int = 0x000000
    axis_color: int = 0x505050
    vertex_color: int = 0x6E6E6E
    direction_color: int = 0x000000
    mode_palette: tuple[int, ...] = DEFAULT_PALETTE
    solution_color: int = 0xE6007E
    panel_color: int = 0xA0A0A0
    background_color: int = 0xFFFFFF
    object_depth: float = 0.03
    pad_thickness: float = 0.004
    slab_thickness: float | None = None
    cone_radius: float | None = None
    contact_radius: float | None = None
    solution_width: float = 0.007
    labels: bool = True
    fov_deg: float = 12.0
    aspect: float = 4.0 / 3.0

    def __post_init__(self) -> None:
        for name in ("object_color", "outline_color", "environment_color", "corner_color",
                     "pad_color", "contact_color", "cone_color", "direction_color",
                     "solution_color", "panel_color", "background_color", "nominal_cone_color",
                     "force_color", "gravity_color", "start_color", "goal_color", "marker_color",
                     "axis_color", "vertex_color"):
            _check_color(name, getattr(self, name))
        palette = tuple(self.mode_palette)
        if not palette:
            raise ValueError("Style.mode_palette: got (), expected at least one colour")
        for c in palette:
            _check_color("mode_palette", c)
        object.__setattr__(self, "mode_palette", palette)
        for name in ("cone_opacity", "nominal_cone_opacity"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"Style.{name}: got {getattr(self, name)!r}, expected (0, 1]")
        for name in ("object_depth", "pad_thickness", "solution_width", "fov_deg", "aspect"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Style.{name}: got {getattr(self, name)!r}, expected > 0")
        for name in ("slab_thickness", "cone_radius", "contact_radius"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"Style.{name}: got {v!r}, expected None or > 0")
        if not self.fov_deg < 170:
            raise ValueError(f"Style.fov_deg: got {self.fov_deg!r}, expected < 170")

    # z layers (m, meshcat z) of the planar drawing, front face of the object at depth/2
    @property
    def z_tree(self) -> float:
        """Depth of world-frame tree lines: just in front of the front finger pad (the tree's
        grasp-centre paths start under the pad)."""
        return 0.5 * self.object_depth + self.pad_thickness + 0.0005

    @property
    def z_front(self) -> float:
        """Depth of the cone wedge and contact markers: in front of the tree."""
        return 0.5 * self.object_depth + self.pad_thickness + 0.0015


# ---------------------------------------------------------------------------------------------
# The view: what the camera sees, and where a world point lands on the screen


@dataclass(frozen=True)
class SceneView:
    """Camera fitted to a world box: perspective, on the +z axis, looking along -z, y up.

    ``center`` (m, world x-y) is the point at the viewer origin, ``distance`` (m) the camera's
    height above the plane z = 0, ``fov_deg`` the vertical field of view, ``bbox`` the fitted
    world box ``((xmin, ymin), (xmax, ymax))``, ``margin`` the fraction kept around it.
    A static page refits the distance to its pane's shape (:meth:`for_aspect`, the same
    formula in JavaScript), so nothing is cut off in a narrow window.
    """

    center: tuple[float, float]
    distance: float
    fov_deg: float
    bbox: tuple[tuple[float, float], tuple[float, float]]
    margin: float = 0.06

    def for_aspect(self, aspect: float) -> SceneView:
        """The same view refitted for a pane of width/height ``aspect``."""
        lo, hi = np.array(self.bbox[0]), np.array(self.bbox[1])
        return _fit(lo, hi, aspect, self.fov_deg, self.margin)

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """Pixel coordinates (u right, v down; (n, 2)) of world points in a width x height page.

        ``points`` is (n, 2) (on the plane z = 0) or (n, 3) (meshcat z given, m).
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        z = p[:, 2] if p.shape[1] == 3 else np.zeros(len(p))
        scale = (0.5 * height) / ((self.distance - z) * math.tan(math.radians(0.5 * self.fov_deg)))
        u = 0.5 * width + (p[:, 0] - self.center[0]) * scale
        v = 0.5 * height - (p[:, 1] - self.center[1]) * scale
        return np.column_stack([u, v])

    @property
    def height_m(self) -> float:
        """World height (m) seen at z = 0 from the bottom to the top of the page."""
        return 2.0 * self.distance * math.tan(math.radians(0.5 * self.fov_deg))


def fit_view(bbox_min: np.ndarray, bbox_max: np.ndarray, style: Style,
             margin: float = 0.06) -> SceneView:
    """The :class:`SceneView` that shows the world box with ``margin`` (fraction) around it."""
    return _fit(np.asarray(bbox_min, dtype=float), np.asarray(bbox_max, dtype=float),
                style.aspect, style.fov_deg, margin)


def _fit(lo: np.ndarray, hi: np.ndarray, aspect: float, fov_deg: float,
         margin: float) -> SceneView:
    size = np.maximum(hi - lo, 1e-3)
    half_h = 0.5 * max(size[1], size[0] / aspect) * (1.0 + 2.0 * margin)
    distance = half_h / math.tan(math.radians(0.5 * fov_deg))
    # the nearest drawing sits a few cm in front of z = 0; keep the camera well behind it
    distance = max(distance, 0.2)
    c = 0.5 * (lo + hi)
    return SceneView(center=(float(c[0]), float(c[1])), distance=float(distance),
                     fov_deg=float(fov_deg),
                     bbox=((float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1]))),
                     margin=float(margin))


# ---------------------------------------------------------------------------------------------
# Recording canvas


class _RecordingWindow:
    """Stands in for ``meshcat.visualizer.ViewerWindow``: keeps packed commands, no server."""

    def __init__(self) -> None:
        self.commands: list[tuple[str, str, bytes]] = []

    def send(self, command: Any) -> None:
        data = command.lower()
        self.commands.append((data["type"], data["path"], umsgpack.packb(data)))


class Canvas:
    """A recording ``meshcat.Visualizer``; ``root`` is the ``/meshcat/rrt_inhand`` node."""

    def __init__(self) -> None:
        self._window = _RecordingWindow()
        self.vis = meshcat.Visualizer(window=self._window)
        self.root = self.vis[ROOT]

    @property
    def commands(self) -> tuple[tuple[str, str, bytes], ...]:
        """Recorded commands as ``(type, path, msgpack bytes)``, in order."""
        return tuple(self._window.commands)


@dataclass(frozen=True, eq=False)
class Scene:
    """A finished drawing: recorded meshcat commands plus what a page needs to describe them.

    ``commands`` are ``(type, path, msgpack bytes)`` tuples as meshcat's ZMQ protocol sends
    them; ``legend`` maps labels to colours (contact modes of the tree, solution, ...).
    """

    commands: tuple[tuple[str, str, bytes], ...]
    view: SceneView
    legend: tuple[tuple[str, int], ...] = ()
    title: str = "rrt-inhand"
    background_color: int = 0xFFFFFF
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for c in self.commands:
            if not (isinstance(c, tuple) and len(c) == 3 and isinstance(c[2], bytes)):
                raise ValueError(f"Scene.commands: got {c!r:.80}, expected (type, path, bytes)")


# ---------------------------------------------------------------------------------------------
# Geometry (pure numpy)


rot2 = rot  # the planar rotation R(phi) (rad, counter-clockwise), contact_modes.geometry


def pose_matrix(angle: float, p_world: np.ndarray, z: float = 0.0) -> np.ndarray:
    """4x4 transform of a planar pose: rotation ``angle`` (rad) about z, translation (m)."""
    m = mtf.rotation_matrix(angle, [0.0, 0.0, 1.0])
    m[0, 3], m[1, 3], m[2, 3] = float(p_world[0]), float(p_world[1]), z
    return m


def triangulate_polygon(vertices: np.ndarray) -> np.ndarray:
    """Triangles (m, 3) of a simple counter-clockwise polygon (n, 2), by ear clipping."""
    v = np.asarray(vertices, dtype=float)
    n = len(v)
    if n < 3:
        raise ValueError(f"polygon: got {n} vertices, expected at least 3")
    idx = list(range(n))
    tris: list[tuple[int, int, int]] = []

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    guard = 0
    while len(idx) > 3 and guard < 10 * n * n:
        guard += 1
        m = len(idx)
        for k in range(m):
            i0, i1, i2 = idx[(k - 1) % m], idx[k], idx[(k + 1) % m]
            a, b, c = v[i0], v[i1], v[i2]
            if cross(a, b, c) <= 1e-15:
                continue  # reflex or degenerate corner: not an ear
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                p = v[j]
                if cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0:
                    inside = True
                    break
            if not inside:
                tris.append((i0, i1, i2))
                idx.pop(k)
                break
        else:
            raise ValueError("polygon: no ear found, expected a simple counter-clockwise polygon")
    tris.append((idx[0], idx[1], idx[2]))
    return np.array(tris, dtype=np.uint32)


def extrude_polygon(vertices: np.ndarray, depth: float) -> tuple[np.ndarray, np.ndarray]:
    """A prism mesh: the polygon (n, 2) extruded over z in [-depth/2, depth/2].

    Returns ``(points (2n, 3), faces (m, 3))`` with outward (counter-clockwise seen from
    outside) faces: caps from ear clipping, two triangles per side.
    """
    v = np.asarray(vertices, dtype=float)
    n = len(v)
    h = 0.5 * depth
    pts = np.vstack([np.column_stack([v, np.full(n, -h)]), np.column_stack([v, np.full(n, h)])])
    cap = triangulate_polygon(v)
    top = cap + n
    bottom = cap[:, ::-1]
    i = np.arange(n, dtype=np.uint32)
    j = (i + 1) % n
    sides = np.vstack([np.column_stack([i, j, j + n]), np.column_stack([i, j + n, i + n])])
    return pts, np.vstack([top, bottom, sides]).astype(np.uint32)


def wedge_mesh(lo: float, hi: float, radius: float, z: float = 0.0,
               max_step: float = math.radians(4.0)) -> tuple[np.ndarray, np.ndarray]:
    """A circular sector (fan of triangles) from angle ``lo`` to ``hi`` (rad, CCW), apex 0."""
    width = max(hi - lo, 0.0)
    k = max(1, int(math.ceil(width / max_step)))
    a = lo + width * np.arange(k + 1) / k
    pts = np.vstack([[0.0, 0.0, z], np.column_stack([radius * np.cos(a), radius * np.sin(a),
                                                     np.full(k + 1, z)])])
    faces = np.column_stack([np.zeros(k), np.arange(1, k + 1), np.arange(2, k + 2)])
    return pts, faces.astype(np.uint32)


def ribbon_mesh(points: np.ndarray, width: float, z: float) -> tuple[np.ndarray, np.ndarray]:
    """A strip of quads of ``width`` (m) centred on a polyline (n, 2): a thick line."""
    p = np.asarray(points, dtype=float)
    a, b = p[:-1], p[1:]
    d = b - a
    length = np.linalg.norm(d, axis=1)
    keep = length > 1e-12
    a, b, d, length = a[keep], b[keep], d[keep], length[keep]
    if len(a) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.uint32)
    nrm = np.column_stack([-d[:, 1], d[:, 0]]) / length[:, None] * (0.5 * width)
    m = len(a)
    quad = np.stack([a - nrm, a + nrm, b + nrm, b - nrm], axis=1).reshape(-1, 2)
    pts = np.column_stack([quad, np.full(4 * m, z)])
    base = 4 * np.arange(m)[:, None]
    faces = np.vstack([(base + [0, 2, 1]), (base + [0, 3, 2])])
    return pts, faces.astype(np.uint32)


def hex_to_rgb(color: int) -> np.ndarray:
    """0xRRGGBB as an RGB triple in [0, 1]."""
    return np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255], dtype=float) / 255.0


def segments_object(points_a: np.ndarray, points_b: np.ndarray, colors: np.ndarray | int,
                    z: float) -> mg.LineSegments:
    """meshcat ``LineSegments`` from a[i] to b[i] (each (n, 2), m): per-segment RGB ``colors``
    (n, 3), or one colour 0xRRGGBB for all (no colour attribute: half the data)."""
    n = len(points_a)
    pos = np.empty((2 * n, 3), dtype=np.float32)
    pos[0::2, :2] = points_a
    pos[1::2, :2] = points_b
    pos[:, 2] = z
    if isinstance(colors, int):
        return mg.LineSegments(mg.PointsGeometry(pos.T), mg.LineBasicMaterial(color=colors))
    col = np.repeat(np.asarray(colors, dtype=np.float32), 2, axis=0)
    return mg.LineSegments(mg.PointsGeometry(pos.T, col.T), mg.LineBasicMaterial(vertexColors=True))


class _TextTexture(mg.Texture):
    """meshcat's ``_text`` texture (drawn on a 256x256 canvas by the viewer)."""

    def __init__(self, text: str, font_size: int = 44, font_face: str = "sans-serif") -> None:
        super().__init__()
        self.text, self.font_size, self.font_face = text, font_size, font_face

    def lower(self, object_data: Any) -> dict[str, Any]:
        return {"uuid": self.uuid, "type": "_text", "text": self.text,
                "font_size": self.font_size, "font_face": self.font_face}


_FONT_PX = 44  # font size of a label on the viewer's 256 px text canvas
_CHAR_EM = 0.56  # mean advance of a sans-serif character, in font sizes


def _font_px(text: str) -> int:
    """The font size (px) the viewer ends up with: it shrinks until the text fits 256 px."""
    return max(6, min(_FONT_PX, int(256.0 / (_CHAR_EM * max(len(text), 1)))))


def label_width(text: str, height: float) -> float:
    """Approximate width (m) of ``text`` drawn by :func:`draw_label` with font size ``height``."""
    return _CHAR_EM * len(text) * height


def draw_label(node: Any, text: str, center: np.ndarray, height: float, z: float,
               angle: float = 0.0, color: str = "black") -> None:
    """A text label with font size ``height`` (m) whose text is centred on ``center`` (m),
    turned by ``angle`` (rad, CCW).

    The viewer draws the text (meshcat's ``_text`` texture) on a 256 px square canvas, centred
    horizontally with its baseline on the middle line, shrinking the font to fit; the square is
    sized so that the font comes out ``height`` tall and shifted so the text's middle lands on
    ``center``. Labels neither write depth nor hide what lies behind their empty part.
    """
    side = height * 256.0 / _font_px(text)
    up = np.array([-math.sin(angle), math.cos(angle)])
    c = np.asarray(center, dtype=float) - 0.33 * height * up
    m = mtf.rotation_matrix(angle, [0.0, 0.0, 1.0])
    m[0, 3], m[1, 3], m[2, 3] = float(c[0]), float(c[1]), z
    node.set_object(mg.Box([side, side, 1e-5]),
                    mg.MeshBasicMaterial(map=_TextTexture(text, font_face="sans-serif"),
                                         transparent=True, side=0, depthWrite=False))
    node.set_transform(m)


def disc_mesh(radius: float, z: float, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A filled disc of ``radius`` (m) centred at the origin, at depth ``z``."""
    return wedge_mesh(0.0, 2.0 * math.pi, radius, z, max_step=2.0 * math.pi / n)


def ring_mesh(r_out: float, r_in: float, z: float, n: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """An annulus between ``r_in`` and ``r_out`` (m) around the origin, at depth ``z``."""
    a = 2.0 * math.pi * np.arange(n) / n
    ring = np.vstack([np.column_stack([r_out * np.cos(a), r_out * np.sin(a), np.full(n, z)]),
                      np.column_stack([r_in * np.cos(a), r_in * np.sin(a), np.full(n, z)])])
    i = np.arange(n)
    j = (i + 1) % n
    faces = np.vstack([np.column_stack([i, j, j + n]), np.column_stack([i, j + n, i + n])])
    return ring, faces.astype(np.uint32)


def arrow_mesh(tail: np.ndarray, vec: np.ndarray, width: float, z: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """An arrow from ``tail`` along ``vec`` (m): a shaft ``width`` wide and a head 3 widths wide
    and at most 4 widths (or half the arrow) long. Empty for a zero vector."""
    length = float(np.linalg.norm(vec))
    if length < 1e-12:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.uint32)
    u = np.asarray(vec, dtype=float) / length
    nrm = np.array([-u[1], u[0]])
    head = min(4.0 * width, 0.5 * length)
    t = np.asarray(tail, dtype=float)
    b = t + (length - head) * u
    tip = t + length * u
    p = np.array([t - 0.5 * width * nrm, t + 0.5 * width * nrm, b + 0.5 * width * nrm,
                  b - 0.5 * width * nrm, b - 1.5 * width * nrm, b + 1.5 * width * nrm, tip])
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 6, 5]], dtype=np.uint32)
    return np.column_stack([p, np.full(len(p), z)]), faces


def merge_meshes(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """One mesh of several ``(points, faces)`` meshes."""
    pts, faces, base = [], [], 0
    for p, f in parts:
        pts.append(p)
        faces.append(f + base)
        base += len(p)
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.uint32)
    return np.vstack(pts), np.vstack(faces).astype(np.uint32)


# ---------------------------------------------------------------------------------------------
# The scenario as drawing input


@dataclass(frozen=True, eq=False)
class ScenarioGeometry:
    """The drawable part of a scenario: all in metres, world/object frames.

    ``vertices_obj`` (n, 2) object frame; ``grasp_obj`` the grasp centre (object frame);
    ``surfaces`` ``(name, point_world, normal_world)``; ``corners`` ``(name, point_world)``;
    ``contacts`` the starting mode's contact dicts; ``start_angle`` rad; ``anchor`` optional;
    ``goal_angle`` (rad) and ``goal_grasp`` (m, object frame) the task's goal, if any.
    """

    vertices_obj: np.ndarray
    grasp_obj: np.ndarray
    patch_radius: float
    surfaces: tuple[tuple[str, np.ndarray, np.ndarray], ...]
    corners: tuple[tuple[str, np.ndarray], ...]
    contacts: tuple[dict[str, Any], ...]
    start_angle: float
    anchor: np.ndarray | None = None
    name: str = ""
    goal_angle: float | None = None
    goal_grasp: np.ndarray | None = None

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices_obj, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 or not np.all(np.isfinite(v)):
            raise ScenarioError("object.vertices", self.vertices_obj,
                                "at least 3 [x, y] pairs (m, object frame)")
        area = 0.5 * float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
        if area <= 0:
            raise ScenarioError("object.vertices", v.tolist(), "a counter-clockwise polygon")
        object.__setattr__(self, "vertices_obj", v)
        if not self.patch_radius > 0:
            raise ScenarioError("grasp.patch_radius", self.patch_radius, "a positive length in m")

    @staticmethod
    def from_dict(scenario: Any) -> ScenarioGeometry:
        """The drawing view of a scenario table (validated by the one scenario reader,
        :func:`rrt_inhand.formats.scenario.scenario_from_dict`) or of a :class:`Scenario`."""
        scn = scenario if isinstance(scenario, Scenario) else scenario_from_dict(scenario)
        return ScenarioGeometry(
            vertices_obj=scn.object.vertices_array, grasp_obj=np.array(scn.grasp.position),
            patch_radius=scn.grasp.patch_radius,
            surfaces=tuple((x.name, np.array(x.point), np.array(x.normal)) for x in scn.surfaces),
            corners=tuple((c.name, np.array(c.point)) for c in scn.corners),
            contacts=tuple(c.to_dict() for c in scn.mode.contacts),
            start_angle=scn.task.start_angle,
            anchor=None if scn.task.anchor is None else np.array(scn.task.anchor),
            name=scn.name, goal_angle=scn.task.goal_angle,
            goal_grasp=None if scn.task.goal_grasp is None else np.array(scn.task.goal_grasp))

    def surface(self, name: str, key: str) -> tuple[np.ndarray, np.ndarray]:
        """Point and normal (world) of surface ``name``; ``key`` names the referring key."""
        for n, p, nrm in self.surfaces:
            if n == name:
                return p, nrm
        raise ScenarioError(key, name, f"one of the surfaces {[s[0] for s in self.surfaces]}")

    def corner(self, name: str, key: str) -> np.ndarray:
        """World point of corner ``name``; ``key`` names the referring key."""
        for n, p in self.corners:
            if n == name:
                return p
        raise ScenarioError(key, name, f"one of the corners {[c[0] for c in self.corners]}")

    def face_point(self, face: int, along: float) -> np.ndarray:
        """Object-frame point ``along`` metres from vertex ``face`` toward vertex ``face+1``."""
        v = self.vertices_obj
        a, b = v[face % len(v)], v[(face + 1) % len(v)]
        return a + along * (b - a) / np.linalg.norm(b - a)

    def start_pose(self) -> tuple[float, np.ndarray]:
        """A display pose ``(angle, p_world_obj)`` at the task's start angle (rad, m).

        The starting mode's first contact fixes the translation (its vertex on the anchor or
        the surface's point, or the corner on its face point); a second vertex-surface contact
        slides the object along the first surface onto the second. Without contacts the grasp
        centre sits at the world origin. This is for drawing only; plans carry exact poses.
        """
        phi = self.start_angle
        r = rot2(phi)
        if not self.contacts:
            return phi, -r @ self.grasp_obj
        c0 = self.contacts[0]
        tangent = None
        if "corner" in c0:
            q = self.face_point(int(c0.get("face", 0)), float(c0.get("along", 0.0)))
            p = self.corner(str(c0["corner"]), "mode.contacts.0.corner") - r @ q
        else:
            vi = int(c0.get("vertex", 0)) % len(self.vertices_obj)
            point, normal = self.surface(str(c0.get("surface")), "mode.contacts.0.surface")
            target = self.anchor if self.anchor is not None else point
            # keep the vertex on the surface line even if the anchor is a little off it
            target = target - normal * float(normal @ (target - point))
            p = target - r @ self.vertices_obj[vi]
            tangent = np.array([normal[1], -normal[0]])
        if tangent is not None and len(self.contacts) > 1 and "vertex" in self.contacts[1]:
            c1 = self.contacts[1]
            v1 = self.vertices_obj[int(c1["vertex"]) % len(self.vertices_obj)]
            point1, normal1 = self.surface(str(c1.get("surface")), "mode.contacts.1.surface")
            denom = float(normal1 @ tangent)
            if abs(denom) > 1e-9:
                p = p - tangent * float(normal1 @ (p + r @ v1 - point1)) / denom
        return phi, p

    def polygon_world(self, angle: float, p_world_obj: np.ndarray) -> np.ndarray:
        """Object polygon (n, 2) in the world at pose ``(angle, p_world_obj)``."""
        return self.vertices_obj @ rot2(angle).T + p_world_obj


# ---------------------------------------------------------------------------------------------
# Drawing


def setup_viewer(canvas: Canvas, view: SceneView, style: Style) -> None:
    """Hide grid and axes, set the background, place the camera and centre the drawing."""
    vis = canvas.vis
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    bg = [float(x) for x in hex_to_rgb(style.background_color)]
    vis["/Background"].set_property("top_color", bg)
    vis["/Background"].set_property("bottom_color", bg)
    cam = vis["/Cameras/default/rotated/<object>"]
    cam.set_property("fov", float(view.fov_deg))
    cam.set_property("near", float(0.01 * view.distance))
    cam.set_property("far", float(100.0 * view.distance))
    # The camera's parent frame is three.js's y-up world: (x, y, z)_three = (x, z, -y)_meshcat.
    # Straight down the orbit axis is degenerate for the orbit controls, so tilt by 1e-5 rad
    # toward -y: the screen's up direction is then world +y.
    cam.set_property("position", [0.0, float(view.distance), float(1e-5 * view.distance)])
    canvas.root.set_transform(mtf.translation_matrix([-view.center[0], -view.center[1], 0.0]))


def slab_for_surface(point: np.ndarray, normal: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                     thickness: float) -> tuple[float, float, np.ndarray] | None:
    """Slab (length, angle, centre) of a half-plane clipped to the box ``[lo, hi]`` (m).

    The slab lies on the solid side of the surface line (opposite the normal), its top face on
    the line, spanning the part of the line inside the box; ``None`` if the line misses it.
    """
    t = np.array([normal[1], -normal[0]])
    # parametrise the line x = point + s t and clip s to the box (Liang-Barsky)
    s0, s1 = -np.inf, np.inf
    for k in range(2):
        if abs(t[k]) < 1e-12:
            if not lo[k] <= point[k] <= hi[k]:
                return None
            continue
        a, b = (lo[k] - point[k]) / t[k], (hi[k] - point[k]) / t[k]
        s0, s1 = max(s0, min(a, b)), min(s1, max(a, b))
    if not s1 > s0:
        return None
    mid = point + 0.5 * (s0 + s1) * t
    centre = mid - 0.5 * thickness * normal
    return float(s1 - s0), math.atan2(t[1], t[0]), centre


def draw_environment(canvas: Canvas, geom: ScenarioGeometry, lo: np.ndarray, hi: np.ndarray,
                     style: Style, view: SceneView, towards: np.ndarray) -> None:
    """Surfaces as slabs clipped to the box ``[lo, hi]``, corners as small boxes.

    A corner's box (side 8 % of the view height) has one vertex on the corner point and its
    diagonal pointing away from ``towards`` (the object's centroid at the start).
    """
    env = canvas.root["environment"]
    thickness = style.slab_thickness or 0.03 * view.height_m
    depth = style.object_depth
    material = mg.MeshBasicMaterial(color=style.environment_color)
    for name, point, normal in geom.surfaces:
        slab = slab_for_surface(point, normal, lo, hi, thickness)
        if slab is None:
            continue
        length, angle, centre = slab
        node = env["surfaces"][name]
        node.set_object(mg.Box([length, thickness, depth]), material)
        node.set_transform(pose_matrix(angle, centre))
    side = 0.08 * view.height_m
    for name, point in geom.corners:
        away = point - towards
        norm = float(np.linalg.norm(away))
        away = away / norm if norm > 1e-12 else np.array([0.0, -1.0])
        centre = point + away * (side / math.sqrt(2.0))
        angle = math.atan2(away[1], away[0]) + math.pi / 4.0
        node = env["corners"][name]
        node.set_object(mg.Box([side, side, depth]), mg.MeshBasicMaterial(color=style.corner_color))
        node.set_transform(pose_matrix(angle, centre))


def draw_object(canvas: Canvas, geom: ScenarioGeometry, angle: float, p_world_obj: np.ndarray,
                style: Style) -> None:
    """The object polygon extruded over the depth, with an outline, at the given pose."""
    node = canvas.root["object"]
    pts, faces = extrude_polygon(geom.vertices_obj, style.object_depth)
    node["body"].set_object(mg.TriangularMeshGeometry(pts, faces),
                            mg.MeshBasicMaterial(color=style.object_color))
    v = geom.vertices_obj
    outline = np.column_stack([v, np.full(len(v), 0.5 * style.object_depth + 2e-4)])
    node["outline"].set_object(mg.LineLoop(mg.PointsGeometry(outline.T.astype(np.float32)),
                                           mg.LineBasicMaterial(color=style.outline_color)))
    node.set_transform(pose_matrix(angle, p_world_obj))


def draw_gripper(canvas: Canvas, geom: ScenarioGeometry, p_world_gripper: np.ndarray,
                 style: Style) -> None:
    """Two finger pads (discs of the patch radius) on the object's front and back faces.

    The gripper frame is world-aligned with its origin at the grasp centre (MECHANICS.md 1).
    """
    node = canvas.root["gripper"]
    h = style.pad_thickness
    for name, z in (("pad_front", 0.5 * style.object_depth + 0.5 * h),
                    ("pad_back", -0.5 * style.object_depth - 0.5 * h)):
        pad = node[name]
        pad.set_object(mg.Cylinder(h, geom.patch_radius),
                       mg.MeshBasicMaterial(color=style.pad_color))
        m = mtf.rotation_matrix(math.pi / 2.0, [1.0, 0.0, 0.0])  # cylinder axis y -> z
        m[2, 3] = z
        pad.set_transform(m)
    node.set_transform(pose_matrix(0.0, p_world_gripper))


def contact_key(contact: dict[str, Any]) -> str:
    """A node name for a contact of a mode: ``v<i>-<surface>`` or ``c<corner>-f<face>``."""
    if "corner" in contact:
        return f"c{contact['corner']}-f{int(contact.get('face', 0))}"
    return f"v{int(contact.get('vertex', 0))}-{contact.get('surface', '')}"


def draw_contact_marker(canvas: Canvas, geom: ScenarioGeometry, contact: dict[str, Any],
                        style: Style, view: SceneView) -> Any:
    """A sphere on a contact: on the object's vertex (moves with the object) or on the corner.

    Returns the marker's node (its ``visible`` property shows the contact as active).
    """
    radius = style.contact_radius or 0.012 * view.height_m
    z = style.z_front
    material = mg.MeshBasicMaterial(color=style.contact_color)
    key = contact_key(contact)
    if "corner" in contact:
        p = geom.corner(str(contact["corner"]), "mode.contacts.corner")
        node = canvas.root["contacts"][key]
        node.set_object(mg.Sphere(radius), material)
        node.set_transform(mtf.translation_matrix([float(p[0]), float(p[1]), z]))
    else:
        vi = int(contact.get("vertex", 0))
        if not 0 <= vi < len(geom.vertices_obj):
            raise ScenarioError("mode.contacts.vertex", vi,
                                f"a vertex index in [0, {len(geom.vertices_obj) - 1}]")
        p = geom.vertices_obj[vi]
        node = canvas.root["object"]["contacts"][key]
        node.set_object(mg.Sphere(radius), material)
        node.set_transform(mtf.translation_matrix([float(p[0]), float(p[1]), z]))
    return node
