"""Static figures of the mechanics and of plans, in the manner of the paper's Figs. 4-7.

Everything is computed from the model (:mod:`contact_modes`): nothing is typed in by hand.
The figures are plain :class:`matplotlib.figure.Figure` objects on an Agg canvas (no pyplot,
no global state); save them with :func:`save_figure` or ``fig.savefig``.

- :func:`wrench` -- wrench space (paper Fig. 4a/5a/6a): limit surface, force rays, WS, WS∩LS arc.
- :func:`motion` -- motion space (Fig. 4b/5b/6b): WMS, EMS, their sum's ``omega = 0`` section (the
  exact motion cone) and the linear-cone approximation.
- :func:`robust` -- the cones at the vertices of the uncertainty box and their intersection
  (Fig. 7b/c).
- :func:`plan_figure` -- a planned trajectory with its per-step directions and cones (Fig. 7d).

Every drawn quantity that a test may want to read back carries a ``gid`` (see :data:`GIDS` and
:func:`find_artists`): cone wedges are :class:`matplotlib.patches.Wedge` patches whose
``theta1``/``theta2`` are the cone edges in degrees, lines carry their data in the model's units.

Sign convention (MECHANICS.md sections 3-5): ``W`` is the load on the object from gravity and
the environment, ``v_h = alpha W / tau`` the object's twist relative to the gripper, and the
gripper twist is ``v_g = v_w - v_h``. The paper's WMS is the set of ``-v_h`` (its ``w_h`` is the
gripper's wrench on the object, ``-W``), so the WMS drawn here is ``alpha (-W) / tau`` and the
motion cone is exactly the ``omega = 0`` section of ``WMS + EMS``.
"""

from __future__ import annotations

import math
import os
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Wedge
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # also registers the "3d" projection

from contact_modes import (
    ModeError,
    Scenario,
    linear_motion_cone,
    motion_cone_result,
    rot,
    vertex_oracle,
)
from contact_modes import _kernel as K
from contact_modes.cones import STATUS_TEXT, Cone, ConeResult, wrap_angle
from contact_modes.kinematics import ArcSolver
from rrt_inhand.errors import ScenarioError
from rrt_inhand.formats.angles import cone_deg

GIDS = {
    "wrench": ("limit-surface", "gravity", "ray-w1", "ray-w2", "ws-patch", "ws-ls-arc",
               "ws-ls-arc-inadmissible", "ws-ls-point"),
    "motion": ("wms", "ems", "ems-slide", "ems-plane-1", "ems-plane-2", "exact-cone-3d",
               "linear-cone-3d", "exact-cone", "linear-cone", "arc-directions"),
    "robust": ("vertex-cone-<i>", "vertex-cone-2-<i>", "nominal-cone", "robust-cone"),
    "plan": ("object-<i>", "gripper-path", "directions", "cone-lo", "cone-hi", "direction",
             "grasp-path"),
}
"""The ``gid`` of every artist a test or a caller may look up, per figure."""

FIGURE_FORMATS = (".png", ".pdf", ".svg")
"""File types :func:`save_figure` writes."""

# the paper's colours
C_LS = "0.55"
C_RAY = "#e75480"
C_ARC = "#d62728"
C_GRAVITY = "#1f4fd6"
C_WMS = "#f2c21b"
C_EMS = "#1f4fd6"
C_PLANE = "#2ca02c"
C_EXACT = "0.3"
C_NOMINAL = "0.78"
C_LINEAR = "#d62728"


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------

def _new_figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _state(scn: Scenario, angle: float | None, grasp) -> tuple[float, tuple[float, float]]:
    """Object angle (rad) and grasp centre (m, object frame), defaulting to the task's start."""
    if not isinstance(scn, Scenario):
        raise TypeError("scenario must be a contact_modes.Scenario (see rrt_inhand.load_scenario)")
    a = scn.task.start_angle if angle is None else float(angle)
    if not math.isfinite(a):
        raise ScenarioError("angle", angle, "a finite object angle in rad")
    if grasp is None:
        g = scn.grasp.position
    else:
        g = (float(grasp[0]), float(grasp[1]))
        if not all(math.isfinite(x) for x in g):
            raise ScenarioError("grasp", grasp, "a finite point (m, object frame)")
    return a, (float(g[0]), float(g[1]))


