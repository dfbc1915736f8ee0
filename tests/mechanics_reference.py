"""An independent brute-force model of the in-gripper mechanics, written from MECHANICS.md only.

It deliberately imports nothing from ``contact_modes``: it reads the TOML-shaped scenario dict of
INTERFACES.md and recomputes loads, the WS-LS arc, motion cones and decompositions by dense
sampling plus 1-D root finding / bounded minimisation (scipy), so that the verification tests
compare two implementations that share only the written contract.

Angles in radians, SI units. Section numbers refer to MECHANICS.md, equation numbers to the paper
(Liang et al., ICRA 2024).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

G_ACC = 9.81  # m/s^2 (MECHANICS 1)
TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi


def wrap(a):
    """Angle(s) wrapped into (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), TWO_PI)


def rot2(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def perp(r: np.ndarray) -> np.ndarray:
    """``omega`` x ``r`` per unit omega: (-r_y, r_x) (MECHANICS 4)."""
    return np.array([-r[1], r[0]])


def cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def tau_of(d: dict) -> np.ndarray:
    """Limit-surface semi-axes squared (MECHANICS 2, paper eq. 1): F = fingers mu_g N_g."""
    g = d["grasp"]
    kappa = g.get("kappa")
    if kappa is None:
        kappa = 0.6 * g.get("patch_radius", 0.01)
    f = g.get("fingers", 2) * g["friction"] * g["force"]
    return np.array([f * f, f * f, (kappa * f) ** 2])


# ------------------------------------------------------------------------------------------
# loads and EMS (MECHANICS 3-4)
# ------------------------------------------------------------------------------------------

@dataclass
class WorldContact:
    """One contact at a state: lever arm r = p - grasp centre (world axes), inward unit normal n,
    tangent t = (n_y, -n_x), friction mu, declared slide."""

    r: np.ndarray
    n: np.ndarray
    t: np.ndarray
    mu: float
    slide: int

    def rays(self) -> list[np.ndarray]:
        """Force rays (MECHANICS 3): sticking n + mu t, n - mu t; sliding n - mu s t."""
        if self.slide == 0:
            return [self.n + self.mu * self.t, self.n - self.mu * self.t]
        return [self.n - self.mu * self.slide * self.t]

    def wrench(self, f: np.ndarray) -> np.ndarray:
        """Planar wrench [fx, fy, r x f] about the grasp centre (MECHANICS 1)."""
        return np.array([f[0], f[1], self.r[0] * f[1] - self.r[1] * f[0]])

    def point_velocity(self, v: np.ndarray) -> np.ndarray:
        """Velocity of the object's material point at the contact for twist v = [vx, vy, om]."""
        return v[:2] + v[2] * perp(self.r)


def world_contacts(d: dict, phi: float, grasp, contacts) -> list[WorldContact]:
    verts = np.array(d["object"]["vertices"], dtype=float)
    g = np.asarray(grasp, dtype=float)
    R = rot2(phi)
    surfaces = {s["name"]: s for s in d.get("surfaces", [])}
    corners = {c["name"]: c for c in d.get("corners", [])}
    out = []
    for c in contacts:
        if "vertex" in c:
            s = surfaces[c["surface"]]
            p = verts[c["vertex"]]
            n = np.array(s["normal"], dtype=float)
            mu = float(s["friction"])
        else:
            k = c["face"]
            a, b = verts[k], verts[(k + 1) % len(verts)]
            u = (b - a) / np.linalg.norm(b - a)
            p = a + c["along"] * u
            n = R @ np.array([-u[1], u[0]])  # inward normal of a CCW face, turned with the object
            mu = float(corners[c["corner"]]["friction"])
        out.append(WorldContact(R @ (p - g), n, np.array([n[1], -n[0]]), mu, int(c.get("slide", 0))))
    return out


@dataclass
class Loads:
    """G, the force-ray wrenches, the EMS ray e (|e_om| = 1) and the contacts, or a reason."""

    kind: str                      # "stick", "slide2", "slide1"
    G: np.ndarray
    w: list[np.ndarray]
    e: np.ndarray | None
    contacts: list[WorldContact]
    tau: np.ndarray
    omega: int
    empty_reason: str | None = None


def loads(d: dict, phi: float, grasp=None, mode: dict | None = None) -> Loads:
    mode = d["mode"] if mode is None else mode
    grasp = d["grasp"]["position"] if grasp is None else grasp
    omega = -1 if mode["rotation"] == "cw" else 1
    cs = world_contacts(d, phi, grasp, mode["contacts"])
    m = d["object"]["mass"]
    rc = rot2(phi) @ (np.asarray(d["object"]["com"], float) - np.asarray(grasp, float))
    G = np.array([0.0, -m * G_ACC, -m * G_ACC * rc[0]])  # mz = r_x f_y - r_y f_x with f = (0, -mg)
    tau = tau_of(d)
    slides = [c.slide for c in cs]
    if len(cs) == 1:
        c = cs[0]
        w = [c.wrench(f) for f in c.rays()]
        # rotation about the contact point: v + om perp(r) = 0 (MECHANICS 4)
        e = np.array([omega * c.r[1], -omega * c.r[0], omega], dtype=float)
        return Loads("stick" if slides[0] == 0 else "slide1", G, w, e, cs, tau, omega)
    if len(cs) == 2 and all(s != 0 for s in slides):
        w = [c.wrench(c.rays()[0]) for c in cs]
        A = np.array([cs[0].n, cs[1].n])
        b = -omega * np.array([cs[0].n @ perp(cs[0].r), cs[1].n @ perp(cs[1].r)])
        v = np.linalg.solve(A, b)
        e = np.array([v[0], v[1], omega], dtype=float)
        reason = None
        for c in cs:
            if (c.t @ c.point_velocity(e)) * c.slide <= 0:
                reason = "contradiction"
        return Loads("slide2", G, w, e, cs, tau, omega, reason)
    raise ValueError(f"unsupported mode {mode}")


def ls_value(W: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``sum(W_i^2 / tau_i)`` along the last axis (1 on the limit surface, eq. 1)."""
    return np.sum(W * W / tau, axis=-1)


def direction(W: np.ndarray, e: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Gripper translation per unit alpha, d(W) = (W_m / (tau_3 e_om)) e_xy - W_xy / tau_1
    (MECHANICS 5); W may be (..., 3)."""
    W = np.asarray(W, dtype=float)
    return (W[..., 2:3] / (tau[2] * e[2])) * e[:2] - W[..., :2] / tau[0]


class Arc:
    """The WS-LS arc parameterised by psi in [0, pi/2]: t = s (cos psi, sin psi) (MECHANICS 3)."""

    def __init__(self, L: Loads) -> None:
        self.L = L
        self.D = 1.0 / L.tau
        self.c = float(L.G @ (self.D * L.G)) - 1.0

    def s(self, psi):
        psi = np.asarray(psi, dtype=float)
        u1, u2 = np.cos(psi), np.sin(psi)
        w1, w2 = self.L.w
        Wu = u1[..., None] * w1 + u2[..., None] * w2
        a = np.sum(Wu * Wu * self.D, axis=-1)
        b = np.sum(Wu * self.L.G * self.D, axis=-1)
        return (-b + np.sqrt(b * b - a * self.c)) / a

    def t(self, psi):
        psi = np.asarray(psi, dtype=float)
        s = self.s(psi)
        return np.stack([s * np.cos(psi), s * np.sin(psi)], axis=-1)

    def W(self, psi):
        t = self.t(psi)
        return self.L.G + t[..., :1] * self.L.w[0] + t[..., 1:] * self.L.w[1]

    def g(self, psi):
        """Admissibility W_m e_om (> 0 admissible, MECHANICS 5)."""
        return self.W(psi)[..., 2] * self.L.e[2]

    def d(self, psi):
        return direction(self.W(psi), self.L.e, self.L.tau)

    def ang(self, psi):
        dd = self.d(psi)
        return np.arctan2(dd[..., 1], dd[..., 0])


# ------------------------------------------------------------------------------------------
# brute-force cones
# ------------------------------------------------------------------------------------------

@dataclass
class RefCone:
    """Brute-force cone: the admissible pieces' direction arcs (unwrapped [lo, hi]) and the
    union (``None`` when empty). ``split`` when the pieces' arcs are disjoint. ``kinds`` names
    what makes each piece's lo and hi edge (MECHANICS 5): "end" (psi = 0 or pi/2), "root"
    (W_m = 0) or "interior" (an interior extreme of the angle); "slide" for the slide*t edge."""

    pieces: list[tuple[float, float]]
    psi_pieces: list[tuple[float, float]]
    kinds: list[tuple[str, str]]
    union: tuple[float, float] | None
    split: bool
    reason: str

    @property
    def empty(self) -> bool:
        return self.union is None

    @property
    def width(self) -> float:
        return 0.0 if self.union is None else self.union[1] - self.union[0]

    def kept(self) -> tuple[float, float] | None:
        """What one interval may report: the union, or the wider piece when split (MECHANICS 5)."""
        if not self.split:
            return self.union
        return max(self.pieces, key=lambda p: p[1] - p[0])

    def kept_kinds(self) -> tuple[str, str]:
        """Edge kinds of :meth:`kept` (only meaningful for a single piece or a split)."""
        if len(self.pieces) == 1:
            return self.kinds[0]
        i = max(range(len(self.pieces)), key=lambda j: self.pieces[j][1] - self.pieces[j][0])
        return self.kinds[i] if self.split else ("union", "union")

    def contains(self, theta: float, tol: float = 0.0) -> bool:
        """True when theta is in some piece's arc (or within tol of it)."""
        for lo, hi in self.pieces:
            x = (theta - lo) % TWO_PI
            if x <= hi - lo + tol or x >= TWO_PI - tol:
                return True
        return False


def _range_on(f, a: float, b: float, n: int) -> tuple[float, float, float, float]:
    """Range of the continuous angle function f over [a, b]: dense samples (uniform plus geometric
    clusters at both ends, where f swings fast next to W_m = 0), unwrapped, with every local
    extreme refined by a bounded scalar minimisation. Returns (lo, hi, x_lo, x_hi)."""
    if b <= a:
        x = np.array([a])
    else:
        geo = np.logspace(-15, -1.5, 80) * (b - a)
        x = np.unique(np.concatenate([np.linspace(a, b, n), a + geo, b - geo]))
    y = np.unwrap(f(x))
    i_lo, i_hi = int(np.argmin(y)), int(np.argmax(y))
    best = [(y[i_lo], x[i_lo]), (y[i_hi], x[i_hi])]  # (value, where) of the min and the max
    dy = np.diff(y)
    for i in np.nonzero(dy[:-1] * dy[1:] <= 0)[0] + 1:
        ref = y[i]
        if min(ref - best[0][0], best[1][0] - ref) > 1e-2:
            continue  # a local extreme this far inside the range cannot be a global one
        for k, sgn in ((0, -1.0), (1, 1.0)):
            def h(z, ref=ref, sgn=sgn):
                return -sgn * (ref + float(wrap(f(np.array(z)) - ref)))
            r = optimize.minimize_scalar(h, bounds=(x[i - 1], x[i + 1]), method="bounded",
                                         options={"xatol": 1e-14})
            val = y[i] + (float(-sgn * r.fun) - ref)
            if (val < best[0][0]) if k == 0 else (val > best[1][0]):
                best[k] = (val, float(r.x))
    return float(best[0][0]), float(best[1][0]), float(best[0][1]), float(best[1][1])


def _roots(g, a: float, b: float, n: int) -> list[float]:
    x = np.linspace(a, b, n)
    y = g(x)
    out = []
    for i in np.nonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]:
        out.append(optimize.brentq(lambda z: float(g(np.array(z))), x[i], x[i + 1], xtol=1e-15,
                                   rtol=4 * np.finfo(float).eps, maxiter=200))
    return out


def _union(pieces: list[tuple[float, float]]) -> tuple[tuple[float, float] | None, bool]:
    """Union of one or two arcs on the circle: (arc, split)."""
    if not pieces:
        return None, False
    if len(pieces) == 1:
        return pieces[0], False
    (a1, a2), (b1, b2) = pieces
    shift = a1 + (b1 - a1) % TWO_PI
    b2s = b2 + (shift - b1)
    if shift <= a2:
        return (a1, max(a2, b2s)), False
    if b2s - TWO_PI >= a1:
        return (shift - TWO_PI, max(a2, b2s - TWO_PI)), False
    return None, True


def _kind(x: float, a: float, b: float) -> str:
    tol = 1e-9 * max(b - a, 1e-300)
    if abs(x - a) <= tol or abs(x - b) <= tol:
        end = a if abs(x - a) <= tol else b
        return "end" if end in (0.0, HALF_PI) else "root"
    return "interior"


def cone_bruteforce(d: dict, phi: float, grasp=None, mode: dict | None = None,
                    n: int = 4001) -> RefCone:
    """Exact motion cone by brute force (MECHANICS 5; paper Sec. III-C)."""
    L = loads(d, phi, grasp, mode)
    if float(L.G @ (L.G / L.tau)) >= 1.0:
        return RefCone([], [], [], None, False, "cannot hold")
    if L.empty_reason:
        return RefCone([], [], [], None, False, L.empty_reason)
    if L.kind == "slide1":
        return _cone_slide1(L)
    arc = Arc(L)
    bps = [0.0, *_roots(arc.g, 0.0, HALF_PI, n), HALF_PI]
    psi_pieces = [(a, b) for a, b in zip(bps[:-1], bps[1:], strict=True)
                  if b > a and arc.g(np.array(0.5 * (a + b))) > 0]
    ranges = [_range_on(arc.ang, a, b, n) for a, b in psi_pieces]
    pieces = [(r[0], r[1]) for r in ranges]
    kinds = [(_kind(r[2], a, b), _kind(r[3], a, b)) for r, (a, b) in zip(ranges, psi_pieces,
                                                                          strict=True)]
    union, split = _union(pieces)
    reason = "ok" if pieces else "no admissible arc point"
    return RefCone(pieces, psi_pieces, kinds, union, split, "split" if split else reason)


def _cone_slide1(L: Loads) -> RefCone:
    """One sliding contact, 2-D EMS (MECHANICS 5): W* the single point of WS-LS; the cone is
    spanned by d(W*) and slide t (sampled along the chord between the two unit vectors)."""
    c = L.contacts[0]
    w = L.w[0]
    D = 1.0 / L.tau
    a, b, cc = w @ (D * w), w @ (D * L.G), L.G @ (D * L.G) - 1.0
    s = (-b + math.sqrt(b * b - a * cc)) / a
    Wst = L.G + s * w
    if Wst[2] * L.e[2] <= 0:
        return RefCone([], [], [], None, False, "no admissible arc point")
    d1 = direction(Wst, L.e, L.tau)
    d2 = c.slide * c.t
    d1 = d1 / np.linalg.norm(d1)
    lam = np.linspace(0.0, 1.0, 20001)
    v = (1 - lam)[:, None] * d1 + lam[:, None] * d2
    y = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    arc = (float(y.min()), float(y.max()))
    kinds = ("dW*", "slide") if y[-1] > y[0] else ("slide", "dW*")
    return RefCone([arc], [(0.0, 0.0)], [kinds], arc, False, "ok")


def linear_cone_bruteforce(d: dict, phi: float, grasp=None, mode: dict | None = None,
                           n: int = 4001) -> tuple[float, float] | None:
    """Linear-cone baseline by brute force (MECHANICS 5): the WMS replaced by the cone of its two
    edge rays W(psi=0), W(psi=pi/2); directions of d over the admissible part of the chord."""
    L = loads(d, phi, grasp, mode)
    if float(L.G @ (L.G / L.tau)) >= 1.0 or L.empty_reason or L.kind == "slide1":
        return None
    arc = Arc(L)
    W1, W2 = arc.W(np.array(0.0)), arc.W(np.array(HALF_PI))

    def Wl(lam):
        lam = np.asarray(lam, dtype=float)[..., None]
        return (1 - lam) * W1 + lam * W2

    def g(lam):
        return Wl(lam)[..., 2] * L.e[2]

    def f(lam):
        dd = direction(Wl(lam), L.e, L.tau)
        return np.arctan2(dd[..., 1], dd[..., 0])

    bps = [0.0, *_roots(g, 0.0, 1.0, n), 1.0]
    pieces = [_range_on(f, a, b, n)[:2] for a, b in zip(bps[:-1], bps[1:], strict=True)
              if b > a and g(np.array(0.5 * (a + b))) > 0]
    union, _ = _union(pieces)
    return union


# ------------------------------------------------------------------------------------------
# decomposition of a gripper direction (MECHANICS 6)
# ------------------------------------------------------------------------------------------

@dataclass
class RefDecomposition:
    psi: float
    W: np.ndarray
    alpha: float
    v_h: np.ndarray
    v_w: np.ndarray
    gripper: np.ndarray

    @property
    def slip(self) -> float:
        return float(np.hypot(self.v_h[0], self.v_h[1]))


def decompose_bruteforce(d: dict, phi: float, theta: float, grasp=None, mode: dict | None = None,
                         n: int = 4001) -> RefDecomposition | None:
    """Arc point(s) whose gripper direction is theta (per radian of rotation, |omega| = 1); the
    least-slip one, or None when no admissible arc point has that direction (two-ray modes)."""
    L = loads(d, phi, grasp, mode)
    arc = Arc(L)
    u = np.array([math.cos(theta), math.sin(theta)])

    def x(psi):
        dd = arc.d(psi)
        return dd[..., 0] * u[1] - dd[..., 1] * u[0]

    cands = []
    bps = [0.0, *_roots(arc.g, 0.0, HALF_PI, n), HALF_PI]
    for a, b in zip(bps[:-1], bps[1:], strict=True):
        if not (b > a and arc.g(np.array(0.5 * (a + b))) > 0):
            continue
        for p in _roots(x, a, b, n):
            if arc.d(np.array(p)) @ u > 0 and arc.g(np.array(p)) > 0:
                cands.append(p)
    if not cands:
        return None
    out = []
    for p in cands:
        W = arc.W(np.array(p))
        alpha = L.tau[2] / abs(W[2])
        v_h = alpha * W / L.tau  # paper eq. 2
        v_w = L.e.copy()          # beta = 1 per radian: beta e_om = alpha W_m / tau_3 = +-1
        out.append(RefDecomposition(p, W, alpha, v_h, v_w, v_w[:2] - v_h[:2]))
    return min(out, key=lambda r: r.slip)


def gravity_ratio(d: dict, phi: float, grasp=None) -> float:
    grasp = d["grasp"]["position"] if grasp is None else grasp
    m = d["object"]["mass"]
    rc = rot2(phi) @ (np.asarray(d["object"]["com"], float) - np.asarray(grasp, float))
    G = np.array([0.0, -m * G_ACC, -m * G_ACC * rc[0]])
    return float(G @ (G / tau_of(d)))


# ------------------------------------------------------------------------------------------
# random scenarios
# ------------------------------------------------------------------------------------------

KINDS = ("stick", "corner-stick", "slide2", "slide2-corner", "slide1", "corner-slide1")


def _unit(a: float) -> list[float]:
    return [math.cos(a), math.sin(a)]


def random_polygon(rng: np.random.Generator) -> np.ndarray:
    """A rectangle (half the time) or a random strictly convex CCW polygon, metres."""
    if rng.random() < 0.5:
        w, h = rng.uniform(0.02, 0.25), rng.uniform(0.015, 0.15)
        return np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    k = int(rng.integers(3, 8))
    while True:
        ang = np.sort(rng.uniform(0.0, TWO_PI, k))
        gaps = np.diff(np.concatenate([ang, [ang[0] + TWO_PI]]))
        if gaps.min() > 0.3 and gaps.max() < math.pi - 0.1:
            break
    a, b = rng.uniform(0.02, 0.12, 2)
    pts = np.stack([a * np.cos(ang), b * np.sin(ang)], axis=1)
    c, s = math.cos(rng.uniform(0, TWO_PI)), math.sin(rng.uniform(0, TWO_PI))
    pts = pts @ np.array([[c, s], [-s, c]])
    return pts - pts[0]  # vertex 0 at the object origin


def interior_point(rng: np.random.Generator, verts: np.ndarray, shrink: float = 0.8) -> list[float]:
    w = rng.dirichlet(np.ones(len(verts)))
    p = w @ verts
    cen = verts.mean(axis=0)
    return [float(v) for v in cen + shrink * (p - cen)]


def random_case(rng: np.random.Generator, kind: str) -> tuple[dict, float]:
    """A random scenario dict (INTERFACES.md shape) of the given mode kind and an angle (rad)
    at which the grasp holds the object (G^T D G < 0.9)."""
    verts = random_polygon(rng)
    nv = len(verts)
    phi = float(rng.uniform(-math.pi, math.pi))
    rotation = "cw" if rng.random() < 0.5 else "ccw"
    d = {
        "name": f"random-{kind}",
        "object": {"vertices": verts.tolist(), "mass": float(rng.uniform(0.02, 0.5)),
                   "com": interior_point(rng, verts)},
        "grasp": {"position": interior_point(rng, verts), "friction": float(rng.uniform(0.2, 0.8)),
                  "force": float(rng.uniform(5.0, 40.0)),
                  "patch_radius": float(rng.uniform(0.005, 0.02)),
                  "fingers": int(rng.choice([1, 2]))},
        "surfaces": [], "corners": [],
        "mode": {"rotation": rotation, "contacts": []},
        "task": {"start_angle_deg": math.degrees(phi), "goal_angle_deg": math.degrees(phi) + 10.0},
    }
    while gravity_ratio(d, phi) >= 0.9:
        d["object"]["mass"] *= 0.5
    mu = lambda: float(rng.uniform(0.0, 1.0))  # noqa: E731
    cs = d["mode"]["contacts"]
    if kind in ("stick", "slide1"):
        d["surfaces"].append({"name": "s0", "point": [0.0, 0.0],
                              "normal": _unit(rng.uniform(0, TWO_PI)), "friction": mu()})
        cs.append({"vertex": int(rng.integers(nv)), "surface": "s0",
                   "slide": 0 if kind == "stick" else int(rng.choice([-1, 1]))})
    elif kind in ("corner-stick", "corner-slide1"):
        d["corners"].append({"name": "c0", "point": [0.0, 0.0], "friction": mu()})
        k = int(rng.integers(nv))
        length = float(np.linalg.norm(verts[(k + 1) % nv] - verts[k]))
        cs.append({"corner": "c0", "face": k, "along": float(rng.uniform(0.05, 0.95)) * length,
                   "slide": 0 if kind == "corner-stick" else int(rng.choice([-1, 1]))})
    else:
        # floor + wall (slightly tilted) or two random normals at least 30 deg apart
        if rng.random() < 0.6:
            a1 = math.pi / 2 + rng.uniform(-0.3, 0.3)
            a2 = (math.pi if rng.random() < 0.5 else 0.0) + rng.uniform(-0.3, 0.3)
        else:
            a1 = rng.uniform(0, TWO_PI)
            a2 = a1 + rng.choice([-1, 1]) * rng.uniform(math.radians(30), math.radians(150))
        d["surfaces"].append({"name": "floor", "point": [0.0, 0.0], "normal": _unit(a1),
                              "friction": mu()})
        i, j = (int(v) for v in rng.choice(nv, size=2, replace=False))
        cs.append({"vertex": i, "surface": "floor", "slide": 1})
        if kind == "slide2":
            d["surfaces"].append({"name": "wall", "point": [0.0, 0.0], "normal": _unit(a2),
                                  "friction": mu()})
            cs.append({"vertex": j, "surface": "wall", "slide": 1})
        else:
            d["corners"].append({"name": "c0", "point": [0.0, 0.0], "friction": mu()})
            k = int(rng.integers(nv))
            length = float(np.linalg.norm(verts[(k + 1) % nv] - verts[k]))
            cs.append({"corner": "c0", "face": k, "along": float(rng.uniform(0.05, 0.95)) * length,
                       "slide": 1})
        # slide signs: mostly the ones the EMS implies (non-empty cones), else random
        L = loads(d, phi)
        consistent = rng.random() < 0.75
        for c, wc in zip(cs, L.contacts, strict=True):
            vt = wc.t @ wc.point_velocity(L.e)
            c["slide"] = int(np.sign(vt)) if consistent and vt != 0 else int(rng.choice([-1, 1]))
    return d, phi
