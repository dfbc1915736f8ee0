"""Forward kinematics: decompose a gripper direction into WMS and EMS motions and integrate.

MECHANICS.md section 6 (paper Sec. III-C and IV: ``v_g = v_w - v_h``, eq. 2 ``v_h = alpha W / tau``).
Everything is per radian of object rotation: ``|omega| = 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import _kernel as K
from .cones import nominal_loads, wrap_angle
from .errors import ModeError, ModelError
from .geometry import Vec2, rot
from .modes import ContactMode, CornerContact, VertexContact
from .scenario import Scenario


@dataclass(frozen=True)
class Decomposition:
    """A gripper direction split into in-hand slip and object motion (per radian of rotation).

    ``W`` (N, N, N m): load on the limit surface; ``t`` (N per unit W-scale): multipliers of the
    contact force rays (``>= 0``: forces inside the friction cones); ``alpha``: LS multiplier of
    eq. 2; ``v_h`` (m/rad, m/rad, 1): object twist relative to the gripper; ``v_w``: object twist
    in the world at the grasp centre; ``gripper`` (m/rad): gripper translation;
    ``slide_rate`` (m/rad): extra EMS sliding speed of a single sliding contact (else 0).
    """

    theta: float
    W: np.ndarray
    t: np.ndarray
    alpha: float
    v_h: np.ndarray
    v_w: np.ndarray
    gripper: np.ndarray
    slide_rate: float = 0.0

    @property
    def slip(self) -> float:
        """Translational in-hand slip per radian (m/rad), the greedy planner's cost."""
        return float(np.hypot(self.v_h[0], self.v_h[1]))


def _decomp_from_t(theta: float, L: np.ndarray, tau: np.ndarray, t: np.ndarray) -> Decomposition:
    W = L[0] + t[0] * L[1] + t[1] * L[2]
    e = L[3]
    alpha = tau[2] / abs(W[2])
    v_h = alpha * W / tau
    return Decomposition(theta, W, t.copy(), alpha, v_h, e.copy(), e[:2] - v_h[:2])