def _solver(scn: Scenario, angle: float, grasp, mode) -> ArcSolver:
    sol = ArcSolver(scn, angle, grasp, mode or scn.mode)
    if sol.status not in (K.OK, K.CANNOT_HOLD, K.CONTRADICTION):
        raise ModeError(f"{scn.name}: {STATUS_TEXT.get(sol.status, sol.status)}")
    return sol


def _has_arc(sol: ArcSolver) -> bool:
    return sol.status == K.OK and sol.kind != K.KIND_SLIDE1


def _ray_exit(G: np.ndarray, w: np.ndarray, tau: np.ndarray) -> float | None:
    """Positive ``s`` with ``G + s w`` on the limit surface (None if G is outside it)."""
    d = 1.0 / tau
    a, b, c = np.sum(d * w * w), np.sum(d * w * G), np.sum(d * G * G) - 1.0
    if c >= 0 or a <= 0:
        return None
    return float((-b + math.sqrt(b * b - a * c)) / a)


def _wrap(text: str, width: int = 64) -> str:
    return "\n".join(textwrap.wrap(text, width))


def _deg(x: float) -> float:
    return math.degrees(x)


def _angle_title(scn: Scenario, angle: float, grasp) -> str:
    return (f"{scn.name}: $\\varphi$ = {_deg(angle):.1f}°, grasp ({grasp[0] * 1e3:.1f}, "
            f"{grasp[1] * 1e3:.1f}) mm")


def _cone_text(c: Cone | None) -> str:
    if c is None:
        return "∅"
    lo, hi = cone_deg(c.lo, c.hi, 2)
    return f"[{lo:.2f}°, {hi:.2f}°]"


def find_artists(fig: Figure, gid: str) -> list[Artist]:
    """Every artist of ``fig`` whose gid is ``gid`` (in drawing order)."""
    return [a for a in fig.findobj(lambda x: x.get_gid() == gid)]


def find_artist(fig: Figure, gid: str) -> Artist:
    """The one artist with gid ``gid``; raises :class:`LookupError` when there is not exactly one."""
    found = find_artists(fig, gid)
    if len(found) != 1:
        raise LookupError(f"{len(found)} artists with gid {gid!r}")
    return found[0]


def wedge_cone(w: Wedge) -> tuple[float, float]:
    """The cone ``(lo, hi)`` (rad) a wedge patch of these figures shows."""
    return math.radians(w.theta1), math.radians(w.theta2)


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = 150) -> Path:
    """Write ``fig`` to ``path`` (.png, .pdf or .svg, chosen by the suffix); return the path."""
    p = Path(path)
    if p.suffix.lower() not in FIGURE_FORMATS:
        raise ValueError(f"figure file {str(p)!r}: expected a name ending in "
                         f"{', '.join(FIGURE_FORMATS)}")
    if not (isinstance(dpi, int) and 10 <= dpi <= 1200):
        raise ValueError(f"dpi: got {dpi!r}, expected an int in [10, 1200]")
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi, facecolor="white")
    return p


def _wedge(ax, cone: Cone, r: float, gid: str, **kw) -> Wedge:
    w = Wedge((0.0, 0.0), r, _deg(cone.lo), _deg(cone.hi), gid=gid, **kw)
    ax.add_patch(w)
    return w


def _unit_circle(ax, r: float = 1.0) -> None:
    t = np.linspace(0, 2 * math.pi, 361)
    ax.plot(r * np.cos(t), r * np.sin(t), color="0.8", lw=0.6, zorder=0)
    ax.axhline(0.0, color="0.6", lw=0.6, ls="--", zorder=0)
    ax.axvline(0.0, color="0.6", lw=0.6, ls="--", zorder=0)
    ax.set_aspect("equal")
    ax.set_xlim(-1.25, 1.25)
    ax.set_ylim(-1.25, 1.25)


def _intervals_complement(pieces: np.ndarray, a: float, b: float) -> list[tuple[float, float]]:
    """Parts of ``[a, b]`` not covered by the sorted, disjoint ``pieces``."""
    out, cur = [], a
    for p0, p1 in sorted(map(tuple, pieces)):
        if p0 > cur + 1e-12:
            out.append((cur, p0))
        cur = max(cur, p1)
    if b > cur + 1e-12:
        out.append((cur, b))
    return out


