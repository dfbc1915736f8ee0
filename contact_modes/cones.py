"""Motion cones: exact (paper Sec. III-C), linear baseline, robust (paper Sec. IV, eq. 13).

A cone is the set of world directions of gripper translation that keep the contact mode
(MECHANICS.md section 5). It is an arc of the circle ``[lo, hi]`` with ``lo`` in ``(-pi, pi]``
and ``hi >= lo`` (radians); the functions return ``None`` when it is empty.

Hot paths go through :class:`ConeOracle`, built once per (scenario, mode, parameter points) and
queried per state; the module functions are thin, cached wrappers around it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import _kernel as K
from . import native
from . import sound as SB
from ._jit import backend
from .constants import TWO_PI
from .errors import ModeError, ModelError
from .geometry import Vec2
from .modes import ContactMode, VertexContact
from .scenario import Scenario

STATUS_TEXT = {
    K.OK: "feasible",
    K.EMPTY: "no translation keeps the mode (no admissible point on the WS-LS arc)",
    K.CANNOT_HOLD: "grasp cannot hold the object against gravity (G^T D G >= 1)",
    K.CONTRADICTION: "a sliding contact would move against its declared slide direction",
    K.DEGENERATE: "degenerate or unsupported contact configuration",
    K.SPLIT: "feasible; the admissible arc is split in two, the wider direction arc is kept",
    K.NO_COMMON: "the cones of the uncertainty box have no common direction",
}


def wrap_angle(a: float) -> float:
    """Angle wrapped into ``(-pi, pi]`` (rad)."""
    a = math.fmod(a + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


@dataclass(frozen=True)
class Cone:
    """Arc ``[lo, hi]`` of gripper translation directions (rad, world frame, CCW lo -> hi)."""

    lo: float
    hi: float
    split: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi)) or self.hi < self.lo:
            raise ValueError(f"invalid cone [{self.lo}, {self.hi}]")
        if self.hi - self.lo > TWO_PI:
            raise ValueError("cone wider than the full circle")

    @property
    def width(self) -> float:
        """Angular width (rad)."""
        return self.hi - self.lo

    @property
    def mid(self) -> float:
        return 0.5 * (self.lo + self.hi)

    def offset(self, theta: float) -> float:
        """``theta - lo`` taken in ``[0, 2 pi)`` (rad)."""
        return (theta - self.lo) % TWO_PI

    def contains(self, theta: float, tol: float = 0.0) -> bool:
        """True when direction ``theta`` (rad) lies in the cone (or within ``tol`` of it)."""
        x = self.offset(theta)
        return x <= self.width + tol or x >= TWO_PI - tol

    def margin(self, theta: float) -> float:
        """Angular distance (rad) from ``theta`` to the nearer edge; negative outside."""
        x = self.offset(theta)
        if x <= self.width:
            return min(x, self.width - x)
        return -min(x - self.width, TWO_PI - x)

    def at(self, u: float) -> float:
        """Direction ``lo + u (hi - lo)`` for ``u`` in ``[0, 1]`` (rad)."""
        return self.lo + u * self.width

    def degrees(self) -> tuple[float, float]:
        return (math.degrees(self.lo), math.degrees(self.hi))


@dataclass(frozen=True)
class ConeResult:
    """A cone query's answer: the cone (``None`` when empty) and why."""

    cone: Cone | None
    reason: str


# ------------------------------------------------------------------------------------------
# parameter points (nominal, box vertices, interior samples)
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class UncertainDim:
    """One dimension of the uncertainty box: component ``index`` of parameter ``key``."""

    key: str
    index: int
    half_width: float


def uncertainty_dims(scn: Scenario) -> tuple[UncertainDim, ...]:
    """The box's dimensions: every non-zero half-width component (MECHANICS section 7)."""
    return tuple(UncertainDim(k, i, v) for k, hw in scn.uncertainty for i, v in enumerate(hw)
                 if v > 0)