class ArcSolver:
    """Arc points of the nominal model at one state, for decomposing directions and for greedy
    search. Built per state; cheap (closed forms)."""

    def __init__(self, scn: Scenario, angle: float, grasp: Vec2, mode: ContactMode) -> None:
        self.mode = mode
        st, L, tau, enc, params = nominal_loads(scn, angle, grasp, mode)
        self.status = st
        self.L, self.tau, self.kind = L, tau, enc.kind
        self.pieces = np.empty((0, 2))
        if st != K.OK:
            return
        if enc.kind == K.KIND_SLIDE1:
            d1 = 1.0 / tau
            w1, G = L[1], L[0]
            q11, b1, cc = np.sum(d1 * w1 * w1), np.sum(d1 * w1 * G), np.sum(d1 * G * G) - 1.0
            if cc >= 0:
                self.status = K.CANNOT_HOLD
                return
            self.s_star = (-b1 + math.sqrt(b1 * b1 - q11 * cc)) / q11
            _, _, nx, ny, _ = K.contact_geometry(
                0, float(angle), float(grasp[0]), float(grasp[1]), enc.ctype, enc.cidx, enc.eidx,
                enc.along, enc.snormal, params.verts[0], params.surf_mu[0], params.corner_mu[0])
            self.slide_dir = enc.slide[0] * np.array([ny, -nx])
            return
        self.arc = np.empty(10)
        self.status = K.arc_setup(L[0], L[1], L[2], tau, self.arc)
        if self.status != K.OK:
            return
        self.dell = np.empty(12)
        K.direction_ellipse(L[0], L[1], L[2], L[3], tau, self.arc, self.dell)
        pieces = np.empty((2, 2))
        n = K.admissible_pieces(self.arc, self.dell, pieces)
        self.pieces = pieces[:n].copy()
        self._pieces = [(float(a), float(b)) for a, b in self.pieces]

    # -- arc points ---------------------------------------------------------------------------
    def t_at(self, th: np.ndarray) -> np.ndarray:
        """Ray multipliers ``t`` (…, 2) at ellipse parameters ``th``."""
        a = self.arc
        c, s = np.cos(th), np.sin(th)
        return np.stack([a[0] + a[2] * c + a[3] * s, a[1] + a[4] * c + a[5] * s], axis=-1)

    def directions_at(self, th: np.ndarray) -> np.ndarray:
        d = self.dell
        c, s = np.cos(th), np.sin(th)
        return np.stack([d[0] + d[2] * c + d[4] * s, d[1] + d[3] * c + d[5] * s], axis=-1)

    def sample(self, n: int = 512) -> np.ndarray:
        """``n`` ellipse parameters spread over the admissible pieces (open ends)."""
        if len(self.pieces) == 0:
            return np.empty(0)
        lens = self.pieces[:, 1] - self.pieces[:, 0]
        out = []
        for (a, b), ln in zip(self.pieces, lens, strict=True):
            k = max(2, int(round(n * ln / lens.sum())))
            out.append(a + (b - a) * (np.arange(k) + 0.5) / k)
        return np.concatenate(out)

    def decompose_param(self, th: float, theta: float | None = None) -> Decomposition:
        a = self.arc
        c, s = math.cos(th), math.sin(th)
        t = np.array([a[0] + a[2] * c + a[3] * s, a[1] + a[4] * c + a[5] * s])
        if theta is None:
            d = self.directions_at(np.array(th))
            theta = math.atan2(d[1], d[0])
        return _decomp_from_t(theta, self.L, self.tau, t)

    def params_for_direction(self, theta: float) -> list[float]:
        """Ellipse parameters whose direction is exactly ``theta`` (rad), admissible only."""
        ux, uy = math.cos(theta), math.sin(theta)
        d = self.dell
        dcx, dcy, uxx, uxy, vxx, vxy = (float(v) for v in d[:6])
        # (d_c + U cos + V sin) x u = 0 (closed form, MECHANICS 5)
        a0 = dcx * uy - dcy * ux
        b0 = uxx * uy - uxy * ux
        c0 = vxx * uy - vxy * ux
        r = math.hypot(b0, c0)
        if r < 1e-300 or abs(a0) > r:
            return []
        base = math.atan2(c0, b0)
        delta = math.acos(max(-1.0, min(1.0, -a0 / r)))
        found = []
        for root in (base + delta, base - delta):
            for a, b in self._pieces:
                x = a + (root - a) % (2 * math.pi)
                if a < x < b:
                    cx, sx = math.cos(x), math.sin(x)
                    if (dcx + uxx * cx + vxx * sx) * ux + (dcy + uxy * cx + vxy * sx) * uy > 0:
                        found.append(x)
        return found

    def decompose(self, theta: float) -> Decomposition:
        """Decompose gripper direction ``theta`` (rad); least slip when several arc points fit."""
        if self.status != K.OK:
            raise ModeError(f"no motion cone here: status {self.status}")
        if self.kind == K.KIND_SLIDE1:
            return self._decompose_slide1(theta)
        ths = self.params_for_direction(theta)
        if len(ths) == 0:
            raise ModeError(f"direction {math.degrees(theta):.4f} deg is outside the motion cone")
        cands = [self.decompose_param(x, theta) for x in ths]
        return min(cands, key=lambda dc: dc.slip)

    def _decompose_slide1(self, theta: float) -> Decomposition:
        L, tau = self.L, self.tau
        t = np.array([self.s_star, 0.0])
        base = _decomp_from_t(theta, L, tau, t)
        if L[3, 2] * base.W[2] <= 0:
            raise ModeError("no motion cone here (single sliding contact cannot rotate)")
        u = np.array([math.cos(theta), math.sin(theta)])
        # gripper/rad = base.gripper + b2 * slide_dir = lam * u
        A = np.column_stack([self.slide_dir, -u])
        b2, lam = np.linalg.solve(A, -base.gripper)
        if b2 <= 0 or lam <= 0:
            raise ModeError(f"direction {math.degrees(theta):.4f} deg is outside the motion cone")
        v_w = base.v_w.copy()
        v_w[:2] += b2 * self.slide_dir
        return Decomposition(theta, base.W, t, base.alpha, base.v_h, v_w, lam * u, float(b2))

    def least_slip(self, cone=None, inset: float = 0.0, n: int = 720) -> Decomposition | None:
        """The admissible arc point of least in-hand slip (MECHANICS section 8) whose direction
        lies in ``cone`` at least ``inset`` rad inside its edges (any cone: ``None``), refined by
        bisection where that constraint switches (the optimum sits on a cone edge)."""
        if self.status != K.OK or self.kind == K.KIND_SLIDE1:
            return None
        ths = self.sample(n)
        if len(ths) == 0:
            return None
        dirs = self.directions_at(ths)
        theta = np.arctan2(dirs[:, 1], dirs[:, 0])
        t = self.t_at(ths)
        W = self.L[0] + t[:, :1] * self.L[1] + t[:, 1:] * self.L[2]
        slip = np.hypot(W[:, 0], W[:, 1]) * self.tau[2] / (self.tau[0] * np.abs(W[:, 2]))
        if cone is None:
            ok = np.ones(len(ths), bool)
        else:
            off = np.mod(theta - cone.lo, 2 * math.pi)
            ok = (off >= inset) & (off <= cone.width - inset)
        if not ok.any():
            return None

        def allowed(th: float) -> bool:
            return cone is None or cone.margin(th) >= inset

        i = int(np.argmin(np.where(ok, slip, np.inf)))
        best = ths[i]
        for nb in (i - 1, i + 1):
            if 0 <= nb < len(ths) and not ok[nb] and slip[nb] < slip[i]:
                a, b = ths[i], ths[nb]
                for _ in range(40):
                    m = 0.5 * (a + b)
                    dm = self.directions_at(np.array(m))
                    if allowed(math.atan2(dm[1], dm[0])):
                        a = m
                    else:
                        b = m
                best = a
                break
        return self.decompose_param(best)