def _loads_on_arc(sol: ArcSolver, th: np.ndarray) -> np.ndarray:
    """Loads ``W`` (n, 3) on the WS∩LS arc at ellipse parameters ``th``."""
    t = sol.t_at(th)
    return sol.L[0] + t[:, :1] * sol.L[1] + t[:, 1:] * sol.L[2]


# ------------------------------------------------------------------------------------------
# wrench space (paper Figs. 4a, 5a, 6a)
# ------------------------------------------------------------------------------------------

def wrench(scn: Scenario, angle: float | None, grasp=None, mode=None) -> Figure:
    """Wrench space at object angle ``angle`` (rad; ``None``: the task's start) and grasp
    ``grasp`` (m, object frame; ``None``: the scenario's).

    Grey wireframe: the grasp limit surface (eq. 1, semi-axes ``sqrt(tau)``); blue: gravity
    ``G`` from the origin; pink: the force rays ``w1``, ``w2`` from ``G`` up to the limit
    surface and the WS patch they span (eq. 3); thick red: the WS∩LS arc (eq. 4), dotted where
    it is inadmissible (``omega W_m <= 0``: no rotation in the mode's sense). Axes in N and N m.
    """
    a, g = _state(scn, angle, grasp)
    sol = _solver(scn, a, g, mode)
    G, w1, w2 = sol.L[0].copy(), sol.L[1].copy(), sol.L[2].copy()
    tau = sol.tau
    fig = _new_figure((6.4, 5.6))
    ax = fig.add_subplot(projection="3d")

    # limit surface
    u, v = np.meshgrid(np.linspace(0, 2 * math.pi, 37), np.linspace(0, math.pi, 19))
    sq = np.sqrt(tau)
    ax.plot_wireframe(sq[0] * np.cos(u) * np.sin(v), sq[1] * np.sin(u) * np.sin(v),
                      sq[2] * np.cos(v), color=C_LS, lw=0.35, alpha=0.6, label="LS (eq. 1)",
                      gid="limit-surface")
    # gravity
    ax.plot([0, G[0]], [0, G[1]], [0, G[2]], color=C_GRAVITY, lw=2.5, label="gravity G",
            gid="gravity")
    ax.scatter([G[0]], [G[1]], [G[2]], color=C_GRAVITY, s=12)

    rays = [w1] if sol.kind == K.KIND_SLIDE1 else [w1, w2]
    for k, w in enumerate(rays, start=1):
        s = _ray_exit(G, w, tau)
        if s is None:  # grasp cannot hold: draw the ray to the LS's scale
            s = 0.6 * sq[0] / max(float(np.linalg.norm(w[:2])), 1e-9)
        p = G[None, :] + np.array([0.0, s])[:, None] * w[None, :]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=C_RAY, lw=1.6,
                label="force rays $w_1$, $w_2$" if k == 1 else None, gid=f"ray-w{k}")

    if _has_arc(sol):
        th0, ln = float(sol.arc[6]), float(sol.arc[7])
        th = np.linspace(th0, th0 + ln, 241)
        Wa = _loads_on_arc(sol, th)
        # WS patch inside the LS: G + r t(th) W for r in [0, 1] (t = 0 lies inside the LS)
        r = np.linspace(0.0, 1.0, 12)[:, None, None]
        P = G + r * (Wa - G)[None, :, :]
        ax.plot_surface(P[..., 0], P[..., 1], P[..., 2], color=C_RAY, alpha=0.22, lw=0,
                        shade=False, label="WS (eq. 3)", gid="ws-patch")
        first = True
        for p0, p1 in sol.pieces:
            tt = np.linspace(p0, p1, max(8, int(240 * (p1 - p0) / ln)))
            W = _loads_on_arc(sol, tt)
            ax.plot(W[:, 0], W[:, 1], W[:, 2], color=C_ARC, lw=3.5, solid_capstyle="round",
                    label="WS∩LS arc (admissible)" if first else None, gid="ws-ls-arc")
            first = False
        first = True
        for p0, p1 in _intervals_complement(sol.pieces, th0, th0 + ln):
            tt = np.linspace(p0, p1, max(8, int(240 * (p1 - p0) / ln)))
            W = _loads_on_arc(sol, tt)
            ax.plot(W[:, 0], W[:, 1], W[:, 2], color=C_ARC, lw=2.5, ls=":",
                    label="WS∩LS arc, $\\omega W_m \\leq 0$" if first else None,
                    gid="ws-ls-arc-inadmissible")
            first = False
    elif sol.kind == K.KIND_SLIDE1 and sol.status == K.OK:
        Ws = G + sol.s_star * w1
        ax.scatter([Ws[0]], [Ws[1]], [Ws[2]], color=C_ARC, s=40, label="WS∩LS point",
                   gid="ws-ls-point")

    ax.set_xlabel("$f_x$ (N)")
    ax.set_ylabel("$f_y$ (N)")
    ax.set_zlabel("$m_z$ (N m)")
    ax.set_box_aspect((1.0, 1.0, 0.9))
    ax.view_init(elev=18, azim=-62)
    ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    note = ""
    if sol.status in (K.CANNOT_HOLD, K.CONTRADICTION):
        note = "\n" + STATUS_TEXT[sol.status]
    elif _has_arc(sol) and len(sol.pieces) == 0:
        note = "\nno admissible arc point: the motion cone is empty"
    ax.set_title(f"Wrench space  {_angle_title(scn, a, g)}{note}", fontsize=9)
    return fig


