"""A search tree drawn twice: in the world (grasp-centre paths) and in state space.

The tree value is plain: vertices are states ``[phi (rad), gx, gy (m, object frame)]``, edges
are ``(parent, child)`` vertex indices, each edge carries the world path of the grasp centre
along it (``(k, 2)``, m) and a contact-mode label. Edges are coloured by mode, the solution
path is emphasised with a ribbon. The state-space drawing has two panels placed to the right of
the world drawing, at the world drawing's scale: angle (deg, horizontal) against the grasp
offset ``gx`` (top) and ``gy`` (bottom).
"""

from __future__ import annotations

import json
import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import meshcat.geometry as mg
import numpy as np

from rrt_inhand.errors import PlanFormatError

from .scene import Canvas, Style, draw_label, hex_to_rgb, ribbon_mesh, segments_object


def _mode_label(value: object) -> Hashable:
    """A hashable label: strings and ints as they are, anything else as canonical JSON."""
    if isinstance(value, (str, int)) and not isinstance(value, bool):
        return value
    try:
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    except TypeError:
        raise PlanFormatError(f"edge_modes: got {value!r}, expected a JSON value") from None


@dataclass(frozen=True, eq=False)
class TreeDrawing:
    """A search tree to draw.

    ``vertices`` (N, 3): ``[phi rad, gx m, gy m]``; ``edges`` (E, 2) int vertex indices;
    ``edge_paths`` E arrays (k_e, 2) of world grasp-centre points along each edge (m; k_e may
    be 0 when unknown: the edge is then drawn in state space only); ``edge_modes`` E hashable
    labels; ``solution`` vertex indices of the solution path (consecutive vertices must be
    joined by an edge), empty if none.
    """

    vertices: np.ndarray
    edges: np.ndarray
    edge_paths: tuple[np.ndarray, ...]
    edge_modes: tuple[Hashable, ...]
    solution: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise PlanFormatError(f"vertices: shape {v.shape}, expected (N, 3) finite "
                                  "[phi, gx, gy]")
        e = np.asarray(self.edges)
        if e.size == 0:
            e = np.zeros((0, 2), dtype=np.int64)
        if e.ndim != 2 or e.shape[1] != 2 or not np.issubdtype(e.dtype, np.integer):
            raise PlanFormatError(f"edges: shape {e.shape} dtype {e.dtype}, expected (E, 2) ints")
        if len(e) and (e.min() < 0 or e.max() >= len(v)):
            raise PlanFormatError(f"edges: indices in [{e.min()}, {e.max()}], expected "
                                  f"[0, {len(v) - 1}]")
        if len(self.edge_paths) != len(e) or len(self.edge_modes) != len(e):
            raise PlanFormatError(f"edge_paths/edge_modes: {len(self.edge_paths)}/"
                                  f"{len(self.edge_modes)} entries, expected one per edge "
                                  f"({len(e)})")
        paths = []
        for i, p in enumerate(self.edge_paths):
            a = np.asarray(p, dtype=float)
            if a.size == 0:
                a = np.zeros((0, 2))
            if a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
                raise PlanFormatError(f"edge_paths.{i}: shape {a.shape}, expected (k, 2) finite")
            a.flags.writeable = False
            paths.append(a)
        modes = tuple(self.edge_modes)
        for i, m in enumerate(modes):
            if not isinstance(m, Hashable):
                raise PlanFormatError(f"edge_modes.{i}: got {m!r}, expected a hashable label")
        sol = tuple(int(s) for s in self.solution)
        if any(not 0 <= s < len(v) for s in sol):
            raise PlanFormatError(f"solution: got {list(sol)}, expected indices in "
                                  f"[0, {len(v) - 1}]")
        v = v.copy()
        v.flags.writeable = False
        e = e.astype(np.int64)
        e.flags.writeable = False
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "edge_paths", tuple(paths))
        object.__setattr__(self, "edge_modes", modes)
        object.__setattr__(self, "solution", sol)
        self.solution_edges()  # raises if the solution is not a path of the tree

    def solution_edges(self) -> list[tuple[int, bool]]:
        """Edge index and direction (True = parent to child) of each solution step."""
        lookup: dict[tuple[int, int], int] = {}
        for i, (a, b) in enumerate(self.edges.tolist()):
            lookup.setdefault((a, b), i)
        out = []
        for a, b in zip(self.solution[:-1], self.solution[1:], strict=True):
            if (a, b) in lookup:
                out.append((lookup[(a, b)], True))
            elif (b, a) in lookup:
                out.append((lookup[(b, a)], False))
            else:
                raise PlanFormatError(f"solution: vertices {a} and {b} are consecutive but no "
                                      "edge joins them")
        return out

    def world_points(self) -> np.ndarray:
        """All world grasp-centre points of all edges, (n, 2) m."""
        if not self.edge_paths:
            return np.zeros((0, 2))
        return np.concatenate(self.edge_paths, axis=0)