def box_vertices(n_dims: int) -> np.ndarray:
    """All ``2^n`` sign combinations as a (2^n, n) array of -1/+1."""
    if n_dims == 0:
        return np.zeros((1, 0))
    return np.array(list(itertools.product((-1.0, 1.0), repeat=n_dims)))


@dataclass(frozen=True)
class ParamBatch:
    """Model parameters at ``m`` points of the uncertainty box (arrays with leading axis m)."""

    z: np.ndarray          # (m, D) box coordinates in [-1, 1]
    grasp_off: np.ndarray  # (m, 2) m, object frame, added to the state's grasp estimate
    com: np.ndarray        # (m, 2) m, object frame
    mass: np.ndarray       # (m,) kg
    verts: np.ndarray      # (m, V, 2) m, object frame
    surf_mu: np.ndarray    # (m, S)
    corner_mu: np.ndarray  # (m, C)
    tau: np.ndarray        # (m, 3) limit-surface [F^2, F^2, (kappa F)^2]

    def __len__(self) -> int:
        return self.mass.shape[0]


def param_batch(scn: Scenario, z: np.ndarray) -> ParamBatch:
    """Parameters at box coordinates ``z`` (m, D), ``z = 0`` nominal, ``+-1`` box faces."""
    dims = uncertainty_dims(scn)
    z = np.atleast_2d(np.asarray(z, dtype=float))
    if z.shape[1] != len(dims):
        raise ValueError(f"z has {z.shape[1]} columns, the box has {len(dims)} dimensions")
    m = z.shape[0]
    grasp_off = np.zeros((m, 2))
    com = np.tile(np.array(scn.object.com, dtype=float), (m, 1))
    mass = np.full(m, scn.object.mass)
    verts = np.tile(scn.object.vertices_array, (m, 1, 1))
    snames = [s.name for s in scn.surfaces]
    cnames = [c.name for c in scn.corners]
    surf_mu = np.tile(np.array([s.friction for s in scn.surfaces] or [0.0]), (m, 1))
    corner_mu = np.tile(np.array([c.friction for c in scn.corners] or [0.0]), (m, 1))
    mu_g = np.full(m, scn.grasp.friction)
    force = np.full(m, scn.grasp.force)
    for j, d in enumerate(dims):
        dz = z[:, j] * d.half_width
        parts = d.key.split(".")
        if d.key == "grasp.position":
            grasp_off[:, d.index] += dz
        elif d.key == "object.com":
            com[:, d.index] += dz
        elif d.key == "object.mass":
            mass += dz
        elif d.key == "grasp.friction":
            mu_g += dz
        elif d.key == "grasp.force":
            force += dz
        elif parts[:2] == ["object", "vertices"]:
            verts[:, int(parts[2]), d.index] += dz
        elif parts[0] == "surfaces":
            surf_mu[:, snames.index(parts[1])] += dz
        elif parts[0] == "corners":
            corner_mu[:, cnames.index(parts[1])] += dz
    np.maximum(surf_mu, 0.0, out=surf_mu)
    np.maximum(corner_mu, 0.0, out=corner_mu)
    f = scn.grasp.fingers * np.maximum(mu_g, 1e-9) * np.maximum(force, 1e-9)
    tau = np.stack([f * f, f * f, (scn.grasp.kappa * f) ** 2], axis=1)
    return ParamBatch(z, grasp_off, com, np.maximum(mass, 1e-9), verts, surf_mu, corner_mu, tau)


# ------------------------------------------------------------------------------------------
# mode encoding for the kernel
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class EncodedMode:
    kind: int
    omega: int
    ctype: np.ndarray
    cidx: np.ndarray
    eidx: np.ndarray
    along: np.ndarray
    slide: np.ndarray
    snormal: np.ndarray


