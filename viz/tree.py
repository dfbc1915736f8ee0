"""A search tree drawn twice: in the world (grasp-centre paths) and in state space.

The tree value is plain: vertices are states ``[phi (rad), gx, gy (m, object frame)]``, edges
are ``(parent, child)`` vertex indices, each edge carries the world path of the grasp centre
along it (``(k, 2)``, m) and a contact-mode label. Edges are coloured by mode, the solution
path is emphasised with a ribbon. The state-space drawing has two panels placed to the right of
the world drawing, as tall together as the world drawing: object angle (deg, horizontal,
increasing to the right) against the grasp offset ``gx`` (top) and ``gy`` (bottom) in mm, with
frames, round ticks and numbers, axis titles, the start state, the goal angle (and goal grasp),
the tree faint in its mode colours with its vertices as dots, and the solution as a ribbon.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np

from rrt_inhand.formats.tree import SearchTree

from .scene import (
    Canvas,
    Style,
    disc_mesh,
    draw_label,
    hex_to_rgb,
    label_width,
    ribbon_mesh,
    ring_mesh,
    segments_object,
)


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


def nice_ticks(lo: float, hi: float, target: int = 5) -> np.ndarray:
    """Round tick values (1, 2, 2.5 or 5 times a power of ten apart) inside ``[lo, hi]``."""
    span = hi - lo
    if not span > 0:
        return np.array([lo])
    raw = span / max(target, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks = np.arange(first, hi + 1e-9 * step, step)
    return np.round(ticks / step) * step


def _tick_text(values: np.ndarray) -> list[str]:
    """Tick labels with the fewest decimals (up to 3) that tell the values apart."""
    vals = np.round(np.asarray(values, dtype=float), 9) + 0.0  # no "-0"
    for dec in range(0, 4):
        texts = [f"{v:.{dec}f}" for v in vals]
        if len(set(texts)) == len(texts) and np.allclose([float(t) for t in texts], vals,
                                                         atol=1e-9 + 1e-6 * np.ptp(vals)):
            return texts
    return [f"{v:.3g}" for v in vals]


PANEL_LEFT = 0.24
"""Room (fraction of the panel block's height) left of the panels for tick numbers and titles."""
PANEL_GAP = 0.13
PANEL_BOTTOM = 0.15


def state_panels(tree: SearchTree | None, world_lo: np.ndarray, world_hi: np.ndarray,
                 states: np.ndarray | None = None, goal_angle: float | None = None
                 ) -> tuple[StatePanel, StatePanel]:
    """The two state-space panels (grasp x on top, grasp y below) to the right of the world box.

    The panels, the gap between them and their axes form a block as tall as the world box (at
    least half as tall as the box is wide), centred on it vertically. The ranges cover the
    tree's vertices, the ``states`` (n, 3) ``[phi, gx, gy]`` (e.g. a plan's) and the goal angle.
    """
    height = max(float(world_hi[1] - world_lo[1]), 0.5 * float(world_hi[0] - world_lo[0]))
    y_mid = 0.5 * float(world_lo[1] + world_hi[1])
    pts = [np.zeros((0, 3))]
    if tree is not None and len(tree.vertices):
        pts.append(np.asarray(tree.vertices, dtype=float)[:, :3])
    if states is not None and len(states):
        pts.append(np.asarray(states, dtype=float)[:, :3])
    allp = np.concatenate(pts)
    if len(allp):
        angles = allp[:, 0] if goal_angle is None else np.append(allp[:, 0], goal_angle)
        a0, a1 = _padded_range(angles, math.radians(1.0))
        gx = _padded_range(allp[:, 1], 1e-3)
        gy = _padded_range(allp[:, 2], 1e-3)
    else:
        a0, a1, gx, gy = 0.0, 1.0, (0.0, 1.0), (0.0, 1.0)
    gap = PANEL_GAP * height
    x0 = float(world_hi[0]) + PANEL_LEFT * height + 0.04 * height
    x1 = x0 + 1.1 * height
    bottom = y_mid - 0.5 * height + PANEL_BOTTOM * height
    ph = 0.5 * (height - PANEL_BOTTOM * height - gap)
    return (StatePanel(x0, x1, bottom + ph + gap, bottom + 2 * ph + gap, a0, a1, gx[0], gx[1], 0),
            StatePanel(x0, x1, bottom, bottom + ph, a0, a1, gy[0], gy[1], 1))


def faint(color: int, amount: float = 0.5) -> int:
    """``color`` mixed with white (``amount`` of white): how tree edges are drawn."""
    rgb = hex_to_rgb(color) * (1.0 - amount) + amount
    r, g, b = (int(round(255 * x)) for x in rgb)
    return r << 16 | g << 8 | b


def draw_tree(canvas: Canvas, tree: SearchTree, style: Style, view_height: float,
              panels: Sequence[StatePanel] = (), solution_states: np.ndarray | None = None
              ) -> dict[Hashable, int]:
    """Draw the tree in the world and in the given state-space panels; return mode colours.

    World: the grasp-centre path of every edge as line segments in a faint version of the
    edge's mode colour (:func:`faint`), one object per mode (``tree/world/edges/m<k>``, ``k``
    in order of first appearance), at ``style.z_tree``; the solution path as a ribbon
    ``style.solution_width * view_height`` wide in ``style.solution_color``. Panels: each edge
    as a straight faint segment between its end states, the vertices as dots, and the solution
    (``solution_states`` when given, e.g. the plan's, else the tree's) as a ribbon over the
    edges; the vertex dots lie over the ribbon, so a tree along the solution stays visible.
    """
    colors = mode_colors(tree.edge_modes, style.mode_palette)
    mode_index = {m: k for k, m in enumerate(colors)}
    edge_mode = np.array([mode_index[m] for m in tree.edge_modes], dtype=int)
    node = canvas.root["tree"]
    z = style.z_tree
    width = style.solution_width * view_height
    sol = tree.solution_edges()

    # world: every edge's grasp-centre polyline
    counts = np.array([max(len(p) - 1, 0) for p in tree.edge_paths], dtype=int)
    if counts.sum() > 0:
        a = np.concatenate([p[:-1] for p in tree.edge_paths if len(p) > 1])
        b = np.concatenate([p[1:] for p in tree.edge_paths if len(p) > 1])
        seg_mode = np.repeat(edge_mode, counts)
        _by_mode(node["world"]["edges"], a, b, seg_mode, colors, z + 3e-4)
    if sol:
        parts = [tree.edge_paths[i] if fwd else tree.edge_paths[i][::-1] for i, fwd in sol]
        parts = [p for p in parts if len(p)]
        if parts:
            pts, faces = ribbon_mesh(np.concatenate(parts), width, z + 6e-4)
            if len(faces):
                node["world"]["solution"].set_object(
                    mg.TriangularMeshGeometry(pts, faces),
                    mg.MeshBasicMaterial(color=style.solution_color))

    if solution_states is None and len(tree.solution) > 1:
        solution_states = tree.vertices[list(tree.solution)]
    for panel in panels:
        pn = node["state_space"][("gx", "gy")[panel.component]]
        if len(tree.edges):
            pa = panel.map(tree.vertices[tree.edges[:, 0]])
            pb = panel.map(tree.vertices[tree.edges[:, 1]])
            _by_mode(pn["edges"], pa, pb, edge_mode, colors, z + 3e-4)
            dots = np.column_stack([panel.map(tree.vertices), np.full(len(tree.vertices),
                                                                      z + 9e-4)])
            vcol = np.tile(hex_to_rgb(style.vertex_color), (len(dots), 1))
            pn["vertices"].set_object(mg.Points(
                mg.PointsGeometry(dots.T.astype(np.float32), vcol.T.astype(np.float32)),
                mg.PointsMaterial(size=0.9 * width / math.tan(math.radians(0.5 * style.fov_deg)),
                                  color=0xFFFFFF)))
        if solution_states is not None and len(solution_states) > 1:
            pts, faces = ribbon_mesh(panel.map(solution_states), 0.7 * width, z + 6e-4)
            if len(faces):
                pn["solution"].set_object(mg.TriangularMeshGeometry(pts, faces),
                                          mg.MeshBasicMaterial(color=style.solution_color))
    return colors


def _by_mode(node: Any, a: np.ndarray, b: np.ndarray, seg_mode: np.ndarray,
             colors: dict[Hashable, int], z: float) -> None:
    """Segments a[i] -> b[i] as one faint single-colour object per mode: ``node/m<k>``."""
    for k, color in enumerate(colors.values()):
        sel = seg_mode == k
        if sel.any():
            node[f"m{k}"].set_object(segments_object(a[sel], b[sel], faint(color), z))


def draw_panel_axes(canvas: Canvas, panels: Sequence[StatePanel], style: Style) -> None:
    """Frames, ticks, tick numbers (deg, mm) and axis titles of the state-space panels.

    Nodes: ``tree/state_space/<gx|gy>/frame``, ``.../ticks``, ``.../tick_a<i>`` (angle numbers),
    ``.../tick_g<i>`` (grasp numbers), ``.../title_g`` (the grasp axis, rotated) and, below the
    bottom panel, ``.../title_a``.
    """
    z = style.z_tree
    for k, panel in enumerate(panels):
        pn = canvas.root["tree"]["state_space"][("gx", "gy")[panel.component]]
        h = panel.y1 - panel.y0
        big = max(h, 0.5 * (panel.x1 - panel.x0))
        text_h = 0.095 * big
        tick = 0.035 * big
        frame = np.array([[panel.x0, panel.y0], [panel.x1, panel.y0], [panel.x1, panel.y1],
                          [panel.x0, panel.y1]])
        a_t = nice_ticks(math.degrees(panel.a0), math.degrees(panel.a1), 6)
        g_t = nice_ticks(1e3 * panel.g0, 1e3 * panel.g1, 4)
        ua = panel.x0 + (np.radians(a_t) - panel.a0) / (panel.a1 - panel.a0) * (panel.x1 - panel.x0)
        vg = panel.y0 + (1e-3 * g_t - panel.g0) / (panel.g1 - panel.g0) * h
        seg_a = [frame[i] for i in range(4)]
        seg_b = [frame[(i + 1) % 4] for i in range(4)]
        for u in ua:
            seg_a.append(np.array([u, panel.y0]))
            seg_b.append(np.array([u, panel.y0 - tick]))
        for v in vg:
            seg_a.append(np.array([panel.x0, v]))
            seg_b.append(np.array([panel.x0 - tick, v]))
        pn["frame"].set_object(segments_object(np.array(seg_a), np.array(seg_b),
                                               style.axis_color, z))
        for i, (u, text) in enumerate(zip(ua, _tick_text(a_t), strict=True)):
            draw_label(pn[f"tick_a{i}"], text, np.array([u, panel.y0 - tick - 0.75 * text_h]),
                       text_h, z)
        for i, (v, text) in enumerate(zip(vg, _tick_text(g_t), strict=True)):
            w = label_width(text, text_h)
            draw_label(pn[f"tick_g{i}"], text,
                       np.array([panel.x0 - 1.5 * tick - 0.5 * w, v - 0.35 * text_h]), text_h, z)
        name = ("grasp x (mm)", "grasp y (mm)")[panel.component]
        draw_label(pn["title_g"], name,
                   np.array([panel.x0 - 1.5 * tick - label_width("-00.0", text_h) - 0.6 * text_h,
                             0.5 * (panel.y0 + panel.y1)]), text_h, z, angle=0.5 * math.pi)
        if k == len(panels) - 1:
            draw_label(pn["title_a"], "object angle (deg)",
                       np.array([0.5 * (panel.x0 + panel.x1),
                                 panel.y0 - tick - 2.1 * text_h]), text_h, z)


def draw_panel_markers(canvas: Canvas, panels: Sequence[StatePanel], style: Style,
                       start: np.ndarray | None, goal_angle: float | None,
                       goal_grasp: np.ndarray | None = None) -> None:
    """Start (a disc at the state ``[phi, gx, gy]``) and goal (a line at the goal angle, and a
    ring at the goal grasp when the task has one) in every panel: nodes
    ``tree/state_space/<gx|gy>/start`` and ``.../goal``."""
    z = style.z_front
    for panel in panels:
        pn = canvas.root["tree"]["state_space"][("gx", "gy")[panel.component]]
        r = 0.045 * (panel.y1 - panel.y0)
        if start is not None:
            c = panel.map(np.asarray(start, dtype=float)[None])[0]
            pts, faces = disc_mesh(r, z)
            pn["start"].set_object(mg.TriangularMeshGeometry(pts, faces),
                                   mg.MeshBasicMaterial(color=style.start_color))
            pn["start"].set_transform(mtf.translation_matrix([c[0], c[1], 0.0]))
        if goal_angle is not None and panel.a0 <= goal_angle <= panel.a1:
            u = panel.x0 + (goal_angle - panel.a0) / (panel.a1 - panel.a0) * (panel.x1 - panel.x0)
            w = 0.2 * r
            line = np.array([[u, panel.y0], [u, panel.y1]])
            pts, faces = ribbon_mesh(line, w, z - 1e-4)
            pn["goal"]["line"].set_object(mg.TriangularMeshGeometry(pts, faces),
                                          mg.MeshBasicMaterial(color=style.goal_color))
            if goal_grasp is not None:
                g = panel.map(np.array([[goal_angle, goal_grasp[0], goal_grasp[1]]]))[0]
                pts, faces = ring_mesh(1.2 * r, 0.8 * r, z)
                pn["goal"]["grasp"].set_object(mg.TriangularMeshGeometry(pts, faces),
                                               mg.MeshBasicMaterial(color=style.goal_color))
                pn["goal"]["grasp"].set_transform(mtf.translation_matrix([g[0], g[1], 0.0]))


def synthetic_pivot_tree(n_edges: int, seed: int = 0, *, start_angle: float = math.radians(89.0),
                         grasp: Sequence[float] = (0.06, 0.01), grasp_sigma: float = 0.004,
                         points_per_edge: int = 5,
                         modes: Sequence[Hashable] = ("stick", "slide+", "slide-"),
                         ) -> SearchTree:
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
    return SearchTree(vertices=verts, edges=edges, edge_paths=tuple(world),
                       edge_modes=tuple(label), solution=tuple(reversed(sol)))