# ------------------------------------------------------------------------------------------
# motion space (paper Figs. 4b, 5b, 6b)
# ------------------------------------------------------------------------------------------

def _disp(v: np.ndarray, ell: float) -> np.ndarray:
    """Twists (…, 3) to display coordinates ``(vx, vy, ell * omega)``, each row of unit length."""
    d = np.asarray(v, dtype=float) * np.array([1.0, 1.0, ell])
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    return d / np.where(n > 0, n, 1.0)


def _fan3d(ax, cone: Cone, r: float, gid: str, color: str, alpha: float, label: str) -> None:
    t = np.linspace(cone.lo, cone.hi, max(3, int(_deg(cone.width)) + 2))
    verts = [[(0.0, 0.0, 0.0)] + [(r * math.cos(x), r * math.sin(x), 0.0) for x in t]]
    poly = Poly3DCollection(verts, facecolor=color, edgecolor=color, alpha=alpha, lw=0.8,
                            label=label)
    poly.set_gid(gid)
    ax.add_collection3d(poly)


def motion(scn: Scenario, angle: float | None, grasp=None, mode=None) -> Figure:
    """Motion space and motion cone at object angle ``angle`` (rad) and grasp ``grasp`` (m).

    Left, 3-D, twist space ``(v_x, v_y, ell omega)`` with ``ell = |e_xy|`` (m, so that the EMS
    ray sits at 45 degrees; rays drawn at unit length): yellow the WMS ``alpha (-W)/tau`` over
    the WS∩LS arc (eq. 5), blue the EMS ray ``beta e`` (two rays for one sliding contact),
    green the planes spanned by the EMS and the WMS's edge rays; in the ``omega = 0`` plane the
    exact motion cone (dark grey, Sec. III-C) and the linear-cone approximation (red).
    Right, the ``omega = 0`` plane from above: the same two cones as wedges (``theta1``,
    ``theta2`` = the cone edges in degrees; exact at radius 1, linear at 0.8), and the
    directions ``d(W)`` of admissible arc points (small dots at radius 1.08).
    """
    a, g = _state(scn, angle, grasp)
    m = mode or scn.mode
    sol = _solver(scn, a, g, m)
    exact = motion_cone_result(scn, a, g, m)
    linear = linear_motion_cone(scn, a, g, m) if sol.status == K.OK else None
    tau = sol.tau
    fig = _new_figure((11.0, 5.2))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)

    have_e = sol.status in (K.OK, K.CANNOT_HOLD)
    e = sol.L[3].copy() if have_e else np.array([0.0, 0.0, float(m.omega)])
    ell = float(np.hypot(e[0], e[1])) if have_e and np.hypot(e[0], e[1]) > 1e-9 else 0.05

    # omega = 0 plane
    sq = [(-1.1, -1.1, 0), (1.1, -1.1, 0), (1.1, 1.1, 0), (-1.1, 1.1, 0)]
    plane = Poly3DCollection([sq], facecolor="0.93", edgecolor="0.8", alpha=0.35, lw=0.5)
    ax.add_collection3d(plane)

    wms_ends: list[np.ndarray] = []
    if _has_arc(sol):
        th0, ln = float(sol.arc[6]), float(sol.arc[7])
        th = np.linspace(th0, th0 + ln, 181)
        rays = _disp(-_loads_on_arc(sol, th) / tau, ell)
        r = np.linspace(0.0, 1.0, 8)[:, None, None]
        P = r * rays[None, :, :]
        ax.plot_surface(P[..., 0], P[..., 1], P[..., 2], color=C_WMS, alpha=0.45, lw=0,
                        shade=False, label="WMS $\\alpha(-W)\\oslash\\tau$", gid="wms")
        ax.plot(rays[:, 0], rays[:, 1], rays[:, 2], color="#b8860b", lw=1.0)
        wms_ends = [rays[0], rays[-1]]
    elif sol.kind == K.KIND_SLIDE1 and sol.status == K.OK:
        Ws = sol.L[0] + sol.s_star * sol.L[1]
        ray = _disp(-Ws / tau, ell)
        ax.plot([0, ray[0]], [0, ray[1]], [0, ray[2]], color="#b8860b", lw=2.5,
                label="WMS ray $\\alpha(-W^*)\\oslash\\tau$", gid="wms")
        wms_ends = [ray]

    if have_e:
        ed = _disp(e, ell)
        ax.plot([0, ed[0]], [0, ed[1]], [0, ed[2]], color=C_EMS, lw=2.5, label="EMS ray $\\beta e$",
                gid="ems")
        if sol.kind == K.KIND_SLIDE1 and sol.status == K.OK:
            sd = _disp(np.array([sol.slide_dir[0], sol.slide_dir[1], 0.0]), ell)
            ax.plot([0, sd[0]], [0, sd[1]], [0, sd[2]], color=C_EMS, lw=2.5, ls="--",
                    label="EMS slide ray", gid="ems-slide")
            fan = Poly3DCollection([[(0, 0, 0), tuple(ed), tuple(sd)]], facecolor=C_EMS,
                                   alpha=0.15, lw=0)
            ax.add_collection3d(fan)
        for k, wr in enumerate(wms_ends, start=1):
            tri = Poly3DCollection([[(0, 0, 0), tuple(ed), tuple(wr)]], facecolor=C_PLANE,
                                   edgecolor=C_PLANE, alpha=0.18, lw=0.5,
                                   label="EMS ⊕ WMS edge planes" if k == 1 else None)
            tri.set_gid(f"ems-plane-{k}")
            ax.add_collection3d(tri)

    if exact.cone is not None:
        _fan3d(ax, exact.cone, 1.0, "exact-cone-3d", C_EXACT, 0.75, "motion cone $\\Theta_g$")
    if linear is not None:
        _fan3d(ax, linear, 0.8, "linear-cone-3d", C_LINEAR, 0.45, "linear-cone approx.")
    ax.set_xlim(-1.1, 1.1)
    ax.set_ylim(-1.1, 1.1)
    ax.set_zlim(-1.1, 1.1)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_ticks([-1.0, 0.0, 1.0])
    ax.set_xlabel("$v_x$")
    ax.set_ylabel("$v_y$")
    ax.set_zlabel(f"$\\ell\\,\\omega$  ($\\ell$ = {ell * 1e3:.0f} mm)")
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=22, azim=-58)
    ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    ax.set_title("Motion space (rays at unit length)", fontsize=9)

    # omega = 0 plane, from above
    _unit_circle(ax2)
    if exact.cone is not None:
        _wedge(ax2, exact.cone, 1.0, "exact-cone", facecolor=C_EXACT, alpha=0.7,
               edgecolor="0.15", lw=1.0, label=f"exact $\\Theta_g$ {_cone_text(exact.cone)}")
    if linear is not None:
        _wedge(ax2, linear, 0.8, "linear-cone", facecolor=C_LINEAR, alpha=0.45,
               edgecolor=C_LINEAR, lw=1.0, label=f"linear approx. {_cone_text(linear)}")
    if sol.status == K.OK and sol.kind != K.KIND_SLIDE1 and len(sol.pieces):
        d = sol.directions_at(sol.sample(240))
        ang = np.arctan2(d[:, 1], d[:, 0])
        ax2.plot(1.08 * np.cos(ang), 1.08 * np.sin(ang), ".", ms=1.5, color="k",
                 label="directions $d(W)$ of admissible arc points", gid="arc-directions")
    ax2.text(0.0, -1.18, "$v_y > 0$ above the dashed line lifts the object off a floor",
             ha="center", fontsize=7, color="0.4")
    ax2.set_xlabel("gripper $v_x$")
    ax2.set_ylabel("gripper $v_y$")
    if ax2.get_legend_handles_labels()[0]:
        ax2.legend(loc="upper left", fontsize=7, framealpha=0.85)
    else:
        ax2.text(0.0, 0.15, "$\\Theta_g = \\emptyset$", ha="center", fontsize=16, color="0.3")
    why = "" if exact.cone is not None else "\n" + _wrap(f"$\\Theta_g$ = ∅: {exact.reason}")
    ax2.set_title(f"$\\omega$ = 0 plane: motion cones{why}", fontsize=9)
    fig.suptitle(f"Motion space  {_angle_title(scn, a, g)}", fontsize=10)
    return fig


