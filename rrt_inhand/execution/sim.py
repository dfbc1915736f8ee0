"""MuJoCo simulated robot: the default "hardware" the executor drives.

The model is generated from the scenario (MJCF string, :func:`build_mjcf`). Conventions follow
docs/conventions.md: the plane of motion is world x-y, gravity ``(0, -9.81, 0)``; the object is its
polygon extruded along z (``depth``), a box geom when the polygon is an axis-aligned rectangle
(the paper's pegs) and a convex mesh otherwise, on planar joints (x, y slides and a hinge about
z, no z motion). The gripper is a heavy gravity-compensated palm on x, y slide joints driven by
stiff position servos with the commanded velocity fed forward; each finger is a sphere pad on a
z slide pressed onto a face of the object by a force actuator with the grip force ``N_g``
(finger 0 at +z, finger 1 at -z), touching it at the grasp centre. Contacts are explicit pairs
only: pad-object condim 4 (elliptic cone, torsional coefficient ``kappa * mu_g``: each pad's
friction set is the ellipsoid of paper eq. 1, and the two pads together give
``F = fingers * mu_g * N_g``), object-environment condim 3 with each surface's or corner's
friction. Solver settings from ``ARCHITECTURE.md``: Newton, ``implicitfast``, elliptic cone,
``noslip_iterations`` 100, contact ``solref 0.002 1``, ``solimp 0.95 0.99 0.001``, time step
0.5 ms; plus ``impratio`` 100. Measured with MuJoCo 4.0.1: the noslip pass changes nothing
(a box pushed at 0.2 of its friction limit creeps 25.6 um/s with 0 or 100 noslip iterations,
bit for bit), and soft friction creeps in proportion to ``1 / impratio`` (0.26 um/s at 100);
without ``impratio`` the S1 pivot's sticking vertex slides 6 mm.

Environment: each surface is a plane geom (an exact half-plane); each corner is a box whose
edge along z sits at the corner point: with ``n`` the inward normal and ``e`` the direction of
the object face nearest to the corner at the start pose, the box fills the quadrant spanned by
``-n`` and ``-sigma e`` (``sigma`` = +1 for the scenario's ``[mode]`` rotation cw, -1 ccw), so
the part of the face that swings down as the object turns has free space (the box of S3).

Putting the object where the planner's estimate is wrong (:class:`SimOptions`): ``true_grasp``
(object frame, m) places the object at the planned start pose against the environment but
holds it at the true grasp, so the physical gripper is offset from where the robot believes it
is by ``R(angle) (true_grasp - grasp)``; ``true_com`` (object frame, m), ``true_mass`` (kg) and
``true_friction`` ({surface or corner name or "grasp": mu}) replace the scenario's values;
``object_shift`` (world, m) starts the object that far from the planned pose, the palm with it
(a true polygon other than the plan's, re-seated on its start contacts: the campaign's vertex
draws).
The robot-frame offset (that one plus the pre-load travel) is applied to every setpoint, so the
plan is executed as the deltas it describes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np

from contact_modes import Scenario
from contact_modes.constants import GRAVITY
from rrt_inhand.errors import RobotError, ScenarioError
from rrt_inhand.execution.driver import (
    Limits,
    ObjectObservation,
    RobotState,
    Setpoint,
    StartPose,
)
from rrt_inhand.execution.inputs import as_scenario, rot

__all__ = ["SimDriver", "SimOptions", "SimWorld", "build_mjcf", "limit_surface_value"]


def _mujoco():
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise RobotError("the MuJoCo simulator is not installed (pip install "
                         "'rrt-inhand[sim]')") from exc
    return mujoco


@dataclass(frozen=True)
class SimOptions:
    """Simulator settings. Lengths m, masses kg, forces N, times s.

    ``preload_force`` is the total normal load the environment contacts should carry before
    execution starts (None: 0.85 of the grasp's force limit ``F``, about the 14 N that
    ``ARCHITECTURE.md`` measured for S1); the gripper presses at ``preload_speed`` until that
    load, or until the object starts to slip in the hand (grasp moved ``preload_slip``, or
    the angle ``preload_slip / 0.1 m``), or for at most ``preload_travel``. ``gravity`` False
    switches gravity off (the pad slip-onset test).
    """

    depth: float = 0.03
    timestep: float = 5e-4
    pad_radius: float = 0.005
    palm_mass: float = 50.0
    palm_kp: float = 5e6
    finger_mass: float = 0.05
    solref: tuple[float, float] = (0.002, 1.0)
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    noslip_iterations: int = 100
    impratio: float = 100.0
    gravity: bool = True
    settle_time: float = 0.1
    preload_force: float | None = None
    preload_speed: float = 1e-3
    preload_travel: float = 5e-3
    preload_slip: float = 5e-6
    corner_size: float = 0.05
    true_grasp: tuple[float, float] | None = None
    true_com: tuple[float, float] | None = None
    true_mass: float | None = None
    true_friction: Mapping[str, float] = field(default_factory=dict)
    object_shift: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("depth", "timestep", "pad_radius", "impratio", "preload_slip", "palm_mass",
                     "palm_kp", "finger_mass", "preload_speed", "preload_travel", "corner_size"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"SimOptions.{name} must be positive, got {v!r}")
        if self.settle_time < 0:
            raise ValueError(f"SimOptions.settle_time must be >= 0, got {self.settle_time!r}")
        if self.preload_force is not None and self.preload_force < 0:
            raise ValueError(f"SimOptions.preload_force must be >= 0, got {self.preload_force}")
        for name in ("true_grasp", "true_com", "object_shift"):
            v = getattr(self, name)
            if v is not None:
                x, y = (float(c) for c in v)
                if not (math.isfinite(x) and math.isfinite(y)):
                    raise ValueError(f"SimOptions.{name} must be finite, got {v!r}")
                object.__setattr__(self, name, (x, y))
        for k, mu in self.true_friction.items():
            if not (isinstance(mu, int | float) and mu >= 0):
                raise ValueError(f"SimOptions.true_friction[{k!r}] must be >= 0, got {mu!r}")
        object.__setattr__(self, "true_friction", dict(self.true_friction))


def limit_surface_value(w_grasp: np.ndarray, tau: np.ndarray) -> float:
    """``sqrt(sum(w_i^2 / tau_i))`` of a planar wrench ``[fx, fy, mz]`` (N, N, N m) about the
    grasp centre: 1 on the limit surface (paper eq. 1), below 1 inside."""
    w = np.asarray(w_grasp, dtype=float)
    return float(math.sqrt(float(np.sum(w * w / np.asarray(tau, dtype=float)))))


def _fmt(*xs: float) -> str:
    return " ".join(f"{float(x):.12g}" for x in xs)


def _is_axis_rectangle(v: np.ndarray) -> bool:
    if v.shape[0] != 4:
        return False
    xs, ys = np.unique(np.round(v[:, 0], 12)), np.unique(np.round(v[:, 1], 12))
    if xs.size != 2 or ys.size != 2:
        return False
    corners = {(round(x, 12), round(y, 12)) for x in xs for y in ys}
    return corners == {(round(p[0], 12), round(p[1], 12)) for p in v}


def _polygon_inertia(v: np.ndarray, mass: float, com: np.ndarray) -> float:
    """Moment of inertia (kg m^2) about z through ``com`` of a uniform lamina ``v`` of mass."""
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * np.sum(cross)
    centroid = np.array([np.sum((x + xn) * cross), np.sum((y + yn) * cross)]) / (6 * area)
    j_origin = np.sum(cross * (x * x + x * xn + xn * xn + y * y + y * yn + yn * yn)) / 12.0
    j_centroid = j_origin - area * float(centroid @ centroid)
    density = mass / area
    return float(density * j_centroid + mass * float(np.sum((centroid - com) ** 2)))


def _nearest_face(v: np.ndarray, point: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(inward unit normal, unit direction, distance) in the object frame of the face of
    polygon ``v`` nearest to ``point``."""
    best, n_best, e_best = math.inf, None, None
    k = v.shape[0]
    for i in range(k):
        a, b = v[i], v[(i + 1) % k]
        e = b - a
        s = float(np.clip(np.dot(point - a, e) / np.dot(e, e), 0.0, 1.0))
        d = float(np.linalg.norm(point - (a + s * e)))
        if d < best:
            u = e / np.linalg.norm(e)
            best, n_best, e_best = d, np.array([-u[1], u[0]]), u
    return n_best, e_best, best


