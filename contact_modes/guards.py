"""Guards: contact events inside a kinematics step, located by root finding on the increment.

A step (:func:`contact_modes.kinematics.step`, MECHANICS.md section 6) rotates the object by
``h`` in its mode. Inside it the contact set may change:

- *make*: an object vertex that is not in the mode crosses an environment surface, or an
  environment corner that is not in the mode enters the object through a face;
- *break*: a corner contact of the mode reaches an end of its face (``along`` leaves
  ``[0, length]``).

Vertex contacts run on half-plane surfaces, which have no ends, so the kinematics never lose
them; a vertex contact that loses its force shows as an empty motion cone, which the planner
handles by re-enumerating the modes (:mod:`contact_modes.enumerate`).

Each event function ``g(s)`` (m) is evaluated on the state reached by a step of increment
``s`` with the same direction; it is positive before the event. :func:`step_to_guard` brackets
the first sign change on a grid over ``(0, h]`` and refines it with Brent's method
(``scipy.optimize.brentq``, ``xtol`` 1e-12 rad by default), then ends the step exactly there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .enumerate import corner_face_coords
from .geometry import distance_to_polygon_boundary, point_in_polygon, rot
from .kinematics import State, Step, step
from .modes import ContactMode, CornerContact, VertexContact

Contact = VertexContact | CornerContact

MAKE, BREAK = "make", "break"


@dataclass(frozen=True)
class Guard:
    """A contact event inside a step.

    ``kind``: ``"make"`` or ``"break"``; ``contact``: the contact made (``slide = 0``; a corner
    carries its ``along`` at the event) or the mode's contact that broke; ``increment``: rotation
    (rad, ``>= 0``) from the step's start to the event; ``state``: the state there (still in the
    old mode); ``reason``: one line for people.
    """

    kind: str
    contact: Contact
    increment: float
    state: State
    reason: str

    def __post_init__(self) -> None:
        if self.kind not in (MAKE, BREAK):
            raise ValueError(f"guard kind must be 'make' or 'break', not {self.kind!r}")
        if not self.increment >= 0:
            raise ValueError(f"guard increment must be >= 0, got {self.increment}")


@dataclass(frozen=True)
class _Event:
    kind: str
    contact: Contact  # what is made or broken (a corner's along filled in at the root)
    fn: object        # state -> gap (m), positive before the event


def _events(scn, mode: ContactMode) -> list[_Event]:
    own_v = {(c.vertex, c.surface) for c in mode.contacts if isinstance(c, VertexContact)}
    own_c = {c.corner for c in mode.contacts if isinstance(c, CornerContact)}
    verts = scn.object.vertices_array
    out: list[_Event] = []
    for s in scn.surfaces:
        n = np.asarray(s.normal)
        p0 = np.asarray(s.point)
        for i in range(len(verts)):
            if (i, s.name) in own_v:
                continue

            def gap(st: State, v=verts[i], n=n, p0=p0) -> float:
                return float((np.asarray(st.origin) + rot(st.angle) @ v - p0) @ n)

            out.append(_Event(MAKE, VertexContact(i, s.name, 0), gap))
    for c in scn.corners:
        if c.name in own_c:
            continue
        q_w = np.asarray(c.point)

        def sdist(st: State, q_w=q_w) -> float:
            q = rot(st.angle).T @ (q_w - np.asarray(st.origin))
            d = distance_to_polygon_boundary(q, verts)
            return -d if point_in_polygon(q, verts) else d

        out.append(_Event(MAKE, CornerContact(c.name, 0, 0.0, 0), sdist))
    for k, c in enumerate(mode.contacts):
        if not isinstance(c, CornerContact):
            continue
        length = scn.object.face(c.face)[2]

        def lo_end(st: State, k=k) -> float:
            return st.mode.contacts[k].along

        def hi_end(st: State, k=k, length=length) -> float:
            return length - st.mode.contacts[k].along

        out.append(_Event(BREAK, c, lo_end))
        out.append(_Event(BREAK, c, hi_end))
    return out


def _corner_contact_at(scn, st: State, corner: str) -> CornerContact:
    """The face an environment corner touches at a state (nearest face), with its ``along``."""
    best = None
    for k in range(len(scn.object.vertices)):
        along, gap = corner_face_coords(scn, st.angle, st.origin, corner, k)
        length = scn.object.face(k)[2]
        off = max(0.0, -along, along - length)
        score = math.hypot(gap, off)
        if best is None or score < best[0]:
            best = (score, k, min(max(along, 0.0), length))
    return CornerContact(corner, best[1], best[2], 0)


def project_state(scn, state: State) -> State:
    """The state moved onto its mode's contact constraints at its angle (least change).

    At a fixed angle the constraints are linear in the object origin ``o`` (m, world) and the
    corner contacts' ``along`` (m): a vertex contact ``n . (o + R v) = n . p_surface``, a corner
    contact ``o + R (a + along u) = p_corner``. The nearest solution to the integrated state is
    ``x + A^+ (b - A x)``; it removes the drift an integrator leaves when two contacts (e.g. a
    corner and a vertex) both constrain the pose. A state that satisfies its contacts is
    returned unchanged.
    """
    corners = [k for k, c in enumerate(state.mode.contacts) if isinstance(c, CornerContact)]
    if not state.mode.contacts:
        return state
    R = rot(state.angle)
    nx_ = 2 + len(corners)
    rows, rhs = [], []
    for k, c in enumerate(state.mode.contacts):
        if isinstance(c, VertexContact):
            srf = scn.surface(c.surface)
            n = np.asarray(srf.normal)
            row = np.zeros(nx_)
            row[:2] = n
            rows.append(row)
            rhs.append(float(n @ (np.asarray(srf.point) - R @ np.asarray(scn.object.vertices[c.vertex]))))
        else:
            a, u, _ = scn.object.face(c.face)
            j = 2 + corners.index(k)
            ru = R @ u
            for d in range(2):
                row = np.zeros(nx_)
                row[d] = 1.0
                row[j] = ru[d]
                rows.append(row)
                rhs.append(float(np.asarray(scn.corner(c.corner).point)[d] - (R @ a)[d]))
    A, b = np.array(rows), np.array(rhs)
    x = np.concatenate([np.asarray(state.origin, dtype=float),
                        [state.mode.contacts[k].along for k in corners]])
    res = b - A @ x
    if np.max(np.abs(res)) < 1e-15:
        return state
    x = x + np.linalg.pinv(A) @ res
    contacts = list(state.mode.contacts)
    for i, k in enumerate(corners):
        c = contacts[k]
        length = scn.object.face(c.face)[2]
        contacts[k] = CornerContact(c.corner, c.face, float(min(max(x[2 + i], 0.0), length)), c.slide)
    return State(state.angle, state.grasp, (float(x[0]), float(x[1])),
                 ContactMode(state.mode.rotation, tuple(contacts)))


def _zero_step(state: State, theta: float) -> Step:
    return Step(state, float(theta), np.zeros(2), 0.0, state)


def _first_root(events, hit, grid_s, grid_g, at, xtol: float) -> tuple[float, int] | None:
    """The earliest event among those ``hit``: (increment rad, event index). Each event's
    first sign change on the grid is refined with Brent's method."""
    best: tuple[float, int] | None = None
    g0 = grid_g[0]
    for j in np.nonzero(hit)[0]:
        root = 0.0 if g0[j] <= 0.0 else _bracket_root(events[j].fn, j, grid_s, grid_g, at, xtol)
        if root is not None and (best is None or root < best[0]):
            best = (root, int(j))
    return best