# ------------------------------------------------------------------------------------------
# robust cone (paper Fig. 7b, 7c)
# ------------------------------------------------------------------------------------------

def robust(scn: Scenario, angle: float | None, grasp=None, mode=None) -> Figure:
    """Cones at the ``2^n`` vertices of the uncertainty box and their intersection (eq. 13).

    Left: every non-empty vertex cone as a thin wedge (gid ``vertex-cone-<i>``, ``i`` the
    vertex's row in ``vertex_oracle(scn).params.z``). Right: the nominal cone (light grey,
    radius 1) and the robust cone (dark grey, radius 0.8) over the vertex cones' outlines
    (gid ``vertex-cone-2-<i>``). Wedge ``theta1``/``theta2`` are the cone edges in degrees.
    """
    a, g = _state(scn, angle, grasp)
    m = mode or scn.mode
    orc = vertex_oracle(scn, m)
    lo, hi, st = orc.cones(a, g)
    rob: ConeResult = orc.intersection(a, g)
    nom: ConeResult = motion_cone_result(scn, a, g, m)
    n = len(lo)
    ok = np.isfinite(lo) & np.isfinite(hi)
    fig = _new_figure((11.0, 5.4))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    _unit_circle(ax1)
    _unit_circle(ax2)
    colors = colormaps["viridis"](np.linspace(0.0, 0.9, max(n, 1)))
    for i in np.nonzero(ok)[0]:
        c = Cone(float(lo[i]), float(hi[i]))
        _wedge(ax1, c, 1.0 - 0.45 * i / max(n, 1), f"vertex-cone-{i}", facecolor=colors[i],
               alpha=0.035, edgecolor=colors[i], lw=0.7)
        _wedge(ax2, c, 1.05, f"vertex-cone-2-{i}", fill=False, edgecolor=colors[i], lw=0.4,
               alpha=0.6)
    if nom.cone is not None:
        _wedge(ax2, nom.cone, 1.0, "nominal-cone", facecolor=C_NOMINAL, alpha=0.9,
               edgecolor="0.6", lw=0.8, label=f"nominal {_cone_text(nom.cone)}")
    if rob.cone is not None:
        _wedge(ax2, rob.cone, 0.8, "robust-cone", facecolor=C_EXACT, alpha=0.9,
               edgecolor="0.1", lw=1.0, label=f"robust (eq. 13) {_cone_text(rob.cone)}")
    n_empty = int((~ok).sum())
    ax1.set_title(f"Cones at the {n} vertices of the uncertainty box"
                  + (f"\n{n_empty} empty" if n_empty else ""), fontsize=9)
    why = "" if rob.cone is not None else "\n" + _wrap(f"robust cone = ∅: {rob.reason}")
    ax2.set_title(f"Robust cone (dark) and nominal cone (light){why}", fontsize=9)
    ax2.legend(loc="upper left", fontsize=7, framealpha=0.85)
    for ax in (ax1, ax2):
        ax.set_xlabel("gripper $v_x$")
        ax.set_ylabel("gripper $v_y$")
    fig.suptitle(f"Robust motion cone  {_angle_title(scn, a, g)}", fontsize=10)
    return fig