def tree_from_json(d: dict[str, Any]) -> TreeDrawing:
    """A :class:`TreeDrawing` from ``{"vertices", "edges", "edge_paths", "edge_modes",
    "solution"}`` (lists; ``edge_paths``, ``edge_modes``, ``solution`` optional).

    Vertices may have more than three columns (planner states ``(phi, gx, gy, ...)``); the
    first three are drawn. Missing ``edge_paths`` leave every edge without a world path;
    missing ``edge_modes`` label every edge ``"tree"``; mode values that are not strings or
    ints (e.g. mode dicts) become canonical JSON strings. Raises :class:`PlanFormatError`
    on malformed input.
    """
    if not isinstance(d, dict):
        raise PlanFormatError(f"tree: got {type(d).__name__}, expected a JSON object")
    for key in ("vertices", "edges"):
        if not isinstance(d.get(key), list):
            raise PlanFormatError(f"{key}: expected a list")
    try:
        vertices = np.array(d["vertices"], dtype=float)
        edges = np.array(d["edges"], dtype=np.int64)
    except (TypeError, ValueError) as err:
        raise PlanFormatError(f"vertices/edges: {err}") from None
    if vertices.size == 0:
        vertices = vertices.reshape(0, 3)
    if vertices.ndim == 2 and vertices.shape[1] > 3:
        vertices = vertices[:, :3]  # planner states (phi, gx, gy, ...): draw the first three
    if edges.size == 0:
        edges = edges.reshape(0, 2)
    paths = d.get("edge_paths")
    if paths is None:
        paths = [[] for _ in range(len(edges))]
    modes = d.get("edge_modes")
    if modes is None:
        modes = ["tree"] * len(edges)
    if not isinstance(paths, list) or not isinstance(modes, list):
        raise PlanFormatError("edge_paths/edge_modes: expected lists")
    try:
        arrays = [np.array(p, dtype=float).reshape(-1, 2) for p in paths]
    except (TypeError, ValueError) as err:
        raise PlanFormatError(f"edge_paths: {err}") from None
    solution = d.get("solution") or []
    if not isinstance(solution, list):
        raise PlanFormatError("solution: expected a list of vertex indices")
    return TreeDrawing(vertices=vertices, edges=edges, edge_paths=tuple(arrays),
                       edge_modes=tuple(_mode_label(m) for m in modes),
                       solution=tuple(int(s) for s in solution))


def mode_colors(modes: Sequence[Hashable], palette: Sequence[int]) -> dict[Hashable, int]:
    """Colour of each distinct mode, in order of first appearance (the palette repeats)."""
    out: dict[Hashable, int] = {}
    for m in modes:
        if m not in out:
            out[m] = palette[len(out) % len(palette)]
    return out


@dataclass(frozen=True)
class StatePanel:
    """Where a state-space panel sits in the world drawing (m) and what it shows.

    The panel is the world box ``[x0, x1] x [y0, y1]``; it maps angle (rad) ``[a0, a1]`` to
    ``[x0, x1]`` and grasp component ``component`` (0 = gx, 1 = gy; m) ``[g0, g1]`` to
    ``[y0, y1]``.
    """

    x0: float
    x1: float
    y0: float
    y1: float
    a0: float
    a1: float
    g0: float
    g1: float
    component: int

    def map(self, states: np.ndarray) -> np.ndarray:
        """World points (n, 2) of states (n, 3) ``[phi, gx, gy]`` in this panel."""
        s = np.atleast_2d(states)
        u = (s[:, 0] - self.a0) / (self.a1 - self.a0)
        w = (s[:, 1 + self.component] - self.g0) / (self.g1 - self.g0)
        return np.column_stack([self.x0 + u * (self.x1 - self.x0),
                                self.y0 + w * (self.y1 - self.y0)])