def _bracket_root(fn, j: int, grid_s, grid_g, at, xtol: float) -> float | None:
    """Root of event ``j`` in its first bracket [a, b] with g(a) > 0 >= g(b), or ``None``."""
    f0 = float(grid_g[0][j])
    for a, b, ga, gb in zip(grid_s[:-1], grid_s[1:], grid_g[:-1], grid_g[1:], strict=True):
        if ga[j] > 0.0 >= gb[j]:
            if gb[j] == 0.0:
                return b
            from scipy import optimize  # imported on the first guard that fires (0.5 s)

            return optimize.brentq(lambda s: fn(at(s).end) if s > 0 else f0, a, b, xtol=xtol,
                                   rtol=4 * np.finfo(float).eps)
    return None


def step_to_guard(scn, state: State, theta: float, h: float, method: str = "rk2",
                  grid: int = 4, xtol: float = 1e-12, gap_tol: float = 1e-12,
                  project: bool = True) -> tuple[Step, Guard | None]:
    """Step like :func:`~contact_modes.kinematics.step` (rotation ``h`` rad, gripper direction
    ``theta`` rad) but stop at the first guard inside it.

    Each event function is evaluated at the start and the end of the step; when one of them
    is within the curvature bound ``4 * diameter * h^2`` (m) of zero, also at ``grid - 1``
    interior points, so an event that happens and undoes itself inside the step is caught.

    Returns ``(step, guard)``: the full step and ``None`` when no event happens, else the step
    ended at the event (its rotation is ``guard.increment``; a zero-length step when the event
    is at the start) and the guard. The grid brackets the first sign change of each event
    function; Brent's method refines it to ``xtol`` (rad). An event counts when its gap
    (m) falls below ``-gap_tol`` and was larger at the start; a gap already <= 0 at the start
    puts the event at increment 0. ``project`` moves every end state onto its mode's contact
    constraints (:func:`project_state`) before the events are evaluated.
    """
    if not h > 0:
        raise ValueError(f"rotation increment must be positive, got {h}")
    events = _events(scn, state.mode)

    def stepped(s: float) -> Step:
        st = step(scn, state, theta, s, method)
        if project:
            st = Step(st.start, st.theta, st.gripper_delta, st.slip, project_state(scn, st.end))
        return st

    full = stepped(h)
    if not events:
        return full, None
    cache: dict[float, Step] = {h: full}

    def at(s: float) -> Step:
        if s not in cache:
            cache[s] = stepped(s)
        return cache[s]

    g0 = np.array([ev.fn(state) for ev in events])
    gh = np.array([ev.fn(full.end) for ev in events])
    hit = (gh < -gap_tol) & (gh < g0)
    # dips inside the step (a vertex crossing in and out within one step): check the grid, but
    # only when some gap is small enough for the curvature of the motion to close it
    verts = scn.object.vertices_array
    diam = float(np.max(np.linalg.norm(verts[:, None] - verts[None], axis=-1)))
    near = np.minimum(g0, gh) < 4.0 * diam * h * h + 1e-9
    ss = [h * (i + 1) / grid for i in range(grid - 1)] if near.any() else []
    gs = []
    for s in ss:
        gi = np.array([ev.fn(at(s).end) for ev in events])
        gs.append(gi)
        hit |= (gi < -gap_tol) & (gi < g0)
    if not hit.any():
        return full, None
    best = _first_root(events, hit, [0.0, *ss, h], [g0, *gs, gh], at, xtol)
    if best is None:
        return full, None
    root, j = best
    ev = events[j]
    stp = _zero_step(state, theta) if root <= 0.0 else at(root)
    st = stp.end
    if ev.kind == MAKE and isinstance(ev.contact, CornerContact):
        contact: Contact = _corner_contact_at(scn, st, ev.contact.corner)
    elif ev.kind == BREAK:
        contact = next(c for c in st.mode.contacts if c.key == ev.contact.key)
    else:
        contact = ev.contact
    what = "reaches" if ev.kind == MAKE else "leaves"
    reason = (f"{contact.label().rsplit(':', 1)[0]} {what} contact at "
              f"{math.degrees(st.angle):.6f} deg")
    return stp, Guard(ev.kind, contact, float(root), st, reason)


__all__ = ["BREAK", "MAKE", "Guard", "project_state", "step_to_guard"]