@lru_cache(maxsize=64)
def arc_solver(scn: Scenario, angle: float, gx: float, gy: float, mode: ContactMode) -> ArcSolver:
    """Cached :class:`ArcSolver` (planners ask for the same state's arc several times)."""
    return ArcSolver(scn, angle, (gx, gy), mode)


def decompose(scn: Scenario, angle: float, grasp: Vec2, mode: ContactMode | None,
              theta: float) -> Decomposition:
    """Decompose gripper direction ``theta`` (rad) at a state with the nominal model."""
    return ArcSolver(scn, angle, grasp, mode or scn.mode).decompose(theta)


# ------------------------------------------------------------------------------------------
# state, world pose and integration
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class State:
    """Kinematic state: object angle ``angle`` (rad), grasp centre ``grasp`` (m, object frame),
    object-frame origin in the world ``origin`` (m) and the contact mode (corner contacts carry
    their ``along`` coordinate)."""

    angle: float
    grasp: Vec2
    origin: Vec2
    mode: ContactMode

    @property
    def gripper(self) -> np.ndarray:
        """World position of the grasp centre (m)."""
        return np.array(self.origin) + rot(self.angle) @ np.array(self.grasp)

    def vertices_world(self, scn: Scenario) -> np.ndarray:
        return np.array(self.origin) + scn.object.vertices_array @ rot(self.angle).T


def contact_point_obj(scn: Scenario, c) -> np.ndarray:
    """Object-frame point of a contact (m)."""
    if isinstance(c, VertexContact):
        return np.array(scn.object.vertices[c.vertex])
    a, u, _ = scn.object.face(c.face)
    return a + c.along * u