def mode_kind(mode: ContactMode) -> int:
    """Which mechanics case applies (MECHANICS sections 3-4), or raise :class:`ModeError`."""
    slides = [c.slide for c in mode.contacts]
    if len(slides) == 1:
        return K.KIND_STICK if slides[0] == 0 else K.KIND_SLIDE1
    if len(slides) == 2 and all(s != 0 for s in slides):
        return K.KIND_SLIDE2
    raise ModeError(
        f"mode {mode.label()}: supported are one sticking contact, one sliding contact, or two "
        "sliding contacts (other combinations leave the object no rotation)"
    )


def encode_mode(scn: Scenario, mode: ContactMode) -> EncodedMode:
    scn.check_mode(mode)
    kind = mode_kind(mode)
    n = max(2, len(mode.contacts))
    ctype = np.zeros(n, dtype=np.int64)
    cidx = np.zeros(n, dtype=np.int64)
    eidx = np.zeros(n, dtype=np.int64)
    along = np.zeros(n)
    slide = np.zeros(n)
    snormal = np.zeros((n, 2))
    snames = [s.name for s in scn.surfaces]
    cnames = [c.name for c in scn.corners]
    for j, c in enumerate(mode.contacts):
        slide[j] = c.slide
        if isinstance(c, VertexContact):
            ctype[j] = 0
            cidx[j] = c.vertex
            eidx[j] = snames.index(c.surface)
            snormal[j] = scn.surface(c.surface).normal
        else:
            ctype[j] = 1
            cidx[j] = c.face
            eidx[j] = cnames.index(c.corner)
            along[j] = c.along
    return EncodedMode(kind, mode.omega, ctype, cidx, eidx, along, slide, snormal)


# ------------------------------------------------------------------------------------------
# the oracle
# ------------------------------------------------------------------------------------------