def build_mjcf(scenario: Mapping | Scenario, start: StartPose,
               options: SimOptions | None = None) -> str:
    """The MJCF model (a string) of ``scenario`` with the object at the planned ``start`` pose
    and the palm at the (true) grasp. See the module docstring for the model."""
    opt = options or SimOptions()
    sc = as_scenario(scenario)
    verts = sc.object.vertices_array
    e = np.roll(verts, -1, axis=0) - verts
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    if np.any(cross <= 0):
        raise ScenarioError("object.vertices", verts.tolist(),
                            "a convex polygon (the simulator extrudes convex objects)")
    mu = dict(opt.true_friction)
    known = {"grasp"} | {s.name for s in sc.surfaces} | {c.name for c in sc.corners}
    unknown = sorted(set(mu) - known)
    if unknown:
        raise ScenarioError("true_friction", unknown, f"names among {sorted(known)}")
    mu_g = float(mu.get("grasp", sc.grasp.friction))
    mass = float(opt.true_mass if opt.true_mass is not None else sc.object.mass)
    com = np.asarray(opt.true_com if opt.true_com is not None else sc.object.com, dtype=float)
    grasp_plan = np.asarray(start.grasp, dtype=float)
    grasp_true = np.asarray(opt.true_grasp if opt.true_grasp is not None else start.grasp)
    R = rot(start.angle)
    p_obj = np.asarray(start.gripper_world) - R @ grasp_plan
    if opt.object_shift is not None:
        p_obj = p_obj + np.asarray(opt.object_shift)
    p_palm = p_obj + R @ grasp_true
    half_d = 0.5 * opt.depth
    izz = _polygon_inertia(verts, mass, com)
    i_xy = 0.5 * izz + mass * opt.depth ** 2 / 12.0

    if _is_axis_rectangle(verts):
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        c = 0.5 * (lo + hi)
        h = 0.5 * (hi - lo)
        obj_geom = (f'<geom name="object" type="box" pos="{_fmt(c[0], c[1], 0)}" '
                    f'size="{_fmt(h[0], h[1], half_d)}" contype="0" conaffinity="0" '
                    'rgba="0.8 0.6 0.3 1"/>')
        asset = ""
    else:
        mesh_pts = [(x, y, z) for x, y in verts for z in (-half_d, half_d)]
        asset = ('<asset><mesh name="object_mesh" vertex="'
                 + " ".join(_fmt(*p) for p in mesh_pts) + '"/></asset>')
        obj_geom = ('<geom name="object" type="mesh" mesh="object_mesh" contype="0" '
                    'conaffinity="0" rgba="0.8 0.6 0.3 1"/>')

    env_geoms, pairs = [], []
    solref = f'solref="{_fmt(*opt.solref)}" solimp="{_fmt(*opt.solimp)}"'
    for s in sc.surfaces:
        name = f"surface:{s.name}"
        env_geoms.append(f'<geom name={quoteattr(name)} type="plane" '
                         f'pos="{_fmt(s.point[0], s.point[1], 0)}" '
                         f'zaxis="{_fmt(s.normal[0], s.normal[1], 0)}" size="0 0 1" '
                         'contype="0" conaffinity="0" rgba="0.5 0.5 0.5 1"/>')
        f = float(mu.get(s.name, s.friction))
        pairs.append(f'<pair geom1="object" geom2={quoteattr(name)} condim="3" '
                     f'friction="{_fmt(f, f, 0, 0, 0)}" {solref}/>')
    sigma = 1.0 if sc.mode.rotation == "cw" else -1.0
    for c in sc.corners:
        name = f"corner:{c.name}"
        pc = np.asarray(c.point)
        n_obj, e_obj, _ = _nearest_face(verts, R.T @ (pc - p_obj))
        n, e = R @ n_obj, R @ e_obj
        h = opt.corner_size
        # The box edge along z sits at the corner; the box fills the quadrant spanned by -n
        # and -sigma e, leaving free the side the face sweeps into as the object turns.
        centre = pc - h * n - h * sigma * e
        yaw = math.atan2(e[1], e[0])
        env_geoms.append(f'<geom name={quoteattr(name)} type="box" '
                         f'pos="{_fmt(centre[0], centre[1], 0)}" euler="{_fmt(0, 0, yaw)}" '
                         f'size="{_fmt(h, h, 2 * opt.depth)}" contype="0" conaffinity="0" '
                         'rgba="0.5 0.5 0.5 1"/>')
        f = float(mu.get(c.name, c.friction))
        pairs.append(f'<pair geom1="object" geom2={quoteattr(name)} condim="3" '
                     f'friction="{_fmt(f, f, 0, 0, 0)}" {solref}/>')

    fingers, actuators = [], []
    torsion = sc.grasp.kappa * mu_g
    for i in range(sc.grasp.fingers):
        sign = 1.0 if i == 0 else -1.0
        z = sign * (half_d + opt.pad_radius)
        fingers.append(
            f'<body name="finger{i}" pos="{_fmt(0, 0, z)}" gravcomp="1">'
            f'<joint name="finger{i}_z" type="slide" axis="0 0 1" damping="5" '
            f'range="{_fmt(-opt.depth, opt.depth)}"/>'
            f'<inertial pos="0 0 0" mass="{_fmt(opt.finger_mass)}" diaginertia="1e-5 1e-5 1e-5"/>'
            f'<geom name="pad{i}" type="sphere" size="{_fmt(opt.pad_radius)}" contype="0" '
            'conaffinity="0" rgba="0.2 0.2 0.8 1"/></body>')
        actuators.append(f'<motor name="grip{i}" joint="finger{i}_z" gear="1"/>')
        pairs.append(f'<pair geom1="pad{i}" geom2="object" condim="4" '
                     f'friction="{_fmt(mu_g, mu_g, torsion, 0, 0)}" {solref}/>')
    kv = 2.0 * math.sqrt(opt.palm_kp * opt.palm_mass)
    for ax in ("x", "y"):
        actuators.append(f'<position name="palm_{ax}" joint="palm_{ax}" kp="{_fmt(opt.palm_kp)}"/>')
        actuators.append(f'<velocity name="palm_v{ax}" joint="palm_{ax}" kv="{_fmt(kv)}"/>')

    gravity = f"0 {-GRAVITY:g} 0" if opt.gravity else "0 0 0"
    quat = (math.cos(0.5 * start.angle), 0.0, 0.0, math.sin(0.5 * start.angle))
    return f"""<mujoco model={quoteattr('rrt-inhand:' + sc.name)}>
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_fmt(opt.timestep)}" gravity="{gravity}" integrator="implicitfast"
          solver="Newton" cone="elliptic" iterations="100" tolerance="1e-10"
          noslip_iterations="{int(opt.noslip_iterations)}" noslip_tolerance="1e-10"
          impratio="{_fmt(opt.impratio)}"/>
  {asset}
  <worldbody>
    {''.join(env_geoms)}
    <body name="object" pos="{_fmt(p_obj[0], p_obj[1], 0)}" quat="{_fmt(*quat)}">
      <joint name="object_x" type="slide" axis="1 0 0"/>
      <joint name="object_y" type="slide" axis="0 1 0"/>
      <joint name="object_rz" type="hinge" axis="0 0 1"/>
      <inertial pos="{_fmt(com[0], com[1], 0)}" mass="{_fmt(mass)}"
                diaginertia="{_fmt(i_xy, i_xy, izz)}"/>
      {obj_geom}
    </body>
    <body name="palm" pos="{_fmt(p_palm[0], p_palm[1], 0)}" gravcomp="1">
      <joint name="palm_x" type="slide" axis="1 0 0"/>
      <joint name="palm_y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="{_fmt(opt.palm_mass)}" diaginertia="1 1 1"/>
      {''.join(fingers)}
    </body>
  </worldbody>
  <contact>{''.join(pairs)}</contact>
  <actuator>{''.join(actuators)}</actuator>
</mujoco>
"""