def solve_origin(scn: Scenario, angle: float, mode: ContactMode,
                 guess: Vec2 | None = None) -> np.ndarray:
    """World origin of the object frame that satisfies the mode's contacts at ``angle``.

    Corner contacts fix it outright; vertex contacts put the vertex on its surface (two of them
    fix it; one keeps ``guess``'s tangential position, or the task anchor, or the surface point).
    """
    R = rot(angle)
    for c in mode.contacts:
        if isinstance(c, CornerContact):
            return np.array(scn.corner(c.corner).point) - R @ contact_point_obj(scn, c)
    vcs = [c for c in mode.contacts if isinstance(c, VertexContact)]
    if len(vcs) >= 2:
        s1, s2 = scn.surface(vcs[0].surface), scn.surface(vcs[1].surface)
        (n1x, n1y), (n2x, n2y) = s1.normal, s2.normal
        det = n1x * n2y - n1y * n2x
        if abs(det) > 1e-9:
            p1 = R @ contact_point_obj(scn, vcs[0])
            p2 = R @ contact_point_obj(scn, vcs[1])
            b1 = n1x * (s1.point[0] - p1[0]) + n1y * (s1.point[1] - p1[1])
            b2 = n2x * (s2.point[0] - p2[0]) + n2y * (s2.point[1] - p2[1])
            return np.array([(b1 * n2y - n1y * b2) / det, (n1x * b2 - b1 * n2x) / det])
    if len(vcs) >= 1:
        c = vcs[0]
        s = scn.surface(c.surface)
        n = np.array(s.normal)
        pv = R @ contact_point_obj(scn, c)
        if guess is not None:
            o = np.array(guess, dtype=float)
        elif scn.task.anchor is not None:
            o = np.array(scn.task.anchor) - pv
        else:
            o = np.array(s.point) - pv
        # project the vertex onto the surface along its normal
        dist = np.dot(o + pv - np.array(s.point), n)
        return o - dist * n
    if guess is None:
        raise ModeError("a free object has no pose from contacts; give a guess")
    return np.array(guess, dtype=float)


def initial_state(scn: Scenario, angle: float | None = None, grasp: Vec2 | None = None,
                  mode: ContactMode | None = None) -> State:
    """The task's start state (``task.start_angle_deg``, ``grasp.position``, ``mode``)."""
    a = scn.task.start_angle if angle is None else float(angle)
    g = scn.grasp.position if grasp is None else (float(grasp[0]), float(grasp[1]))
    m = scn.mode if mode is None else mode
    o = solve_origin(scn, a, m)
    return State(a, g, (float(o[0]), float(o[1])), m)


def _rates(scn: Scenario, state: State, theta: float):
    """d/d(rotation) of (angle, grasp, gripper, corner alongs) for direction theta."""
    dec = arc_solver(scn, state.angle, state.grasp[0], state.grasp[1], state.mode).decompose(theta)
    om = state.mode.omega
    R = rot(state.angle)
    dgrasp = -(R.T @ dec.v_h[:2])
    # corner contacts slide along their face by minus the material point's velocity
    dalong = []
    p_g = state.gripper
    for c in state.mode.contacts:
        if isinstance(c, CornerContact):
            p = np.array(state.origin) + R @ contact_point_obj(scn, c)
            r = p - p_g
            v_p = dec.v_w[:2] + om * np.array([-r[1], r[0]])
            _, u, _ = scn.object.face(c.face)
            dalong.append(-float((R.T @ v_p) @ u))
    return dec, float(om), dgrasp, dec.gripper, np.array(dalong)


def _advance(scn: Scenario, state: State, dphi: float, dgrasp: np.ndarray,
             dalong: np.ndarray, dgrip: np.ndarray) -> State:
    angle = state.angle + dphi
    grasp = np.array(state.grasp) + dgrasp
    contacts = []
    k = 0
    for c in state.mode.contacts:
        if isinstance(c, CornerContact):
            contacts.append(CornerContact(c.corner, c.face, c.along + float(dalong[k]), c.slide))
            k += 1
        else:
            contacts.append(c)
    mode = ContactMode(state.mode.rotation, tuple(contacts))
    R = rot(angle)
    vcs = [c for c in mode.contacts if isinstance(c, VertexContact)]
    if len(vcs) == 1 and len(mode.contacts) == 1 and vcs[0].slide == 0:
        # a sticking vertex keeps its world point
        v = contact_point_obj(scn, vcs[0])
        o = np.array(state.origin) + rot(state.angle) @ v - R @ v
    else:
        # otherwise the gripper path fixes the tangential position; contacts fix the rest
        guess = state.gripper + dgrip - R @ grasp
        o = solve_origin(scn, angle, mode, guess=(float(guess[0]), float(guess[1])))
    return State(angle, (float(grasp[0]), float(grasp[1])), (float(o[0]), float(o[1])), mode)