def _padded_range(x: np.ndarray, min_span: float) -> tuple[float, float]:
    lo, hi = float(np.min(x)), float(np.max(x))
    span = max(hi - lo, min_span)
    mid = 0.5 * (lo + hi)
    return mid - 0.55 * span, mid + 0.55 * span


def state_panels(tree: TreeDrawing, world_lo: np.ndarray, world_hi: np.ndarray,
                 gap_fraction: float = 0.12) -> tuple[StatePanel, StatePanel]:
    """The two state-space panels (gx on top, gy below) to the right of the world box.

    The two panels and the gap between them form a square block as tall as the world box (at
    least half as tall as the box is wide), centred on it vertically, so state space and world
    appear at similar sizes.
    """
    height = max(float(world_hi[1] - world_lo[1]), 0.5 * float(world_hi[0] - world_lo[0]))
    y_mid = 0.5 * float(world_lo[1] + world_hi[1])
    gap = gap_fraction * height
    x0 = float(world_hi[0]) + 1.5 * gap
    x1 = x0 + height
    ph = 0.5 * (height - gap)
    if len(tree.vertices):
        a0, a1 = _padded_range(tree.vertices[:, 0], math.radians(1.0))
        gx = _padded_range(tree.vertices[:, 1], 1e-3)
        gy = _padded_range(tree.vertices[:, 2], 1e-3)
    else:
        a0, a1, gx, gy = 0.0, 1.0, (0.0, 1.0), (0.0, 1.0)
    bottom = y_mid - 0.5 * height
    return (StatePanel(x0, x1, bottom + ph + gap, bottom + height, a0, a1, gx[0], gx[1], 0),
            StatePanel(x0, x1, bottom, bottom + ph, a0, a1, gy[0], gy[1], 1))


def draw_tree(canvas: Canvas, tree: TreeDrawing, style: Style, view_height: float,
              panels: Sequence[StatePanel] = ()) -> dict[Hashable, int]:
    """Draw the tree in the world and in the given state-space panels; return mode colours.

    World: the grasp-centre path of every edge as line segments in the edge's mode colour, at
    ``style.z_tree``; the solution path as a ribbon ``style.solution_width * view_height``
    wide in ``style.solution_color``. Panels: each edge as a straight segment between its end
    states, a grey frame, and (``style.labels``) axis labels.
    """
    colors = mode_colors(tree.edge_modes, style.mode_palette)
    rgb = {m: hex_to_rgb(c) for m, c in colors.items()}
    edge_rgb = (np.array([rgb[m] for m in tree.edge_modes]) if tree.edge_modes
                else np.zeros((0, 3)))
    node = canvas.root["tree"]
    z = style.z_tree
    width = style.solution_width * view_height
    sol = tree.solution_edges()

    # world: every edge's grasp-centre polyline
    counts = np.array([max(len(p) - 1, 0) for p in tree.edge_paths], dtype=int)
    if counts.sum() > 0:
        a = np.concatenate([p[:-1] for p in tree.edge_paths if len(p) > 1])
        b = np.concatenate([p[1:] for p in tree.edge_paths if len(p) > 1])
        col = np.repeat(edge_rgb, counts, axis=0)
        node["world"]["edges"].set_object(segments_object(a, b, col, z))
    if sol:
        parts = [tree.edge_paths[i] if fwd else tree.edge_paths[i][::-1] for i, fwd in sol]
        parts = [p for p in parts if len(p)]
        if parts:
            pts, faces = ribbon_mesh(np.concatenate(parts), width, z + 3e-4)
            if len(faces):
                node["world"]["solution"].set_object(
                    mg.TriangularMeshGeometry(pts, faces),
                    mg.MeshBasicMaterial(color=style.solution_color))

    # state space panels
    for k, panel in enumerate(panels):
        pn = node["state_space"][("gx", "gy")[panel.component]]
        frame = np.array([[panel.x0, panel.y0], [panel.x1, panel.y0], [panel.x1, panel.y1],
                          [panel.x0, panel.y1]])
        grey = np.tile(hex_to_rgb(style.panel_color), (4, 1))
        pn["frame"].set_object(segments_object(frame, np.roll(frame, -1, axis=0), grey, z))
        if len(tree.edges):
            pa = panel.map(tree.vertices[tree.edges[:, 0]])
            pb = panel.map(tree.vertices[tree.edges[:, 1]])
            pn["edges"].set_object(segments_object(pa, pb, edge_rgb, z))
        if len(tree.solution) > 1:
            pts, faces = ribbon_mesh(panel.map(tree.vertices[list(tree.solution)]), width,
                                     z + 3e-4)
            if len(faces):
                pn["solution"].set_object(mg.TriangularMeshGeometry(pts, faces),
                                          mg.MeshBasicMaterial(color=style.solution_color))
        if style.labels:
            _panel_labels(pn, panel, view_height, z, bottom=(k == len(panels) - 1))
    return colors