class SimWorld:
    """A built MuJoCo model of a scenario plus the measurements the executor needs.

    Positions here are physical world positions (m); :class:`SimDriver` adds the robot-frame
    offset. ``p_palm0`` is the palm's initial world position.
    """

    def __init__(self, scenario: Mapping | Scenario, start: StartPose,
                 options: SimOptions | None = None) -> None:
        mj = _mujoco()
        self.options = options or SimOptions()
        self.spec = as_scenario(scenario)
        self.start = start
        self.mjcf = build_mjcf(self.spec, start, self.options)
        try:
            self.model = mj.MjModel.from_xml_string(self.mjcf)
        except ValueError as exc:
            raise RobotError(f"MuJoCo rejected the generated model: {exc}") from exc
        self.data = mj.MjData(self.model)
        self._mj = mj
        m = self.model
        self._obj_body = m.body("object").id
        self._palm_body = m.body("palm").id
        self._obj_geom = m.geom("object").id
        self._env_geoms = {m.geom(f"surface:{s.name}").id: s.name for s in self.spec.surfaces}
        self._env_geoms.update({m.geom(f"corner:{c.name}").id: c.name for c in self.spec.corners})
        self._pad_geoms = {m.geom(f"pad{i}").id for i in range(self.spec.grasp.fingers)}
        self._qadr = {j: m.joint(j).qposadr[0] for j in ("object_x", "object_y", "object_rz",
                                                         "palm_x", "palm_y")}
        self._dadr = {j: m.joint(j).dofadr[0] for j in ("palm_x", "palm_y")}
        self._act = {a: m.actuator(a).id for a in ("palm_x", "palm_y", "palm_vx", "palm_vy")}
        self._grip = [m.actuator(f"grip{i}").id for i in range(self.spec.grasp.fingers)]
        self.p_palm0 = np.array(m.body("palm").pos[:2], dtype=float)
        self._target = self.p_palm0.copy()
        self._target_v = np.zeros(2)
        self._wrench = None
        mj.mj_forward(self.model, self.data)
        self.set_grip(True)
        self.wall_time = 0.0  # s spent in mj_step

    # -- control -------------------------------------------------------------------------------
    def set_grip(self, on: bool) -> None:
        """Press each finger with ``N_g`` (on) or release (off)."""
        for i, a in enumerate(self._grip):
            self.data.ctrl[a] = (-1.0 if i == 0 else 1.0) * self.spec.grasp.force * float(on)

    @property
    def target(self) -> np.ndarray:
        """The palm servo's position target (world, m)."""
        return self._target.copy()

    def set_target(self, p_world: np.ndarray, v_world: np.ndarray | None = None) -> None:
        """Palm servo target: world position (m) and fed-forward velocity (m/s)."""
        self._target = np.asarray(p_world, dtype=float)
        self._target_v = np.zeros(2) if v_world is None else np.asarray(v_world, dtype=float)
        d = self.data
        d.ctrl[self._act["palm_x"]] = self._target[0] - self.p_palm0[0]
        d.ctrl[self._act["palm_y"]] = self._target[1] - self.p_palm0[1]
        d.ctrl[self._act["palm_vx"]] = self._target_v[0]
        d.ctrl[self._act["palm_vy"]] = self._target_v[1]

    def set_object_wrench(self, w_grasp: np.ndarray | None) -> None:
        """Apply a constant planar wrench ``[fx, fy, mz]`` (N, N, N m; moment about the grasp
        centre) to the object at the pad contact point, or remove it (None)."""
        self._wrench = None if w_grasp is None else np.asarray(w_grasp, dtype=float)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` time steps; raises :class:`RobotError` if the simulation diverges."""
        mj, m, d = self._mj, self.model, self.data
        t0 = time.perf_counter()
        for _ in range(n):
            if self._wrench is not None:
                d.qfrc_applied[:] = 0.0
                point = np.array([*self.palm_position(), 0.0])
                mj.mj_applyFT(m, d, np.array([self._wrench[0], self._wrench[1], 0.0]),
                              np.array([0.0, 0.0, self._wrench[2]]), point, self._obj_body,
                              d.qfrc_applied)
            mj.mj_step(m, d)
        self.wall_time += time.perf_counter() - t0
        if not np.all(np.isfinite(d.qpos)):
            raise RobotError("the simulation diverged (non-finite state)")

    def advance(self, duration: float) -> None:
        """Advance by ``duration`` s (rounded to whole time steps) at the current target."""
        self.step(max(0, int(round(duration / self.model.opt.timestep))))

    def track(self, p0, v0, p1, v1, duration: float) -> None:
        """Move the servo target linearly from ``(p0, v0)`` to ``(p1, v1)`` over ``duration``
        s (the interval between two setpoints), stepping the simulation."""
        h = self.model.opt.timestep
        n = max(0, int(round(duration / h)))
        p0, v0, p1, v1 = (np.asarray(a, dtype=float) for a in (p0, v0, p1, v1))
        for i in range(1, n + 1):
            s = i / n
            self.set_target(p0 + s * (p1 - p0), v0 + s * (v1 - v0))
            self.step(1)
        if n == 0:
            self.set_target(p1, v1)

    # -- measurements --------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def palm_position(self) -> np.ndarray:
        """Physical palm (grasp centre) world position (m)."""
        return np.array(self.data.xpos[self._palm_body][:2], dtype=float)

    def palm_velocity(self) -> np.ndarray:
        return np.array([self.data.qvel[self._dadr["palm_x"]],
                         self.data.qvel[self._dadr["palm_y"]]], dtype=float)

    def object_pose(self) -> tuple[float, np.ndarray]:
        """Object angle (rad, continuous from the start angle) and frame origin (m)."""
        angle = self.start.angle + float(self.data.qpos[self._qadr["object_rz"]])
        return angle, np.array(self.data.xpos[self._obj_body][:2], dtype=float)

    def grasp(self) -> np.ndarray:
        """The actual in-hand pose: the grasp centre in the object frame (m)."""
        angle, p = self.object_pose()
        return rot(angle).T @ (self.palm_position() - p)

    def observation(self) -> ObjectObservation:
        angle, p = self.object_pose()
        g = rot(angle).T @ (self.palm_position() - p)
        return ObjectObservation(angle=angle, p_world_obj=(float(p[0]), float(p[1])),
                                 grasp=(float(g[0]), float(g[1])))

    def contact_forces(self) -> dict[str, np.ndarray]:
        """Per environment feature: total contact force on the object in world x-y (N)."""
        mj, m, d = self._mj, self.model, self.data
        out: dict[str, np.ndarray] = {}
        f6 = np.zeros(6)
        for i, other, obj_is_geom2 in object_contacts(d, self._obj_geom):
            if other not in self._env_geoms:
                continue
            mj.mj_contactForce(m, d, i, f6)
            frame = np.asarray(d.contact[i].frame).reshape(3, 3)
            # mj_contactForce gives the force geom1 exerts on geom2 along the frame axes, the
            # normal pointing from geom1 to geom2
            f_world = frame.T @ f6[:3]
            f_on_obj = f_world if obj_is_geom2 else -f_world
            name = self._env_geoms[other]
            out[name] = out.get(name, np.zeros(2)) + f_on_obj[:2]
        return out

    def env_normal_force(self) -> float:
        """Total normal force of the environment contacts on the object (N)."""
        mj, m, d = self._mj, self.model, self.data
        total = 0.0
        f6 = np.zeros(6)
        for i, other, _ in object_contacts(d, self._obj_geom):
            if other in self._env_geoms:
                mj.mj_contactForce(m, d, i, f6)
                total += float(f6[0])
        return total

    def pad_normal_forces(self) -> list[float]:
        mj, m, d = self._mj, self.model, self.data
        out = []
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            if int(c.geom1) in self._pad_geoms or int(c.geom2) in self._pad_geoms:
                mj.mj_contactForce(m, d, i, f6)
                out.append(float(f6[0]))
        return out


def object_contacts(data, obj_geom: int):
    """``(contact index, the other geom id, whether the object is geom2)`` for every active
    contact of the geom ``obj_geom`` (MuJoCo ``data``)."""
    for i in range(data.ncon):
        c = data.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 == obj_geom:
            yield i, g2, False
        elif g2 == obj_geom:
            yield i, g1, True


class SimDriver:
    """The MuJoCo robot as a :class:`~rrt_inhand.execution.driver.Driver` (not real time).

    ``connect`` builds the world from the scenario at the start pose, lets it settle under the
    grip for ``settle_time``, then pre-loads: the palm presses the object into the
    environment along the mean of, per touching contact, the push whose reaction passes
    through the grasp centre (no moment), clamped into 0.8 of that contact's friction cone
    (see :class:`SimOptions` for when it stops; :class:`RobotError` if no contact carries
    load). ``preload_reached`` (N), ``preload_travel`` (m) and ``preload_stop`` say how it
    went. Each ``send``
    simulates the interval since the previous setpoint with the servo target interpolated
    between them. ``realtime_factor`` = simulated time / wall time spent stepping.
    """

    realtime = False

    def __init__(self, options: SimOptions | None = None, limits: Limits | None = None) -> None:
        self.options = options or SimOptions()
        self._limits = limits or Limits(workspace=(-10.0, 10.0, -10.0, 10.0), max_speed=1.0,
                                        max_accel=20.0)
        self.world: SimWorld | None = None
        self.offset = np.zeros(2)  # physical palm - robot-frame position, m
        self._last: Setpoint | None = None
        self._state: RobotState | None = None
        self._t0 = 0.0
        self.preload_travel = 0.0
        self.preload_reached = 0.0
        self.preload_stop = "none"
        self.preload_direction = np.zeros(2)

    @property
    def limits(self) -> Limits:
        return self._limits

    @property
    def realtime_factor(self) -> float:
        w = self.world
        if w is None or w.wall_time <= 0:
            return math.nan
        return w.time / w.wall_time

    def connect(self, scenario: Mapping, start: StartPose) -> RobotState:
        """Build, settle and pre-load the world at ``start``; the state there (seq -1)."""
        opt = self.options
        w = SimWorld(scenario, start, opt)
        self.world = w
        w.advance(opt.settle_time)
        self._preload(w)
        w.advance(0.5 * opt.settle_time)
        self.offset = w.target - np.asarray(start.gripper_world)
        self._t0 = w.time
        self._last = None
        self._state = self.state(seq=-1, t=0.0)
        return self._state

    def _contacts(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """(point, unit normal into the object, friction) of every environment feature the
        object touches (within 0.1 mm) at the current pose."""
        w = self.world
        angle, p = w.object_pose()
        R = rot(angle)
        mu = dict(self.options.true_friction)
        out = []
        for s in w.spec.surfaces:
            n, q = np.asarray(s.normal), np.asarray(s.point)
            for v in w.spec.object.vertices_array:
                x = p + R @ v
                if abs(float(n @ (x - q))) < 1e-4:
                    out.append((x, n, float(mu.get(s.name, s.friction))))
        for c in w.spec.corners:
            pc = np.asarray(c.point)
            local = R.T @ (pc - p)
            n_obj, _, dist = _nearest_face(w.spec.object.vertices_array, local)
            if dist < 1e-4:
                out.append((pc, R @ n_obj, float(mu.get(c.name, c.friction))))
        return out

    def _preload(self, w: SimWorld) -> None:
        """Press the gripper into the environment (see :class:`SimDriver`)."""
        opt = self.options
        target = (opt.preload_force if opt.preload_force is not None
                  else 0.85 * w.spec.grasp.limit_force)
        contacts = self._contacts()
        self.preload_reached = w.env_normal_force()
        self.preload_stop = "none"
        if target <= 0 or not contacts:
            return
        g_w = w.palm_position()
        pushes = []
        for x, n, mu in contacts:
            t = np.array([n[1], -n[0]])
            r = g_w - x
            f = r / np.linalg.norm(r)  # reaction through the grasp centre: no moment
            fn, ft = float(f @ n), float(f @ t)
            if fn <= 1e-9:
                fn, ft = 1.0, 0.0
            ft = float(np.clip(ft, -0.8 * mu * fn, 0.8 * mu * fn))  # inside the friction cone
            f = fn * n + ft * t
            pushes.append(-f / np.linalg.norm(f))
        direction = np.mean(pushes, axis=0)
        direction /= np.linalg.norm(direction)
        self.preload_direction = direction
        h = w.model.opt.timestep
        dstep = opt.preload_speed * h
        p0 = w.target
        g0, a0 = w.grasp(), w.object_pose()[0]
        travel = 0.0
        while True:
            f = w.env_normal_force()
            if f >= target:
                self.preload_stop = "force"
                break
            if (float(np.linalg.norm(w.grasp() - g0)) > opt.preload_slip
                    or abs(w.object_pose()[0] - a0) > opt.preload_slip / 0.1):
                self.preload_stop = "in-hand slip"  # the grasp load is on its limit surface
                break
            if travel >= opt.preload_travel:
                if f <= 1e-3:
                    raise RobotError(f"pre-load failed: no environment contact after pressing "
                                     f"{travel * 1e3:.3g} mm")
                self.preload_stop = "travel"
                break
            travel += dstep
            w.set_target(p0 + travel * direction)
            w.step(1)
        self.preload_travel = travel
        self.preload_reached = w.env_normal_force()

    def _require_world(self) -> SimWorld:
        if self.world is None:
            raise RobotError("the simulated robot is not connected")
        return self.world

    def _require(self) -> SimWorld:
        if self.world is None or self._state is None:
            raise RobotError("the simulated robot is not connected")
        return self.world

    def state(self, seq: int, t: float, stopped: bool = False) -> RobotState:
        """The simulated robot's state now, labelled with setpoint ``seq`` at time ``t``."""
        w = self._require_world()
        p = w.palm_position() - self.offset
        v = w.palm_velocity()
        return RobotState(seq=seq, t=t, p_world_gripper=(float(p[0]), float(p[1])),
                          v_world_gripper=(float(v[0]), float(v[1])), stopped=stopped,
                          obj=w.observation(), env_normal_force=w.env_normal_force())

    def send(self, setpoint: Setpoint) -> RobotState:
        w = self._require()
        if self._state.stopped:
            raise RobotError("the simulated robot is stopped; connect again to run")
        p1 = np.asarray(setpoint.p_world_gripper) + self.offset
        v1 = np.asarray(setpoint.v_world_gripper)
        if self._last is None:
            if setpoint.seq != 0:
                raise RobotError(f"first setpoint has seq {setpoint.seq}, expected 0")
            w.set_target(p1, v1)
        else:
            if setpoint.seq != self._last.seq + 1 or not setpoint.t > self._last.t:
                raise RobotError(f"setpoint {setpoint.seq} at {setpoint.t} s out of order after "
                                 f"{self._last.seq} at {self._last.t} s")
            p0 = np.asarray(self._last.p_world_gripper) + self.offset
            w.track(p0, self._last.v_world_gripper, p1, v1, setpoint.t - self._last.t)
        self._last = setpoint
        self._state = self.state(setpoint.seq, setpoint.t)
        return self._state

    def read_state(self) -> RobotState:
        self._require()
        return self._state

    def stop(self) -> RobotState:
        w = self._require()
        w.set_target(w.target, np.zeros(2))
        self._state = self.state(self._state.seq, self._state.t, stopped=True)
        return self._state

    def close(self) -> None:
        """Forget the run (``world`` stays for inspection); ``connect`` starts a new one."""
        self._state = None
