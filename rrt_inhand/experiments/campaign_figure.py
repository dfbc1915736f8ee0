"""The campaign's figure: success over the uncertainty box, one panel per pair of dimensions.

Each panel is the projection of all draws onto two box coordinates (``z`` in [-1, 1]): the
background is the success fraction of the draws in each cell of a ``bins x bins`` grid (grey:
no draw), the markers are the draws (circle: success; triangle: the mode held but the outcome
is not success, e.g. the task was missed; cross: anything else, e.g. the mode broke). Matplotlib
objects only (no pyplot state), like :mod:`viz.figures`.
"""

from __future__ import annotations

import itertools

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

MAX_PANELS = 15


def success_grid(zi: np.ndarray, zj: np.ndarray, ok: np.ndarray, bins: int) -> np.ndarray:
    """(bins, bins) success fraction of the draws in each cell (NaN where none), indexed
    [row = zj cell, column = zi cell]; coordinates in [-1, 1]."""
    edges = np.linspace(-1.0, 1.0, bins + 1)
    n, _, _ = np.histogram2d(zj, zi, bins=(edges, edges))
    k, _, _ = np.histogram2d(zj[ok], zi[ok], bins=(edges, edges))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, k / np.maximum(n, 1), np.nan)


def axis_label(name: str, half_width: float | None) -> str:
    """``name`` and its box half-width (mm for lengths, plain for friction and mass in kg)."""
    if half_width is None:
        return f"{name} (box coordinate)"
    key = name.split("[")[0]
    if key in ("grasp.position", "object.com") or key.startswith("object.vertices."):
        return f"{name}: z, 1 = {half_width * 1e3:.3g} mm"
    unit = " kg" if key == "object.mass" else (" N" if key == "grasp.force" else "")
    return f"{name}: z, 1 = {half_width:.3g}{unit}"


def success_figure(rows: list[dict], names: list[str], bins: int = 4,
                   half_widths: list[float] | None = None) -> Figure:
    """The figure (see the module docstring) of campaign ``rows`` over box dimensions
    ``names`` (``"<key>[<i>]"``, half-widths ``half_widths`` in SI units for the labels)."""
    hw = list(half_widths) if half_widths is not None else [None] * len(names)
    z = np.array([[float(r[f"z.{n}"]) for n in names] for r in rows]).reshape(len(rows), len(names))
    ok = np.array([r["outcome"] == "success" for r in rows], dtype=bool)
    held = np.array([r.get("mode_kept") is True for r in rows], dtype=bool) & ~ok
    other = ~ok & ~held
    pairs = list(itertools.combinations(range(len(names)), 2))[:MAX_PANELS] or [(0, 0)]
    cols = min(3, len(pairs))
    nrows = -(-len(pairs) // cols)
    fig = Figure(figsize=(3.6 * cols, 3.4 * nrows + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    cmap = _cmap()
    im = None
    for p, (i, j) in enumerate(pairs):
        ax = fig.add_subplot(nrows, cols, p + 1)
        zi = z[:, i]
        zj = z[:, j] if j != i else np.zeros(len(rows))
        grid = success_grid(zi, zj, ok, bins)
        im = ax.imshow(grid, origin="lower", extent=(-1, 1, -1, 1), vmin=0.0, vmax=1.0,
                       cmap=cmap, aspect="auto", gid=f"grid:{names[i]}|{names[j]}")
        ax.scatter(zi[ok], zj[ok], s=14, marker="o", facecolors="none", edgecolors="k",
                   linewidths=0.7, gid="draws:success")
        ax.scatter(zi[held], zj[held], s=16, marker="^", facecolors="none", edgecolors="k",
                   linewidths=0.7, gid="draws:mode-kept")
        ax.scatter(zi[other], zj[other], s=16, marker="x", c="k", linewidths=0.9,
                   gid="draws:other")
        ax.set_xlim(-1.05, 1.05)
        ax.set_ylim(-1.05, 1.05)
        ax.set_xlabel(axis_label(names[i], hw[i]), fontsize=8)
        ax.set_ylabel(axis_label(names[j], hw[j]) if j != i else "", fontsize=8)
        ax.tick_params(labelsize=7)
    if im is not None:
        fig.colorbar(im, ax=fig.axes, shrink=0.8, label="success fraction")
    fig.suptitle(f"success over the uncertainty box: {int(ok.sum())} of {len(rows)} draws "
                 f"(o success; ^ mode kept, task missed or unjudged: {int(held.sum())}; "
                 f"x other: {int(other.sum())})", fontsize=10)
    return fig


def _cmap():
    from matplotlib import colormaps

    return colormaps["RdYlGn"].with_extremes(bad="0.85")
