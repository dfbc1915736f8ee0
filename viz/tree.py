"""A search tree drawn twice: in the world (grasp-centre paths) and in state space.

The tree value is plain: vertices are states ``[phi (rad), gx, gy (m, object frame)]``, edges
are ``(parent, child)`` vertex indices, each edge carries the world path of the grasp centre
along it (``(k, 2)``, m) and a contact-mode label. Edges are coloured by mode, the solution
path is emphasised with a ribbon. The state-space drawing has two panels placed to the right of
the world drawing, at the world drawing's scale: angle (deg, horizontal) against the grasp
offset ``gx`` (top) and ``gy`` (bottom).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import meshcat.geometry as mg
import numpy as np

from rrt_inhand.formats.tree import SearchTree

from .scene import Canvas, Style, draw_label, hex_to_rgb, ribbon_mesh, segments_object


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


def state_panels(tree: SearchTree, world_lo: np.ndarray, world_hi: np.ndarray,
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


def draw_tree(canvas: Canvas, tree: SearchTree, style: Style, view_height: float,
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