def _panel_labels(node: Any, panel: StatePanel, view_height: float, z: float,
                  bottom: bool) -> None:
    size = 0.16 * view_height  # text about 0.025 view heights tall
    name = ("grasp x", "grasp y")[panel.component]
    text = f"{name} [mm]  {1e3 * panel.g0:.1f} .. {1e3 * panel.g1:.1f}"
    draw_label(node["label_g"], text,
               np.array([0.5 * (panel.x0 + panel.x1), panel.y1 + 0.02 * view_height]),
               size, z)
    if bottom:
        text = f"angle [deg]  {math.degrees(panel.a0):.1f} .. {math.degrees(panel.a1):.1f}"
        draw_label(node["label_a"], text,
                   np.array([0.5 * (panel.x0 + panel.x1), panel.y0 - 0.05 * view_height]),
                   size, z)


def synthetic_pivot_tree(n_edges: int, seed: int = 0, *, start_angle: float = math.radians(89.0),
                         grasp: Sequence[float] = (0.06, 0.01), grasp_sigma: float = 0.004,
                         points_per_edge: int = 5,
                         modes: Sequence[Hashable] = ("stick", "slide+", "slide-"),
                         ) -> TreeDrawing:
    """A random tree shaped like an RRT over S1's pivot (for demos, benchmarks and tests).

    Vertex 0 is ``[start_angle, *grasp]``; each new vertex extends a random earlier one by
    -0.5 to -2 deg of rotation and a N(0, ``grasp_sigma``) grasp change (m), clipped to
    +-3 ``grasp_sigma`` around ``grasp``. The object pivots about its vertex 0 at the world
    origin, so the grasp centre is at ``R(phi) @ g`` in the world; each edge's world path has
    ``points_per_edge`` points. An edge's mode is ``modes[0]`` when its grasp moves less
    than ``grasp_sigma / 2`` along x, else ``modes[1]`` (+x) or ``modes[2]`` (-x). The
    solution runs from the root to the vertex of least angle.
    """
    rng = np.random.default_rng(seed)
    g0 = np.asarray(grasp, dtype=float)
    n = n_edges + 1
    verts = np.empty((n, 3))
    verts[0] = [start_angle, *g0]
    parents = np.zeros(n, dtype=np.int64)
    for i in range(1, n):
        p = int(rng.integers(i))
        parents[i] = p
        d_phi = -math.radians(rng.uniform(0.5, 2.0))
        g = verts[p, 1:] + rng.normal(0.0, grasp_sigma, 2)
        verts[i] = [verts[p, 0] + d_phi, *np.clip(g, g0 - 3 * grasp_sigma, g0 + 3 * grasp_sigma)]
    edges = np.column_stack([parents[1:], np.arange(1, n)])
    t = np.linspace(0.0, 1.0, points_per_edge)
    a, b = verts[edges[:, 0]], verts[edges[:, 1]]
    s = a[:, None, :] + (b - a)[:, None, :] * t[None, :, None]  # (E, k, 3) states along edges
    c, sn = np.cos(s[..., 0]), np.sin(s[..., 0])
    world = np.stack([c * s[..., 1] - sn * s[..., 2], sn * s[..., 1] + c * s[..., 2]], axis=-1)
    # "stick" for small in-hand motion along x, else the slide direction (illustrative only)
    dgx = b[:, 1] - a[:, 1]
    last = len(modes) - 1
    label = [modes[0] if abs(d) < 0.5 * grasp_sigma else modes[min(1 + int(d < 0), last)]
             for d in dgx]
    end = int(np.argmin(verts[:, 0]))
    sol = [end]
    while sol[-1] != 0:
        sol.append(int(parents[sol[-1]]))
    return TreeDrawing(vertices=verts, edges=edges, edge_paths=tuple(world),
                       edge_modes=tuple(label), solution=tuple(reversed(sol)))