# ------------------------------------------------------------------------------------------
# plan (paper Fig. 7d)
# ------------------------------------------------------------------------------------------

def strided(n: int, max_count: int) -> np.ndarray:
    """Indices ``0, k, 2k, ... < n`` with ``k`` the least stride giving at most ``max_count``."""
    k = max(1, math.ceil(n / max(1, max_count)))
    return np.arange(0, n, k)


def _unwrapped_cones(steps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-step cone edges and direction (rad), continuous across steps (no 2 pi jumps)."""
    lo = np.array([s.cone[0] for s in steps])
    hi = np.array([s.cone[1] for s in steps])
    lo_u = np.unwrap(lo)
    hi_u = lo_u + (hi - lo)
    mid = 0.5 * (lo_u + hi_u)
    th = np.array([mid[i] + wrap_angle(s.theta - mid[i]) for i, s in enumerate(steps)])
    return lo_u, hi_u, th


def _surface_strip(ax, point, normal, lo, hi, depth) -> None:
    """An environment surface across the box [lo, hi]: its line and a hatched material strip."""
    p, n = np.asarray(point, float), np.asarray(normal, float)
    t = np.array([n[1], -n[0]])
    span = 2.0 * float(np.linalg.norm(hi - lo)) + float(np.linalg.norm(p - 0.5 * (lo + hi)))
    a, b = p - span * t, p + span * t
    ax.add_patch(Polygon([a, b, b - depth * n, a - depth * n], closed=True, facecolor="0.85",
                         edgecolor="0.5", hatch="///", lw=0.0, zorder=1))
    ax.plot([a[0], b[0]], [a[1], b[1]], color="0.35", lw=1.2, zorder=2)


def plan_figure(plan: Any, max_outlines: int = 12, max_arrows: int = 20) -> Figure:
    """A plan (:class:`rrt_inhand.Plan` or its JSON dict) in the manner of paper Fig. 7d.

    Left, the world (m): environment, the object's outline at ``<= max_outlines`` steps
    (gid ``object-<i>``, ``i`` the step; the final pose ``object-final``), the gripper (grasp
    centre) path (gid ``gripper-path``) and each step's direction as a short arrow at its start
    (a quiver, gid ``directions``; steps :func:`strided` ``(n, max_arrows)``).
    Middle, the cone edges per step against the object angle (deg; gids ``cone-lo``,
    ``cone-hi``) with the chosen direction (gid ``direction``), unwrapped to be continuous.
    Right, the grasp centre's path in the object frame (mm, gid ``grasp-path``): the in-hand slip.
    """
    if isinstance(plan, dict):
        from rrt_inhand.formats.plan import plan_from_dict

        plan = plan_from_dict(plan)
    scn: Scenario = plan.scenario
    steps = plan.steps
    n = len(steps)
    V = scn.object.vertices_array
    angles = np.array([s.angle for s in steps] + [plan.final.angle])
    grasps = np.array([s.grasp for s in steps] + [plan.final.grasp])
    grip = np.array([s.gripper_world for s in steps] + [plan.final.gripper_world])
    polys = []
    for k in range(n + 1):
        R = rot(float(angles[k]))
        origin = grip[k] - R @ grasps[k]
        polys.append(origin + V @ R.T)
    allp = np.concatenate(polys + [grip])
    lo_b, hi_b = allp.min(axis=0), allp.max(axis=0)
    ext = float(np.max(hi_b - lo_b))
    pad = 0.12 * ext
    lo_v, hi_v = lo_b - pad, hi_b + pad

    fig = _new_figure((15.0, 5.0))
    gs = fig.add_gridspec(1, 3, width_ratios=(1.25, 1.25, 0.8))
    axw, axc, axg = fig.add_subplot(gs[0]), fig.add_subplot(gs[1]), fig.add_subplot(gs[2])

    # world
    for s in scn.surfaces:
        _surface_strip(axw, s.point, s.normal, lo_v, hi_v, 0.04 * ext)
    centroid = polys[0].mean(axis=0)
    for c in scn.corners:
        p = np.asarray(c.point, float)
        sgn = np.where(centroid - p >= 0, 1.0, -1.0)
        b = 0.15 * ext
        axw.add_patch(Polygon([p, p - [sgn[0] * b, 0], p - sgn * b, p - [0, sgn[1] * b]],
                              closed=True, facecolor="0.8", edgecolor="0.4", hatch="///",
                              zorder=1))
    blues = colormaps["Blues"]
    idx = list(strided(n, max_outlines))
    for j, k in enumerate(idx):
        axw.add_patch(Polygon(polys[k], closed=True, fill=False,
                              edgecolor=blues(0.35 + 0.55 * j / max(len(idx), 1)),
                              lw=1.6 if k == 0 else 0.8, gid=f"object-{k}", zorder=3))
    axw.add_patch(Polygon(polys[n], closed=True, fill=False, edgecolor="#08306b", lw=1.6,
                          gid="object-final", zorder=3))
    axw.plot(grip[:, 0], grip[:, 1], color="k", lw=1.4, label="gripper path", gid="gripper-path",
             zorder=4)
    ai = strided(n, max_arrows)
    th = np.array([steps[i].theta for i in ai])
    L = 0.08 * ext
    q = axw.quiver(grip[ai, 0], grip[ai, 1], L * np.cos(th), L * np.sin(th), angles="xy",
                   scale_units="xy", scale=1.0, color=C_ARC, width=0.0025, headwidth=4,
                   headlength=5, zorder=3.5,
                   label="step direction")
    q.set_gid("directions")
    axw.set_xlim(lo_v[0], hi_v[0])
    axw.set_ylim(lo_v[1], hi_v[1])
    axw.set_aspect("equal")
    axw.set_xlabel("x (m)")
    axw.set_ylabel("y (m)")
    axw.legend(loc="best", fontsize=7)
    axw.set_title(f"{scn.name}: {'robust' if plan.robust else 'nominal'} plan, "
                  f"{_deg(angles[0]):.0f}° → {_deg(angles[-1]):.0f}°, {n} steps", fontsize=9)

    # cones vs angle
    lo_u, hi_u, th_u = _unwrapped_cones(steps)
    x = np.degrees(angles[:-1])
    axc.fill_between(x, np.degrees(lo_u), np.degrees(hi_u), color=C_NOMINAL, alpha=0.8,
                     label="planning cone")
    axc.plot(x, np.degrees(lo_u), color="0.3", lw=1.0, label="cone edges", gid="cone-lo")
    axc.plot(x, np.degrees(hi_u), color="0.3", lw=1.0, gid="cone-hi")
    axc.plot(x, np.degrees(th_u), color=C_ARC, lw=1.4, marker=".", ms=3, label="chosen direction",
             gid="direction")
    k0 = 0
    for si, seg in enumerate(plan.segments):
        if si > 0:
            axc.axvline(x[k0], color="0.5", lw=0.8, ls="--")
        axc.text(x[k0], 1.0, " " + seg.mode.label(), transform=axc.get_xaxis_transform(),
                 fontsize=6, va="bottom", rotation=0, color="0.3", clip_on=False)
        k0 += len(seg.steps)
    if n > 1 and angles[-1] < angles[0]:
        axc.invert_xaxis()  # time runs left to right
    axc.set_xlabel("object angle $\\varphi$ (deg)")
    axc.set_ylabel("gripper direction (deg)")
    axc.legend(loc="best", fontsize=7)
    margin = round(_deg(plan.least_margin()), 3) + 0.0  # no "-0.000"
    axc.set_title(f"cones and directions (least margin {margin:.3f}°)", fontsize=9, pad=14)

    # grasp path in the object frame
    gm = (grasps - grasps[0]) * 1e3
    axg.plot(gm[:, 0], gm[:, 1], color="#08519c", lw=1.4, gid="grasp-path")
    axg.plot(gm[0, 0], gm[0, 1], "o", color="#08519c", ms=4, label="start")
    axg.plot(gm[-1, 0], gm[-1, 1], "s", color="#08306b", ms=4, label="end")
    axg.set_aspect("equal", adjustable="datalim")
    axg.set_xlabel("grasp x − start (mm, object frame)")
    axg.set_ylabel("grasp y − start (mm)")
    axg.legend(loc="best", fontsize=7)
    axg.set_title(f"in-hand slip {plan.total_slip() * 1e3:.2f} mm", fontsize=9)
    return fig


FIGURES = {"wrench": wrench, "motion": motion, "robust": robust}
"""The scenario figures by name (the plan figure is :func:`plan_figure`)."""


__all__ = [
    "FIGURES",
    "FIGURE_FORMATS",
    "GIDS",
    "find_artist",
    "find_artists",
    "motion",
    "plan_figure",
    "robust",
    "save_figure",
    "strided",
    "wedge_cone",
    "wrench",
]