class ConeOracle:
    """Motion cones of one mode at a fixed set of parameter points, queried per state.

    ``cones(angle, grasp)`` returns ``(lo, hi, status)`` arrays, one entry per parameter point;
    ``intersection(angle, grasp)`` their robust intersection (paper eq. 13).
    """

    def __init__(self, scn: Scenario, mode: ContactMode, z: np.ndarray) -> None:
        self.scenario = scn
        self.mode = mode
        self.enc = encode_mode(scn, mode)
        self.params = param_batch(scn, z)
        m = len(self.params)
        self._lo = np.empty(m)
        self._hi = np.empty(m)
        self._st = np.empty(m, dtype=np.int64)
        e, p = self.enc, self.params
        # argument tuple of the kernel, built once: the oracle runs per propagation step
        self._args = (e.omega, e.kind, e.ctype, e.cidx, e.eidx, e.along, e.slide, e.snormal,
                      p.grasp_off, p.com, p.mass, p.verts, p.surf_mu, p.corner_mu, p.tau,
                      self._lo, self._hi, self._st)
        self._robust = _bind_robust(self._args)

    def __len__(self) -> int:
        return len(self.params)

    def cones(self, angle: float, grasp: Vec2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-point cones: ``lo``, ``hi`` (rad, NaN where empty) and kernel status codes."""
        K.cones_batch(float(angle), float(grasp[0]), float(grasp[1]), *self._args)
        return self._lo.copy(), self._hi.copy(), self._st.copy()

    def intersection(self, angle: float, grasp: Vec2) -> ConeResult:
        """Intersection of the per-point cones (paper eq. 13), with the reason when empty."""
        lo, hi, st, split = self._robust(float(angle), float(grasp[0]), float(grasp[1]))
        if st != K.OK:
            return ConeResult(None, STATUS_TEXT[st])
        return ConeResult(Cone(lo, hi, split), STATUS_TEXT[K.SPLIT if split else K.OK])

    def cone(self, angle: float, grasp: Vec2) -> Cone | None:
        """The intersection cone only (``None`` when empty): the planners' hot path."""
        lo, hi, st, split = self._robust(float(angle), float(grasp[0]), float(grasp[1]))
        return Cone(lo, hi, split) if st == K.OK else None


def _bind_robust(args: tuple):
    """``robust_batch`` with the oracle's arrays bound: ``f(angle, gx, gy)``."""
    if backend() == "native":
        return native.Prepared(args).robust_batch
    return lambda phi, gx, gy: K.robust_batch(phi, gx, gy, *args)


def _bind_sound(args: tuple, extra: tuple):
    """``sound_batch`` with the oracle's arrays bound: ``f(angle, gx, gy)``."""
    if backend() == "native":
        return native.Prepared(args, extra).sound_batch
    return lambda phi, gx, gy: SB.sound_batch(phi, gx, gy, *args, *extra)


def intersect_arcs(lo: np.ndarray, hi: np.ndarray) -> tuple[float, float] | None:
    """Intersection of arcs ``[lo_i, hi_i]`` on the circle (rad), or ``None``.

    The intersection's pieces each start at some ``lo_j``; when it falls in several pieces the
    widest is kept (a subset, so still safe).
    """
    lo = np.ascontiguousarray(lo, dtype=float)
    hi = np.ascontiguousarray(hi, dtype=float)
    a, b, st, _ = K.intersect_batch(lo, hi, np.zeros(lo.shape[0], dtype=np.int64))
    return (float(a), float(b)) if st == K.OK else None


@lru_cache(maxsize=256)
def _oracle(scn: Scenario, mode: ContactMode, which: str) -> ConeOracle:
    d = len(uncertainty_dims(scn))
    z = np.zeros((1, d)) if which == "nominal" else box_vertices(d)
    return ConeOracle(scn, mode, z)


def nominal_oracle(scn: Scenario, mode: ContactMode | None = None) -> ConeOracle:
    """Cached oracle at the nominal parameters."""
    return _oracle(scn, mode or scn.mode, "nominal")


def vertex_oracle(scn: Scenario, mode: ContactMode | None = None) -> ConeOracle:
    """Cached oracle at the ``2^n`` vertices of the uncertainty box (paper eq. 13)."""
    return _oracle(scn, mode or scn.mode, "vertices")


# ------------------------------------------------------------------------------------------
# the sound robust cone (docs/robust-cones.md)
# ------------------------------------------------------------------------------------------

SOUND_TOL = math.radians(0.04)  # certified gap per edge: at most this much narrower than the truth
SOUND_BUDGET = 6000             # sub-boxes per edge before giving up (then: empty, "not certified")
SOUND_SAFETY = 1e-9             # rad, covers floating-point rounding of the bounds (not rigorous)


def _base_layout(scn: Scenario):
    """Nominal base parameters, their box dimension (-1 if certain) and half-widths, laid out
    as in :mod:`contact_modes.sound`: gx gy (offset) cx cy m mu_g N_g, vertices, mus."""
    verts = scn.object.vertices_array
    nv, ns, nc = len(verts), len(scn.surfaces), len(scn.corners)
    base0 = np.concatenate([[0.0, 0.0], np.array(scn.object.com, float),
                            [scn.object.mass, scn.grasp.friction, scn.grasp.force],
                            verts.reshape(-1),
                            [s.friction for s in scn.surfaces], [c.friction for c in scn.corners]])
    bdim = np.full(base0.shape[0], -1, dtype=np.int64)
    bhw = np.zeros(base0.shape[0])
    snames = [s.name for s in scn.surfaces]
    cnames = [c.name for c in scn.corners]
    for j, d in enumerate(uncertainty_dims(scn)):
        parts = d.key.split(".")
        if d.key == "grasp.position":
            k = d.index
        elif d.key == "object.com":
            k = 2 + d.index
        elif d.key == "object.mass":
            k = 4
        elif d.key == "grasp.friction":
            k = 5
        elif d.key == "grasp.force":
            k = 6
        elif parts[:2] == ["object", "vertices"]:
            k = 7 + 2 * int(parts[2]) + d.index
        elif parts[0] == "surfaces":
            k = 7 + 2 * nv + snames.index(parts[1])
        elif parts[0] == "corners":
            k = 7 + 2 * nv + ns + cnames.index(parts[1])
        else:  # pragma: no cover - Scenario validates the keys
            raise ValueError(d.key)
        bdim[k] = j
        bhw[k] = d.half_width
    return base0, bdim, bhw, nv, ns, nc


class SoundOracle:
    """Sound robust cone of one mode, queried per state (the planners' hot path).

    Each edge is its certified worst case over the whole uncertainty box (branch and bound with
    interval derivatives of the closed forms, :mod:`contact_modes.sound`): never wider than the
    cone of any box point, at most ``tol`` narrower per edge. Same interface as
    :class:`ConeOracle`. Nothing is cached across states.
    """

    def __init__(self, scn: Scenario, mode: ContactMode, tol: float = SOUND_TOL,
                 budget: int = SOUND_BUDGET) -> None:
        self.scenario = scn
        self.mode = mode
        self.tol = float(tol)
        self.budget = int(budget)
        self.vertices = ConeOracle(scn, mode, box_vertices(len(uncertainty_dims(scn))))
        self.enc = self.vertices.enc
        self.params = self.vertices.params
        base0, bdim, bhw, nv, ns, nc = _base_layout(scn)
        self.stats = np.zeros(4, dtype=np.int64)  # boxes, interval evaluations, pruned, gave up
        self._extra = (float(scn.grasp.fingers), float(scn.grasp.kappa), base0, bdim, bhw,
                       nv, ns, nc, len(uncertainty_dims(scn)), self.tol, self.budget, self.stats)
        self._sound = _bind_sound(self.vertices._args, self._extra)

    def __len__(self) -> int:
        return len(self.vertices)

    def _run(self, angle: float, grasp: Vec2):
        return self._sound(float(angle), float(grasp[0]), float(grasp[1]))

    def intersection(self, angle: float, grasp: Vec2) -> ConeResult:
        """The sound robust cone with the reason when it is empty."""
        if self._extra[8] == 0:  # no uncertainty: the nominal cone
            return self.vertices.intersection(angle, grasp)
        lo, hi, st, code = self._run(angle, grasp)
        if code == SB.R_UNCERTIFIED:
            return ConeResult(None, "robust cone not certified (a two-piece cone or the "
                                    "search budget inside the uncertainty box); empty to stay sound")
        if st != K.OK:
            where = "a box vertex" if code == SB.R_OK else "an interior point of the box"
            return ConeResult(None, f"{STATUS_TEXT[st]} (at {where})")
        lo, hi = lo + SOUND_SAFETY, hi - SOUND_SAFETY
        if not hi > lo:
            return ConeResult(None, "the worst cases over the uncertainty box leave no direction")
        lo0 = wrap_angle(lo)
        return ConeResult(Cone(lo0, lo0 + (hi - lo)), STATUS_TEXT[K.OK])

    def cone(self, angle: float, grasp: Vec2) -> Cone | None:
        """The sound robust cone only (``None`` when empty): the planners' hot path."""
        if self._extra[8] == 0:
            return self.vertices.cone(angle, grasp)
        lo, hi, st, code = self._run(angle, grasp)
        if code != SB.R_OK or st != K.OK:
            return None
        lo, hi = lo + SOUND_SAFETY, hi - SOUND_SAFETY
        if not hi > lo:
            return None
        lo0 = wrap_angle(lo)
        return Cone(lo0, lo0 + (hi - lo))


@lru_cache(maxsize=256)
def _sound(scn: Scenario, mode: ContactMode) -> SoundOracle:
    return SoundOracle(scn, mode)


def sound_oracle(scn: Scenario, mode: ContactMode | None = None) -> SoundOracle:
    """Cached sound-cone oracle (the object, not its answers: per-state work is never cached)."""
    return _sound(scn, mode or scn.mode)


ROBUST_METHODS = ("sound", "vertex", "box")


def robust_oracle(scn: Scenario, mode: ContactMode | None = None, method: str = "sound"):
    """Cached robust-cone oracle: ``"sound"`` (default), ``"vertex"`` (paper eq. 13)."""
    if method == "sound":
        return sound_oracle(scn, mode)
    if method == "vertex":
        return vertex_oracle(scn, mode)
    raise ValueError(f"robust_oracle method must be 'sound' or 'vertex', not {method!r}")


def _args(scn: Scenario, grasp, mode):
    if not isinstance(scn, Scenario):
        raise TypeError("scenario must be a contact_modes.Scenario (see rrt_inhand.load_scenario)")
    g = scn.grasp.position if grasp is None else (float(grasp[0]), float(grasp[1]))
    return g, (scn.mode if mode is None else mode)


def motion_cone_result(scn: Scenario, angle: float, grasp=None, mode=None) -> ConeResult:
    """Exact nominal motion cone with the reason when it is empty."""
    g, m = _args(scn, grasp, mode)
    return nominal_oracle(scn, m).intersection(angle, g)


def motion_cone(scenario: Scenario, angle: float, grasp=None, mode=None) -> Cone | None:
    """Exact nominal motion cone ``Theta_g`` (paper Sec. III-C) at object angle ``angle`` (rad).

    ``grasp`` (m, object frame) overrides the scenario's in-hand pose, ``mode`` its contact mode.
    Returns ``None`` when the cone is empty.
    """
    return motion_cone_result(scenario, angle, grasp, mode).cone


def robust_motion_cone_result(scn: Scenario, angle: float, grasp=None, mode=None,
                              method: str = "sound") -> ConeResult:
    """Robust cone with the reason when it is empty; see :func:`robust_motion_cone`."""
    g, m = _args(scn, grasp, mode)
    if method == "sound":
        return sound_oracle(scn, m).intersection(angle, g)
    if method == "vertex":
        return vertex_oracle(scn, m).intersection(angle, g)
    if method == "box":
        return box_robust_cone(scn, angle, g, m)
    raise ValueError(f"method must be 'sound', 'vertex' or 'box', not {method!r}")


def robust_motion_cone(scenario: Scenario, angle: float, grasp=None, mode=None,
                       method: str = "sound") -> Cone | None:
    """Robust motion cone (paper Sec. IV).

    ``method="sound"`` (default): each edge's certified worst case over the WHOLE uncertainty box,
    never wider than the cone of any box point and at most 0.03 deg narrower per edge than the
    true worst case (docs/robust-cones.md); empty when a box point's cone is empty (or, rarely,
    when the certificate cannot be completed). ``method="vertex"`` (the paper's eq. 13):
    intersection of the cones at all ``2^n`` vertices of the box; not sound (MECHANICS 7).
    ``method="box"``: grid + L-BFGS-B worst case, unproven and slow, kept for comparison.
    Without uncertainty all equal the nominal cone.
    """
    return robust_motion_cone_result(scenario, angle, grasp, mode, method).cone


# ------------------------------------------------------------------------------------------
# conservative cone over the whole box, and the sampling check of the vertex rule
# ------------------------------------------------------------------------------------------

def _edges_at(scn: Scenario, mode: ContactMode, angle: float, grasp, z: np.ndarray):
    """Edges of the cones at box points ``z``, unwrapped near ``ref``; NaN where empty."""
    orc = ConeOracle(scn, mode, z)
    lo, hi, st = orc.cones(angle, grasp)
    empty = (st != K.OK) & (st != K.SPLIT)
    lo[empty] = np.nan
    hi[empty] = np.nan
    return lo, hi


def box_robust_cone(scn: Scenario, angle: float, grasp, mode: ContactMode,
                    grid: int = 3, refine: int = 3) -> ConeResult:
    """Conservative robust cone: per edge, its worst case over the whole uncertainty box.

    The lower edge's worst case is its maximum over the box, the upper edge's its minimum. A
    grid of ``grid`` levels per dimension (vertices included) locates the worst points; a bounded
    optimisation (L-BFGS-B) refines the ``refine`` worst of them. Angles in rad.
    """
    d = len(uncertainty_dims(scn))
    base = vertex_oracle(scn, mode).intersection(angle, grasp)
    if base.cone is None or d == 0:
        return base
    levels = np.linspace(-1.0, 1.0, grid)
    z = np.array(list(itertools.product(levels, repeat=d)))
    lo, hi = _edges_at(scn, mode, angle, grasp, z)
    if np.isnan(lo).any():
        return ConeResult(None, "some interior point of the uncertainty box has an empty cone")
    ref = base.cone.mid
    # unwrap every edge to the branch nearest the vertex cone's middle
    lo_u = ref + np.array([wrap_angle(x - ref) for x in lo])
    hi_u = lo_u + (hi - lo)
    worst_lo, worst_hi = float(lo_u.max()), float(hi_u.min())

    eps = 1e-4

    def edge_and_grad(zz: np.ndarray, which: int, sign: float):
        # the edge at zz and at d forward (backward at the upper bound) difference points, in
        # one batched kernel call rather than d + 1 separate ones
        steps = np.where(zz + eps <= 1.0, eps, -eps)
        pts = np.vstack([zz, zz + np.diag(steps)])
        a, b = _edges_at(scn, mode, angle, grasp, pts)
        # an empty cone anywhere in the box is the worst case for both edges
        lo1 = np.where(np.isnan(a), 10.0, ref + np.array([wrap_angle(x - ref) for x in a]))
        val = lo1 if which == 0 else np.where(np.isnan(a), ref - 10.0, lo1 + (b - a))
        f = sign * val
        return float(f[0]), (f[1:] - f[0]) / steps

    from scipy import optimize  # only this comparison method needs it (0.5 s to import)

    bounds = [(-1.0, 1.0)] * d
    for which, order in ((0, np.argsort(-lo_u)), (1, np.argsort(hi_u))):
        sign = -1.0 if which == 0 else 1.0  # maximise the lower edge, minimise the upper
        for idx in order[:refine]:
            r = optimize.minimize(edge_and_grad, z[idx], args=(which, sign), jac=True,
                                  method="L-BFGS-B", bounds=bounds, options={"maxiter": 40})
            val = sign * float(r.fun)
            if which == 0:
                worst_lo = max(worst_lo, val)
            else:
                worst_hi = min(worst_hi, val)
    if worst_hi <= worst_lo:
        return ConeResult(None, "the worst cases over the uncertainty box leave no direction")
    lo0 = wrap_angle(worst_lo)
    return ConeResult(Cone(lo0, lo0 + (worst_hi - worst_lo)), STATUS_TEXT[K.OK])


@dataclass(frozen=True)
class RobustCheck:
    """Result of sampling the box interior against a robust cone (angles in rad)."""

    cone: Cone | None
    n_samples: int
    n_violations: int
    max_violation: float
    worst_z: np.ndarray | None

    @property
    def ok(self) -> bool:
        return self.n_violations == 0


def check_robust_cone(scn: Scenario, angle: float, grasp=None, mode=None, n_samples: int = 500,
                      rng: np.random.Generator | int | None = 0,
                      method: str = "sound") -> RobustCheck:
    """Sample the box interior and report where a robust cone sticks out of a sample's cone.

    A violation is a sample whose own cone does not contain the whole robust cone (the vertex
    rule assumes monotonic cones, which fails e.g. on S1 near 61-63 deg, MECHANICS section 7).
    """
    g, m = _args(scn, grasp, mode)
    rng = np.random.default_rng(rng)
    cone = robust_motion_cone(scn, angle, g, m, method=method)
    d = len(uncertainty_dims(scn))
    z = rng.uniform(-1.0, 1.0, size=(n_samples, d))
    lo, hi = _edges_at(scn, m, angle, g, z)
    if cone is None:
        return RobustCheck(None, n_samples, 0, 0.0, None)
    viol = np.zeros(n_samples)
    for i in range(n_samples):
        if np.isnan(lo[i]):
            viol[i] = cone.width
            continue
        s = Cone(lo[i], hi[i])
        # how far the robust cone reaches outside the sample's cone, at either edge
        out_lo = -s.margin(cone.lo) if not s.contains(cone.lo) else 0.0
        out_hi = -s.margin(cone.hi) if not s.contains(cone.hi) else 0.0
        viol[i] = max(out_lo, out_hi)
    bad = viol > 1e-9
    worst = int(np.argmax(viol))
    return RobustCheck(cone, n_samples, int(bad.sum()), float(viol.max()),
                       z[worst] if bad.any() else None)


# ------------------------------------------------------------------------------------------
# linear-cone baseline (Chavan-Dafle et al.; paper Fig. 6)
# ------------------------------------------------------------------------------------------

def nominal_loads(scn: Scenario, angle: float, grasp, mode: ContactMode):
    """Rows G, w1, w2, e (MECHANICS 3-4) of the nominal model at a state:
    ``(status, L (4, 3), tau (3,), encoded mode, nominal parameters)``."""
    orc = nominal_oracle(scn, mode)
    e, p = orc.enc, orc.params
    L = np.empty((4, 3))
    st = K.loads(float(angle), float(grasp[0]), float(grasp[1]), e.omega, e.kind, e.ctype,
                 e.cidx, e.eidx, e.along, e.slide, e.snormal, p.com[0], p.mass[0], p.verts[0],
                 p.surf_mu[0], p.corner_mu[0], L)
    return st, L, p.tau[0], e, p


def _wedge(a: np.ndarray, b: np.ndarray) -> Cone | None:
    a1 = math.atan2(a[1], a[0])
    dl = wrap_angle(math.atan2(b[1], b[0]) - a1)
    if abs(dl) >= math.pi - 1e-12:
        return None
    lo = a1 if dl >= 0 else a1 + dl
    lo = wrap_angle(lo)
    return Cone(lo, lo + abs(dl))


def linear_motion_cone(scenario: Scenario, angle: float, grasp=None, mode=None) -> Cone | None:
    """Linear-cone approximation of the motion cone (the baseline of paper Fig. 6).

    The WMS is replaced by the linear cone spanned by ``W(psi=0)/tau`` and ``W(psi=pi/2)/tau``
    (MECHANICS section 5); only defined for the two-ray modes.
    """
    g, m = _args(scenario, grasp, mode)
    st, L, tau, enc, _ = nominal_loads(scenario, angle, g, m)
    if st != K.OK or enc.kind == K.KIND_SLIDE1:
        return None
    arc = np.empty(10)
    if K.arc_setup(L[0], L[1], L[2], tau, arc) != K.OK:
        return None
    W1 = L[0] + arc[8] * L[1]
    W2 = L[0] + arc[9] * L[2]
    om = L[3, 2]
    Md = np.array([[-1.0 / tau[0], 0.0, L[3, 0] / (tau[2] * om)],
                   [0.0, -1.0 / tau[0], L[3, 1] / (tau[2] * om)]])
    adm1, adm2 = om * W1[2] > 0, om * W2[2] > 0
    if adm1 and adm2:
        return _wedge(Md @ W1, Md @ W2)
    if not (adm1 or adm2):
        return None
    a1, a2 = (-W2[2], W1[2]) if W1[2] * W2[2] < 0 else (0.0, 0.0)
    a1, a2 = abs(a1), abs(a2)
    W0 = a1 * W1 + a2 * W2  # chord point with W_m = 0
    d_adm = Md @ (W1 if adm1 else W2)
    return _wedge(d_adm, -W0[:2]) if adm1 else _wedge(-W0[:2], d_adm)


__all__ = [
    "Cone",
    "ConeOracle",
    "ConeResult",
    "RobustCheck",
    "ModelError",
    "box_robust_cone",
    "check_robust_cone",
    "intersect_arcs",
    "linear_motion_cone",
    "motion_cone",
    "motion_cone_result",
    "nominal_oracle",
    "robust_motion_cone",
    "robust_motion_cone_result",
    "robust_oracle",
    "sound_oracle",
    "SoundOracle",
    "vertex_oracle",
    "wrap_angle",
]
