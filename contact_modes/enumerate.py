"""Contact-mode enumeration at a configuration (paper Sec. III: modes p_i, n_i, CC_i, SL_i).

At a configuration (object angle, grasp, object origin) the *active* contacts are the object
vertices within ``tol`` of an environment surface and the environment corners within ``tol`` of
an object face. A candidate mode is a rotation sense plus a non-empty subset of them (the rest
are broken), each kept contact sticking or sliding ``-1 / +1``. It is *feasible* when

1. the mechanics support it (one sticking, one sliding or two sliding contacts; MECHANICS.md
   sections 3-5: other combinations leave the object no rotation);
2. it is kinematically consistent: the environment motion set (section 4) does not contradict a
   declared slide, and no broken active contact moves into the environment (normal velocity of
   the object's material point at it ``>= -VEL_TOL`` per radian of rotation);
3. its motion cone (section 5, nominal or robust per section 7) is non-empty.

For a single sliding contact the EMS is 2-D (rotation about the contact plus translation
``b * slide * t``, ``b >= 0``); broken active contacts then restrict ``b`` to an interval and
the cone to the directions of the gripper motion over that interval.

Pure mechanics: no I/O. Angles in rad, lengths in m.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from . import _kernel as K
from .cones import (
    STATUS_TEXT,
    Cone,
    ConeResult,
    box_robust_cone,
    intersect_arcs,
    nominal_loads,
    robust_oracle,
)
from .cones import nominal_oracle as _nominal_oracle
from .errors import ModeError
from .geometry import Vec2, rot
from .modes import ContactMode, CornerContact, VertexContact
from .scenario import Scenario

VEL_TOL = 1e-9
"""Normal velocity (m per rad of rotation) below which a broken contact counts as moving into
the environment."""

Config = tuple[float, Vec2, Vec2]
Contact = VertexContact | CornerContact


def as_config(state_or_config) -> Config:
    """``(angle, grasp, origin)`` of a :class:`~contact_modes.kinematics.State` or of a tuple
    ``(angle rad, grasp (m, object frame), origin (m, world))``."""
    if hasattr(state_or_config, "angle") and hasattr(state_or_config, "origin"):
        s = state_or_config
        return float(s.angle), _pair(s.grasp), _pair(s.origin)
    try:
        angle, grasp, origin = state_or_config
    except (TypeError, ValueError):
        raise TypeError("expected a State or (angle, grasp, origin)") from None
    return float(angle), _pair(grasp), _pair(origin)


def _pair(v) -> Vec2:
    return (float(v[0]), float(v[1]))


# ------------------------------------------------------------------------------------------
# active contacts
# ------------------------------------------------------------------------------------------

def _face_frame(scn: Scenario, k: int):
    """Start point, unit direction, length and outward normal of object face ``k`` (object frame)."""
    a, u, length = scn.object.face(k)
    return a, u, length, np.array([u[1], -u[0]])


def vertex_gaps(scn: Scenario, angle: float, origin: Vec2) -> np.ndarray:
    """Signed distances (m) of every object vertex from every surface, shape (V, S); < 0 inside."""
    pts = np.asarray(origin) + scn.object.vertices_array @ rot(angle).T
    if not scn.surfaces:
        return np.zeros((len(pts), 0))
    return np.stack([s.signed_distance(pts) for s in scn.surfaces], axis=1)


def corner_face_coords(scn: Scenario, angle: float, origin: Vec2, corner: str,
                       face: int) -> tuple[float, float]:
    """(along, gap) of an environment corner relative to object face ``face``: the distance (m)
    along the face from its start vertex, and the signed distance from the face's line (m,
    positive outside the object)."""
    q = rot(angle).T @ (np.asarray(scn.corner(corner).point) - np.asarray(origin))
    a, u, _, n_out = _face_frame(scn, face)
    return float((q - a) @ u), float((q - a) @ n_out)


def active_contacts(scn: Scenario, state_or_config, tol: float = 1e-6) -> list[Contact]:
    """Contacts present at a configuration (all with ``slide = 0``), in a fixed order: vertex
    contacts by surface then vertex, then corner contacts by corner then face.

    A vertex is in contact with a surface when its signed distance is within ``tol`` (m); a
    corner with a face when it lies within ``tol`` of the face's line and between its ends
    (``along`` is clamped into the face).
    """
    angle, _, origin = as_config(state_or_config)
    out: list[Contact] = []
    gaps = vertex_gaps(scn, angle, origin)
    for j, s in enumerate(scn.surfaces):
        for i in range(len(scn.object.vertices)):
            if abs(gaps[i, j]) <= tol:
                out.append(VertexContact(i, s.name, 0))
    for c in scn.corners:
        for k in range(len(scn.object.vertices)):
            along, gap = corner_face_coords(scn, angle, origin, c.name, k)
            length = scn.object.face(k)[2]
            if abs(gap) <= tol and -tol <= along <= length + tol:
                out.append(CornerContact(c.name, k, min(max(along, 0.0), length), 0))
    return out


# ------------------------------------------------------------------------------------------
# kinematic consistency of broken contacts
# ------------------------------------------------------------------------------------------

def contact_point_world(scn: Scenario, angle: float, origin: Vec2, c: Contact) -> np.ndarray:
    """World point of a contact (m): the vertex, or the corner (= the face's material point)."""
    if isinstance(c, VertexContact):
        return np.asarray(origin) + rot(angle) @ np.asarray(scn.object.vertices[c.vertex])
    return np.asarray(scn.corner(c.corner).point, dtype=float)


def contact_normal_world(scn: Scenario, angle: float, c: Contact) -> np.ndarray:
    """Unit normal along which the environment pushes the object at a contact (world)."""
    if isinstance(c, VertexContact):
        return np.asarray(scn.surface(c.surface).normal, dtype=float)
    _, _, _, n_out = _face_frame(scn, c.face)
    return -(rot(angle) @ n_out)


def _pair_label(c: Contact) -> str:
    return c.label().rsplit(":", 1)[0]


def _point_velocity(twist: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Velocity of the material point at ``r`` (relative to the twist's reference point)."""
    return np.array([twist[0] - twist[2] * r[1], twist[1] + twist[2] * r[0]])


def _broken(active: list[Contact], mode: ContactMode) -> list[Contact]:
    keys = {c.key for c in mode.contacts}
    return [c for c in active if c.key not in keys]


@dataclass(frozen=True)
class _Slide1Range:
    """Allowed EMS sliding rates ``b`` (m/rad) of a single sliding contact: ``[lo, hi]``."""

    lo: float
    hi: float
    slide_dir: np.ndarray  # world, unit, slide * t


def _separation_check(scn: Scenario, config: Config, mode: ContactMode, kind: int,
                      e_twist: np.ndarray, broken: list[Contact]):
    """For 1-D EMS kinds: None when consistent, else a reason. For a single sliding contact:
    the allowed range of ``b`` (or a reason when it is empty)."""
    angle, grasp, origin = config
    R = rot(angle)
    g_world = np.asarray(origin) + R @ np.asarray(grasp)
    if kind != K.KIND_SLIDE1:
        for c in broken:
            p = contact_point_world(scn, angle, origin, c)
            vn = float(_point_velocity(e_twist, p - g_world) @ contact_normal_world(scn, angle, c))
            if vn < -VEL_TOL:
                return f"{_pair_label(c)} is in contact and this mode would push it into the environment"
        return None
    c0 = mode.contacts[0]
    n0 = contact_normal_world(scn, angle, c0)
    sd = c0.slide * np.array([n0[1], -n0[0]])
    lo, hi = 0.0, math.inf
    for c in broken:
        p = contact_point_world(scn, angle, origin, c)
        n = contact_normal_world(scn, angle, c)
        vn_e = float(_point_velocity(e_twist, p - g_world) @ n)
        vn_e = 0.0 if abs(vn_e) <= VEL_TOL else vn_e
        vn_t = float(sd @ n)
        # vn_e + b vn_t >= 0
        if abs(vn_t) <= 1e-12:
            if vn_e < -VEL_TOL:
                return f"{_pair_label(c)} is in contact and this mode would push it into the environment"
        elif vn_t > 0:
            lo = max(lo, -vn_e / vn_t)
        else:
            hi = min(hi, -vn_e / vn_t)
    if hi <= lo + 1e-12:
        return "no sliding rate keeps the broken contacts out of the environment"
    return _Slide1Range(lo, hi, sd)


def _slide1_arcs(scn: Scenario, config: Config, mode: ContactMode, rng: _Slide1Range,
                 which: str) -> tuple[np.ndarray, np.ndarray] | str:
    """Per parameter point, the arc of gripper directions ``e_xy - v_h + b slide_dir`` (per rad of
    rotation) over the allowed ``b``: (lo, hi) arrays (rad), or a reason when one is empty."""
    angle, grasp, _ = config
    orc = _nominal_oracle(scn, mode) if which == "nominal" else robust_oracle(scn, mode, "vertex")
    e, p = orc.enc, orc.params
    L = np.empty((4, 3))
    los, his = [], []
    for i in range(len(p)):
        st = K.loads(float(angle), float(grasp[0]) + p.grasp_off[i, 0],
                     float(grasp[1]) + p.grasp_off[i, 1], e.omega, e.kind, e.ctype, e.cidx,
                     e.eidx, e.along, e.slide, e.snormal, p.com[i], p.mass[i], p.verts[i],
                     p.surf_mu[i], p.corner_mu[i], L)
        if st != K.OK:
            return STATUS_TEXT[st]
        tau = p.tau[i]
        G, w1 = L[0], L[1]
        q11 = float(np.sum(w1 * w1 / tau))
        b1 = float(np.sum(w1 * G / tau))
        cc = float(np.sum(G * G / tau)) - 1.0
        if cc >= 0:
            return STATUS_TEXT[K.CANNOT_HOLD]
        s = (-b1 + math.sqrt(b1 * b1 - q11 * cc)) / q11
        W = G + s * w1
        if L[3, 2] * W[2] <= 0:
            return STATUS_TEXT[K.EMPTY]
        alpha = tau[2] / abs(W[2])
        base = L[3, :2] - alpha * W[:2] / tau[:2]
        d1 = base + rng.lo * rng.slide_dir
        d2 = rng.slide_dir if math.isinf(rng.hi) else base + rng.hi * rng.slide_dir
        a1 = math.atan2(d1[1], d1[0])
        dl = math.remainder(math.atan2(d2[1], d2[0]) - a1, 2 * math.pi)
        if abs(dl) < 1e-12 or abs(dl) >= math.pi - 1e-9:
            return STATUS_TEXT[K.DEGENERATE]
        lo = a1 if dl > 0 else a1 + dl
        lo = math.remainder(lo, 2 * math.pi)
        los.append(lo)
        his.append(lo + abs(dl))
    return np.array(los), np.array(his)


# ------------------------------------------------------------------------------------------
# cones of a mode at a configuration
# ------------------------------------------------------------------------------------------

def _robust_which(robust) -> str:
    if robust is False or robust is None:
        return "nominal"
    if robust is True or robust == "sound":
        return "sound"
    if robust in ("vertex", "box"):
        return robust
    raise ValueError(f"robust must be False, True, 'sound', 'vertex' or 'box', not {robust!r}")


def mode_cone(scn: Scenario, state_or_config, mode: ContactMode, tol: float = 1e-6,
              robust: bool | str = False, active: list[Contact] | None = None) -> ConeResult:
    """Motion cone (rad) of ``mode`` at a configuration, counting the active contacts the mode
    breaks: empty (with the reason) when the mode is unsupported, kinematically inconsistent
    or has no admissible direction.

    ``robust``: ``False`` nominal, ``True``/``"sound"`` the whole box (default robust cone),
    ``"vertex"`` paper eq. 13, ``"box"`` grid-and-optimiser
    (MECHANICS section 7). ``active`` may pass precomputed :func:`active_contacts`.
    """
    config = as_config(state_or_config)
    angle, grasp, _ = config
    which = _robust_which(robust)
    try:
        st, L, _, enc, _ = nominal_loads(scn, angle, grasp, mode)
    except ModeError as exc:
        return ConeResult(None, str(exc))
    if st != K.OK:
        return ConeResult(None, STATUS_TEXT[st])
    if active is None:
        active = active_contacts(scn, config, tol)
    broken = _broken(active, mode)
    chk = _separation_check(scn, config, mode, enc.kind, L[3], broken)
    if isinstance(chk, str):
        return ConeResult(None, chk)
    if which == "box":
        res = box_robust_cone(scn, angle, grasp, mode)
    else:
        orc = _nominal_oracle(scn, mode) if which == "nominal" else robust_oracle(scn, mode, which)
        res = orc.intersection(angle, grasp)
    if res.cone is None or not isinstance(chk, _Slide1Range) or (chk.lo == 0 and math.isinf(chk.hi)):
        return _nonzero(res)
    arcs = _slide1_arcs(scn, config, mode, chk, "nominal" if which == "nominal" else "vertex")
    if isinstance(arcs, str):
        return ConeResult(None, arcs)
    lo = np.append(arcs[0], res.cone.lo)
    hi = np.append(arcs[1], res.cone.hi)
    got = intersect_arcs(lo, hi)
    if got is None or got[1] - got[0] <= 0:
        return ConeResult(None, "the broken contacts leave no direction of the cone")
    return _nonzero(ConeResult(Cone(got[0], got[1], res.cone.split), res.reason))


MIN_WIDTH = 1e-9
"""Cones narrower than this (rad) count as empty: a single direction is a pure in-hand slide or
a pure EMS translation, not a rotation in the mode."""


def _nonzero(res: ConeResult) -> ConeResult:
    if res.cone is not None and res.cone.width < MIN_WIDTH:
        return ConeResult(None, "the cone has zero width (a single direction, no rotation)")
    return res


@dataclass(frozen=True)
class ModeCandidate:
    """One candidate mode at a configuration: its cone (``None`` when infeasible) and why."""

    mode: ContactMode
    cone: Cone | None
    reason: str

    @property
    def feasible(self) -> bool:
        return self.cone is not None


def candidate_modes(scn: Scenario, active: list[Contact]) -> list[ContactMode]:
    """Every mode over a non-empty subset of ``active`` with one sticking, one sliding or two
    sliding contacts, in both rotation senses (subsets of three or more contacts leave a rigid
    object no rotation and are not generated)."""
    out = []
    for rotation in ("cw", "ccw"):
        for c in active:
            for s in (0, -1, 1):
                out.append(ContactMode(rotation, (_with_slide(c, s),)))
        for a, b in itertools.combinations(active, 2):
            for sa, sb in itertools.product((-1, 1), repeat=2):
                out.append(ContactMode(rotation, (_with_slide(a, sa), _with_slide(b, sb))))
    return out


def _with_slide(c: Contact, s: int) -> Contact:
    if isinstance(c, VertexContact):
        return VertexContact(c.vertex, c.surface, s)
    return CornerContact(c.corner, c.face, c.along, s)


def classify_modes(scn: Scenario, state_or_config, tol: float = 1e-6,
                   robust: bool | str = False) -> list[ModeCandidate]:
    """All candidate modes at a configuration with their cone or the reason they are infeasible."""
    config = as_config(state_or_config)
    active = active_contacts(scn, config, tol)
    return [ModeCandidate(m, r.cone, r.reason)
            for m in candidate_modes(scn, active)
            for r in (mode_cone(scn, config, m, tol, robust, active),)]


def enumerate_modes(scn: Scenario, state_or_config, tol: float = 1e-6,
                    robust: bool | str = False) -> list[tuple[ContactMode, Cone]]:
    """Feasible contact modes at a configuration and their motion cones (rad).

    ``state_or_config`` is a :class:`~contact_modes.kinematics.State` or ``(angle, grasp,
    origin)``; ``tol`` (m) decides which contacts are active; ``robust`` as in
    :func:`mode_cone`. Every subset of the active contacts (breaking the rest) and every
    stick / slide assignment and rotation sense that is kinematically consistent and has a
    non-empty cone is returned, in the order of :func:`candidate_modes`.
    """
    return [(c.mode, c.cone) for c in classify_modes(scn, state_or_config, tol, robust)
            if c.cone is not None]


def same_contacts(a: ContactMode, b: ContactMode) -> bool:
    """True when two modes have the same rotation and the same contacts with the same slides,
    in any order."""
    return a.rotation == b.rotation and sorted(map(repr, _kslides(a))) == sorted(
        map(repr, _kslides(b)))


def _kslides(m: ContactMode):
    return [(c.key, c.slide) for c in m.contacts]


__all__ = [
    "MIN_WIDTH",
    "VEL_TOL",
    "ModeCandidate",
    "active_contacts",
    "as_config",
    "candidate_modes",
    "classify_modes",
    "contact_normal_world",
    "contact_point_world",
    "corner_face_coords",
    "enumerate_modes",
    "mode_cone",
    "same_contacts",
    "vertex_gaps",
]