@dataclass(frozen=True)
class Step:
    """One increment: start state, gripper direction, gripper translation (m, world),
    in-hand slip (m, object frame |change of grasp|), the resulting state."""

    start: State
    theta: float
    gripper_delta: np.ndarray
    slip: float
    end: State


_RK = {
    "euler": ((), (1.0,), (0.0,)),
    "rk2": (((0.5,),), (0.0, 1.0), (0.0, 0.5)),
    "rk4": (((0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), (1 / 6, 1 / 3, 1 / 3, 1 / 6),
            (0.0, 0.5, 0.5, 1.0)),
}


def step(scn: Scenario, state: State, theta: float, h: float, method: str = "rk2") -> Step:
    """Rotate the object by ``h`` rad (``h > 0``, in the mode's sense) moving the gripper in
    direction ``theta`` (rad). MECHANICS section 6; ``method`` euler, rk2 (default) or rk4.

    A direction on a cone edge (the greedy planner's choice) can leave the cone at an
    intermediate stage; the step then falls back to an explicit Euler step, which needs ``theta``
    in the cone only at ``state``. Raises :class:`ModeError` when it is not.
    """
    if not h > 0:
        raise ValueError(f"rotation increment must be positive, got {h}")
    if method != "euler":
        try:
            return _step(scn, state, theta, h, method)
        except ModeError:
            pass
    return _step(scn, state, theta, h, "euler")


def _step(scn: Scenario, state: State, theta: float, h: float, method: str) -> Step:
    a_tab, b_tab, _ = _RK[method]
    ks: list[tuple] = []
    s_i = state
    for i in range(len(b_tab)):
        if i > 0:
            coeffs = a_tab[i - 1]
            dphi = sum(a * k[0] for a, k in zip(coeffs, ks, strict=False)) * h
            dg = sum(a * k[1] for a, k in zip(coeffs, ks, strict=False)) * h
            dal = sum(a * k[3] for a, k in zip(coeffs, ks, strict=False)) * h
            dgr = sum(a * k[2] for a, k in zip(coeffs, ks, strict=False)) * h
            s_i = _advance(scn, state, dphi, dg, dal, dgr)
        _, om, dgrasp, dgrip, dalong = _rates(scn, s_i, theta)
        ks.append((om, dgrasp, dgrip, dalong))
    dphi = sum(b * k[0] for b, k in zip(b_tab, ks, strict=True)) * h
    dg = sum(b * k[1] for b, k in zip(b_tab, ks, strict=True)) * h
    dgrip = sum(b * k[2] for b, k in zip(b_tab, ks, strict=True)) * h
    dal = sum(b * k[3] for b, k in zip(b_tab, ks, strict=True)) * h
    end = _advance(scn, state, dphi, dg, dal, dgrip)
    return Step(state, float(theta), np.asarray(dgrip, dtype=float), float(np.hypot(*dg)), end)


def penetration(scn: Scenario, state: State, tol: float = 1e-4) -> list[tuple[int, str, float]]:
    """Object vertices inside environment surfaces by more than ``tol`` (m), except the mode's
    own contacts: a list of (vertex, surface, depth)."""
    own = {(c.vertex, c.surface) for c in state.mode.contacts if isinstance(c, VertexContact)}
    pts = state.vertices_world(scn)
    out = []
    for s in scn.surfaces:
        d = s.signed_distance(pts)
        for i in np.nonzero(d < -tol)[0]:
            if (int(i), s.name) not in own:
                out.append((int(i), s.name, float(-d[i])))
    return out


__all__ = [
    "ArcSolver",
    "Decomposition",
    "ModelError",
    "State",
    "Step",
    "contact_point_obj",
    "decompose",
    "initial_state",
    "penetration",
    "solve_origin",
    "step",
    "wrap_angle",
]
