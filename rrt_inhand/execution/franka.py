"""Franka FR3 through franky: ``--robot franka://HOST``.

The plan's 2-D gripper path is mapped into the robot base frame by the task frame (below),
checked against :class:`FrankaLimits` (base-frame workspace box, TCP speed and acceleration,
hand force) before anything moves, and sent as ONE :class:`franky.CartesianWaypointMotion`: a
waypoint per plan waypoint, each with its velocity (the robot streams through them without
stopping) and a minimum time equal to the trajectory's time between them, under a relative
dynamics factor that caps Ruckig's blends near the checked speed and acceleration. The hand
keeps the task frame's orientation all along (the planner's gripper only translates).

Sequence (driven by :func:`rrt_inhand.execution.execute`): ``prepare(trajectory)`` maps and
checks the whole trajectory (no robot needed; also the ``--dry-run``); ``connect`` opens the
robot (``RealtimeConfig.Ignore`` unless ``realtime_kernel=True``) and the hand, checks that the
hand is at the plan's start (position within ``start_tolerance``, orientation within 3 deg),
grasps at the scenario's grip force (width = the task frame's ``depth``), waits until a
simulator has released the object into the hand, pre-loads the environment contacts like the
``sim`` robot (a few 0.1 mm moves along the push through the grasp centre until the load
reaches 0.85 of the grasp's force limit), and builds the motion shifted by that pre-load; the
first ``send`` starts the motion asynchronously, later ones poll it and return the measured TCP
(mapped back to the plan's world, pre-load removed) and the observed object; ``stop`` waits for
the motion's end on the robot's clock: it faults when the TCP has not advanced along the path for
2 s of robot time, or after 3x the planned duration + 2 s (a client that misses control cycles
stretches the motion: franky extrapolates and re-times the current waypoint). Any franky
exception (reflex, control or network error, raised as ``franky.*Exception`` or, for a lost
link, ``RuntimeError``), a robot state clock that stops for ``watchdog`` s (libfranka itself
notices a dead link only after about 2 s), or a collision the simulator's observer reports
stops the robot and ends in :class:`RobotError` with the message (the CLI's exit 4).

The object is observed only through an observer: franka-sim's UDP side channel (``observer=
"HOST:PORT"``; ``"auto"`` probes ``HOST:1339`` on loopback hosts only; requests are numbered and
late answers dropped). On a real robot without one, the report has the robot's measurements
only. URL options: ``franka://HOST?realtime=enforce&observer=none&watchdog=0.25`` (the
watchdog defaults to 0.25 s on a robot, 1 s with franka-sim's observer, whose refused channel
reports a dead simulator at once).

franky is imported lazily: the package imports without the ``[franka]`` extra.

Task frame
----------
The plan lives in a vertical plane: world x right, y up (gravity -y), the object extruded along
world z, the fingers closing along z. The task frame places that plane in the robot base frame
(x forward, y left, z up; m):

    origin = [x, y, z]   # base-frame position of the scenario's world origin (on the mid-plane)
    x_axis = [x, y, z]   # base-frame direction of world +x (horizontal, unit after normalising)
    approach = [ax, ay]  # world (2-D) direction the hand points (its z axis), unit after norm.
    finger_axis = 1      # hand y axis = finger_axis * world z (+1 or -1: roll of the hand by pi)
    depth = 0.03         # object thickness between the pads (m), for the simulator and grasp width
    ready_joints = [...]  # optional: 7 joint angles (rad), a seed for franka-sim's initial IK

World +y is base +z (the plan assumes gravity along -y); world z = x_axis x y. The hand's
orientation is constant (the planner's gripper only translates): z_hand = approach (in base),
y_hand = finger_axis * world z, x_hand = y_hand x z_hand.

Defaults (:data:`DEFAULT_TASK_FRAME`): the world origin 0.6 m in front of the base at table
height 0.2 m, world +x pointing to the robot's left (base +y), the plane's normal radial (base
+x), the hand horizontal and pointing to the right (approach ``[-1, 0]``: sideways onto the
upright peg). Every joint then stays about 1 rad from its limit over S1 (FR3 limits, pinocchio
IK), and the start of every built-in scenario is reachable; pointing the hand forward (radially)
puts joint 6 within 0.02-0.2 rad of its limit, and pointing it down puts the palm into a tall
peg. ``franka-sim --check`` tells whether a frame fits a plan (``docs/franka.md``: with these
defaults S1 fits; m1/s2 meet their wall, m2/s3 need longer fingers).
"""

from __future__ import annotations

import json
import math
import socket
import time
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rrt_inhand.errors import RobotError, UsageError
from rrt_inhand.execution.driver import Limits, ObjectObservation, RobotState, Setpoint, StartPose
from rrt_inhand.execution.inputs import as_scenario, rot
from rrt_inhand.execution.trajectory import Trajectory

__all__ = [
    "DEFAULT_TASK_FRAME",
    "FrankaDriver",
    "FrankaLimits",
    "MappedMotion",
    "TaskFrame",
    "TaskFrameError",
    "check_motion",
    "load_task_frame",
    "map_trajectory",
    "OBS_PORT",
    "parse_franka_url",
]

_KEYS = ("origin", "x_axis", "approach", "finger_axis", "depth", "ready_joints")


class TaskFrameError(UsageError):
    """A task-frame file or table is invalid (the message names the key; exit 2)."""


def _vec(d: Mapping, key: str, n: int, default) -> np.ndarray:
    v = d.get(key, default)
    try:
        a = np.asarray([float(c) for c in v], dtype=float)
    except (TypeError, ValueError):
        raise TaskFrameError(f"task frame: {key} must be a list of {n} numbers, got {v!r}") from None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise TaskFrameError(f"task frame: {key} must be a list of {n} finite numbers, got {v!r}")
    return a


@dataclass(frozen=True, eq=False)
class TaskFrame:
    """The validated task frame. Arrays are base-frame (3,) unless said otherwise."""

    origin: np.ndarray
    x_axis: np.ndarray
    approach: np.ndarray  # (2,) world
    finger_axis: int
    depth: float
    ready_joints: np.ndarray | None = None  # (7,) rad, a joint pose to start from (optional)

    @classmethod
    def from_dict(cls, d: Mapping | None) -> TaskFrame:
        d = dict(d or {})
        if "task_frame" in d and isinstance(d["task_frame"], Mapping):
            d = dict(d["task_frame"])
        unknown = sorted(set(d) - set(_KEYS))
        if unknown:
            raise TaskFrameError(f"task frame: unknown key(s) {unknown}; expected {list(_KEYS)}")
        dv = DEFAULT_TASK_FRAME_DICT
        origin = _vec(d, "origin", 3, dv["origin"])
        x = _vec(d, "x_axis", 3, dv["x_axis"])
        if abs(x[2]) > 1e-6 * max(1.0, float(np.linalg.norm(x))):
            raise TaskFrameError(f"task frame: x_axis must be horizontal (z = 0: the plan's y is "
                                 f"up, against gravity), got {x.tolist()}")
        if np.linalg.norm(x) < 1e-9:
            raise TaskFrameError("task frame: x_axis must be non-zero")
        a = _vec(d, "approach", 2, dv["approach"])
        if np.linalg.norm(a) < 1e-9:
            raise TaskFrameError("task frame: approach must be non-zero")
        fa = d.get("finger_axis", dv["finger_axis"])
        if isinstance(fa, bool) or fa not in (1, -1):
            raise TaskFrameError(f"task frame: finger_axis must be 1 or -1, got {fa!r}")
        depth = d.get("depth", dv["depth"])
        if isinstance(depth, bool) or not isinstance(depth, int | float) or not (
                0.002 <= depth <= 0.07):
            raise TaskFrameError(f"task frame: depth must be a number in [0.002, 0.07] m (the "
                                 f"hand opens 0.08 m), got {depth!r}")
        rj = None
        if d.get("ready_joints") is not None:
            rj = _vec(d, "ready_joints", 7, None)
        r = float(np.linalg.norm(origin[:2]))
        if not (0.2 <= r <= 0.85) or not (-0.3 <= origin[2] <= 1.0):
            raise TaskFrameError(f"task frame: origin {origin.tolist()} m is outside the FR3's "
                                 "reach (0.2-0.85 m from the base axis, z in [-0.3, 1.0] m)")
        return cls(origin=origin, x_axis=x / np.linalg.norm(x), approach=a / np.linalg.norm(a),
                   finger_axis=int(fa), depth=float(depth), ready_joints=rj)

    # -- axes ------------------------------------------------------------------------------------
    @property
    def y_axis(self) -> np.ndarray:
        return np.array([0.0, 0.0, 1.0])

    @property
    def z_axis(self) -> np.ndarray:
        return np.cross(self.x_axis, self.y_axis)

    @property
    def R_base_world(self) -> np.ndarray:
        """(3, 3): columns = world x, y, z in the base frame."""
        return np.column_stack([self.x_axis, self.y_axis, self.z_axis])

    @property
    def R_base_hand(self) -> np.ndarray:
        """(3, 3) hand (end-effector) orientation in the base frame, constant over the plan."""
        zh = self.vec_to_base(self.approach)
        yh = self.finger_axis * self.z_axis
        xh = np.cross(yh, zh)
        return np.column_stack([xh, yh, zh])

    @property
    def quat_base_hand(self) -> np.ndarray:
        """[x, y, z, w] of :attr:`R_base_hand`."""
        return _quat_xyzw(self.R_base_hand)

    # -- maps ------------------------------------------------------------------------------------
    def to_base(self, p_world) -> np.ndarray:
        """World points (..., 2) -> base (..., 3) on the mid-plane (world z = 0), m."""
        p = np.asarray(p_world, dtype=float)
        return self.origin + p[..., :1] * self.x_axis + p[..., 1:2] * self.y_axis

    def vec_to_base(self, v_world) -> np.ndarray:
        v = np.asarray(v_world, dtype=float)
        return v[..., :1] * self.x_axis + v[..., 1:2] * self.y_axis

    def to_world(self, p_base) -> np.ndarray:
        """Base points (..., 3) -> world (..., 2) (projected onto the plane), m."""
        d = np.asarray(p_base, dtype=float) - self.origin
        return np.stack([d @ self.x_axis, d @ self.y_axis], axis=-1)

    def off_plane(self, p_base) -> np.ndarray:
        return (np.asarray(p_base, dtype=float) - self.origin) @ self.z_axis

    def to_dict(self) -> dict:
        d = {"origin": self.origin.tolist(), "x_axis": self.x_axis.tolist(),
             "approach": self.approach.tolist(), "finger_axis": self.finger_axis,
             "depth": self.depth}
        if self.ready_joints is not None:
            d["ready_joints"] = self.ready_joints.tolist()
        return d


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


DEFAULT_TASK_FRAME_DICT: dict = {
    "origin": [0.6, 0.0, 0.2],
    "x_axis": [0.0, 1.0, 0.0],
    "approach": [-1.0, 0.0],
    "finger_axis": 1,
    "depth": 0.03,
}


def load_task_frame(path: str | Path | None) -> TaskFrame:
    """The task frame from a TOML file (top-level keys or a ``[task_frame]`` table); None:
    the defaults. :class:`TaskFrameError` for an unreadable or invalid file."""
    if path is None:
        return TaskFrame.from_dict({})
    p = Path(path)
    try:
        d = tomllib.loads(p.read_text())
    except OSError as exc:
        raise TaskFrameError(f"task frame {p}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise TaskFrameError(f"task frame {p}: not valid TOML: {exc}") from None
    try:
        return TaskFrame.from_dict(d)
    except TaskFrameError as exc:
        raise TaskFrameError(f"{p}: {exc}") from None


DEFAULT_TASK_FRAME = TaskFrame.from_dict({})

HAND_MAX_FORCE = 70.0  # N, Franka Hand continuous grasp force
HAND_MAX_WIDTH = 0.08  # m
OBS_PORT = 1339  # franka-sim's object-state side channel (UDP), next to 1337/1338
_ZOMBIES: list = []
# The end of a motion (FrankaDriver._join_motion): robot-time limits.
STALL_TIME = 2.0  # s without PROGRESS_STEP of advance along the path: stuck
PROGRESS_STEP = 5e-5  # m
OVERRUN_FACTOR = 3.0  # x the planned duration (+ STALL_TIME): a motion that never ends


def _franky():
    try:
        import franky
    except ImportError as exc:  # pragma: no cover - only without the extra
        raise RobotError("franky is not installed (pip install 'rrt-inhand[franka]')") from exc
    return franky


@dataclass(frozen=True)
class FrankaLimits:
    """Checked before any motion. ``workspace`` = base-frame box (x0, x1, y0, y1, z0, z1) m;
    ``max_speed`` m/s and ``max_accel`` m/s^2 of the TCP (well under the FR3's 3 m/s,
    9 m/s^2: in-hand pivoting is slow)."""

    workspace: tuple[float, float, float, float, float, float] = (0.25, 0.8, -0.45, 0.45,
                                                                  0.05, 0.8)
    max_speed: float = 0.05
    max_accel: float = 0.5
    start_tolerance: float = 2e-3  # m, hand vs the plan's start before grasping

    def to_dict(self) -> dict:
        return {"workspace": list(self.workspace), "max_speed": self.max_speed,
                "max_accel": self.max_accel, "start_tolerance": self.start_tolerance}


@dataclass(frozen=True, eq=False)
class MappedMotion:
    """The trajectory in the base frame: samples ``t`` (N,), ``p`` (N, 3), ``v`` (N, 3) and the
    waypoints ``wp_t`` (M,), ``wp_p`` (M, 3), ``wp_v`` (M, 3); ``quat`` [x, y, z, w]."""

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    wp_t: np.ndarray
    wp_p: np.ndarray
    wp_v: np.ndarray
    quat: np.ndarray
    max_speed: float
    max_accel: float

    def to_dict(self) -> dict:
        return {"frame": "base", "orientation_xyzw": self.quat.tolist(),
                "max_speed": self.max_speed, "max_accel": self.max_accel,
                "waypoints": [{"t": float(t), "p": p.tolist(), "v": v.tolist()}
                              for t, p, v in zip(self.wp_t, self.wp_p, self.wp_v, strict=True)],
                "samples": [{"t": float(t), "p": p.tolist(), "v": v.tolist()}
                            for t, p, v in zip(self.t, self.p, self.v, strict=True)]}


def map_trajectory(traj: Trajectory, tf: TaskFrame, offset=None) -> MappedMotion:
    """The plan's trajectory mapped into the base frame (no robot needed); ``offset`` (3,) m
    shifts it (the pre-load)."""
    off = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
    p = tf.to_base(traj.p_world_gripper) + off
    v = tf.vec_to_base(traj.v_world_gripper)
    wt = np.asarray(traj.waypoint_times, dtype=float)
    wp = tf.to_base(traj.waypoints) + off
    vx = np.interp(wt, traj.t, traj.v_world_gripper[:, 0])
    vy = np.interp(wt, traj.t, traj.v_world_gripper[:, 1])
    wv = tf.vec_to_base(np.column_stack([vx, vy]))
    wv[0] = 0.0
    wv[-1] = 0.0
    sp = float(np.max(np.linalg.norm(v, axis=1))) if len(v) else 0.0
    acc = 0.0
    if len(v) > 1:
        acc = float(np.max(np.linalg.norm(np.diff(v, axis=0), axis=1) / np.diff(traj.t)))
    return MappedMotion(t=np.asarray(traj.t, float), p=p, v=v, wp_t=wt, wp_p=wp, wp_v=wv,
                        quat=tf.quat_base_hand, max_speed=sp, max_accel=acc)


def check_motion(m: MappedMotion, lim: FrankaLimits, margin: float = 0.0) -> None:
    """:class:`RobotError` naming the first violated limit (before any motion); the
    workspace box is shrunk by ``margin`` (m) on every side."""
    x0, x1, y0, y1, z0, z1 = lim.workspace
    lo, hi = np.array([x0, y0, z0]) + margin, np.array([x1, y1, z1]) - margin
    out = np.any((m.p < lo) | (m.p > hi), axis=1)
    if np.any(out):
        k = int(np.argmax(out))
        raise RobotError(f"refused before motion: sample {k} at {np.round(m.p[k], 4).tolist()} m "
                         f"(base frame) leaves the workspace box {list(lim.workspace)}")
    if m.max_speed > lim.max_speed * (1 + 1e-9):
        raise RobotError(f"refused before motion: speed {m.max_speed:.4g} m/s exceeds the limit "
                         f"{lim.max_speed} m/s")
    if m.max_accel > lim.max_accel * (1 + 1e-6):
        raise RobotError(f"refused before motion: acceleration {m.max_accel:.4g} m/s^2 exceeds "
                         f"the limit {lim.max_accel} m/s^2")


def preload_direction(sc, start: StartPose) -> np.ndarray | None:
    """World (2-D) unit push for the pre-load at ``start`` (None: no contact touches)."""
    from rrt_inhand.execution.sim import _nearest_face

    R = rot(start.angle)
    g = np.asarray(start.gripper_world)
    p = g - R @ np.asarray(start.grasp)
    contacts = []
    for s in sc.surfaces:
        n, q = np.asarray(s.normal), np.asarray(s.point)
        for v in sc.object.vertices_array:
            x = p + R @ v
            if abs(float(n @ (x - q))) < 1e-4:
                contacts.append((x, n, s.friction))
    for c in sc.corners:
        pc = np.asarray(c.point)
        n_obj, _, dist = _nearest_face(sc.object.vertices_array, R.T @ (pc - p))
        if dist < 1e-4:
            contacts.append((pc, R @ n_obj, c.friction))
    if not contacts:
        return None
    pushes = []
    for x, n, mu in contacts:
        t = np.array([n[1], -n[0]])
        r = g - x
        fdir = r / np.linalg.norm(r)
        fn, ft = float(fdir @ n), float(fdir @ t)
        if fn <= 1e-9:
            fn, ft = 1.0, 0.0
        ft = float(np.clip(ft, -0.8 * mu * fn, 0.8 * mu * fn))
        fv = fn * n + ft * t
        pushes.append(-fv / np.linalg.norm(fv))
    d = np.mean(pushes, axis=0)
    return d / np.linalg.norm(d)


def _positive(text: str) -> bool:
    try:
        v = float(text)
    except ValueError:
        return False
    return math.isfinite(v) and 0.0 < v <= 10.0


def parse_franka_url(spec: str) -> tuple[str, dict]:
    """``franka://HOST[?realtime=enforce|ignore][&observer=auto|none|HOST:PORT]
    [&watchdog=SECONDS]`` -> (HOST, driver options). :class:`ValueError` for anything else."""
    from urllib.parse import parse_qsl

    if not spec.startswith("franka://"):
        raise ValueError(f"expected franka://HOST, got {spec!r}")
    rest = spec[len("franka://"):]
    host, _, query = rest.partition("?")
    host = host.rstrip("/")
    if not host or "/" in host or " " in host or ":" in host:
        raise ValueError(f"expected franka://HOST (an FCI address, no port), got {spec!r}")
    options: dict = {}
    for key, value in parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query)):
        if key == "realtime" and value in ("enforce", "ignore"):
            options["realtime_kernel"] = value == "enforce"
        elif key == "observer" and value:
            options["observer"] = value
        elif key == "watchdog" and _positive(value):
            options["watchdog"] = float(value)
        else:
            raise ValueError(f"franka URL option {key}={value!r}: expected realtime=enforce|"
                             "ignore, observer=auto|none|HOST:PORT or watchdog=SECONDS")
    return host, options


class _Observer:
    """franka-sim's object-state side channel (UDP request/response)."""

    def __init__(self, spec: str, timeout: float = 0.05) -> None:
        host, _, port = spec.rpartition(":")
        try:
            self.addr = (host, int(port))
        except ValueError:
            raise RobotError(f"observer must be HOST:PORT, got {spec!r}") from None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(self.addr)  # connected: a closed port is reported (refused)
        self.timeout = timeout
        self.n = 0

    def read(self) -> dict | None:
        """The object now, or None after ``timeout``. Each request carries a number the
        server echoes (``"req"``): late answers to earlier requests are dropped, never taken
        for the current state."""
        self.n += 1
        tag = str(self.n)
        end = time.monotonic() + self.timeout
        try:
            self.sock.send(tag.encode())
            while True:
                rest = end - time.monotonic()
                if rest <= 0:
                    return None
                self.sock.settimeout(rest)
                d = json.loads(self.sock.recv(65536))
                if d.get("req") == tag:
                    return d
        except ConnectionRefusedError:
            # The port is closed (ICMP on the connected socket): the simulator has gone.
            raise RobotError(f"franka motion: franka-sim's object channel {self.addr[0]}:"
                             f"{self.addr[1]} refused: "
                             "the simulator has gone") from None
        except (OSError, ValueError):
            return None

    def close(self) -> None:
        self.sock.close()


class FrankaDriver:
    """See the module docstring. ``host`` is the FCI address; ``observer`` "HOST:PORT",
    "auto" (franka-sim on a loopback host, if it answers) or None/"none"."""

    realtime = True

    def __init__(self, host: str, task_frame: TaskFrame | None = None, *,
                 limits: FrankaLimits | None = None, observer: str | None = "auto",
                 realtime_kernel: bool = False, grasp_speed: float = 0.02,
                 release_timeout: float = 3.0, preload_force: float | None = None,
                 preload_travel: float = 3e-3, preload_step: float = 1e-4,
                 watchdog: float | None = None) -> None:
        self.watchdog_option = watchdog
        self.watchdog = 0.25 if watchdog is None else float(watchdog)
        self._faulted = False
        self._robot_time = -1
        self._robot_time_wall = 0.0
        self._robot_t0 = 0.0
        self.preload_force = preload_force
        self.preload_travel = preload_travel
        self.preload_step = preload_step
        self.preload_reached = 0.0
        self.preload_travel_done = 0.0
        self.offset = np.zeros(3)
        self.host = host
        self.tf = task_frame or DEFAULT_TASK_FRAME
        self.flimits = limits or FrankaLimits()
        self.observer_spec = observer
        self.realtime_kernel = realtime_kernel
        self.grasp_speed = grasp_speed
        self.release_timeout = release_timeout
        self.robot = None
        self.gripper = None
        self._obs: _Observer | None = None
        self._last_obs: dict | None = None
        self._motion = None
        self._traj: Trajectory | None = None
        self._mapped: MappedMotion | None = None
        self._started = False
        self._t_start = 0.0
        self._state: RobotState | None = None
        self._last_seq = -1
        self._last_t = 0.0
        self.motion_wall_time: float | None = None
        self.motion_robot_time: float | None = None

    @property
    def realtime_factor(self) -> float:
        """Robot time / wall time over the motion (1 on hardware; a simulator's speed)."""
        if not self.motion_wall_time or self.motion_robot_time is None:
            return math.nan
        return self.motion_robot_time / self.motion_wall_time

    @property
    def limits(self) -> Limits:
        # The 2-D workspace here is loose; the base-frame box is checked in prepare().
        return Limits(workspace=(-1.0, 1.0, -1.0, 1.0), max_speed=self.flimits.max_speed,
                      max_accel=self.flimits.max_accel, max_start_offset=1e-3)

    def _wrap(self, exc: Exception, what: str) -> RobotError:
        self._faulted = True
        return RobotError(f"franka {what}: {type(exc).__name__}: {exc}")

    def _errors(self) -> tuple[type[BaseException], ...]:
        # franky raises its own exceptions and, for a lost connection, plain RuntimeError.
        return (_franky().Exception, RuntimeError)

    def _watch(self) -> None:
        """:class:`RobotError` when the robot's state clock has not advanced for
        ``watchdog`` s of wall time (libfranka itself notices only after ~1-2 s)."""
        now = time.perf_counter()
        rt = self.robot.state.time.to_msec()
        if rt == self._robot_time and now - self._robot_time_wall > self.watchdog:
            time.sleep(0.005)  # were we descheduled? states received meanwhile count
            now = time.perf_counter()
            rt = self.robot.state.time.to_msec()
        if rt != self._robot_time:
            self._robot_time, self._robot_time_wall = rt, now
        elif now - self._robot_time_wall > self.watchdog:
            self._faulted = True
            raise RobotError(f"franka motion: no robot state for {now - self._robot_time_wall:.3f} "
                             f"s (robot time stuck at {rt} ms): connection to {self.host} lost")

    def connect(self, scenario: Mapping, start: StartPose) -> RobotState:
        f = _franky()
        sc = as_scenario(scenario)
        if sc.grasp.force > HAND_MAX_FORCE:
            raise RobotError(f"refused: grip force {sc.grasp.force} N exceeds the Franka Hand's "
                             f"{HAND_MAX_FORCE} N")
        if sc.grasp.fingers != 2:
            raise RobotError(f"refused: the Franka Hand has 2 fingers, the scenario {sc.grasp.fingers}")
        rt = f.RealtimeConfig.Enforce if self.realtime_kernel else f.RealtimeConfig.Ignore
        try:
            self.robot = f.Robot(self.host, realtime_config=rt)
            self.robot.recover_from_errors()
            self.gripper = f.Gripper(self.host)
        except self._errors() as exc:
            raise self._wrap(exc, f"connect to {self.host}") from None
        try:
            return self._connected(sc, start)
        except self._errors() as exc:
            raise self._wrap(exc, "connect") from None

    def _connected(self, sc, start: StartPose) -> RobotState:
        """The rest of ``connect`` once the robot and the hand are open."""
        self._obs = self._open_observer()
        if self.watchdog_option is None:
            # A real FCI streams states at 1 kHz: 0.25 s without one is a dead link. A
            # simulator on a loaded machine stalls longer; its death shows at once as a refused
            # object channel.
            self.watchdog = 0.25 if self._obs is None else 1.0
        p_start = self.tf.to_base(start.gripper_world)
        pose = self.robot.current_cartesian_state.pose.end_effector_pose
        p = np.asarray(pose.translation)
        off = float(np.linalg.norm(p - p_start))
        if off > self.flimits.start_tolerance:
            raise RobotError(f"refused: the hand is {off * 1e3:.1f} mm from the plan's start "
                             f"{np.round(p_start, 4).tolist()} m (base frame); bring it there "
                             "(task frame and start pose) before executing")
        R = _rot_from_quat(np.asarray(pose.quaternion))
        ang = math.degrees(math.acos(np.clip((np.trace(R.T @ self.tf.R_base_hand) - 1) / 2,
                                             -1, 1)))
        if ang > 3.0:
            raise RobotError(f"refused: the hand is rotated {ang:.1f} deg from the task frame's "
                             "hand orientation")
        try:
            ok = self.gripper.grasp(self.tf.depth, self.grasp_speed, sc.grasp.force,
                                    epsilon_inner=0.01, epsilon_outer=0.01)
        except self._errors() as exc:
            raise self._wrap(exc, "grasp") from None
        if not ok:
            raise RobotError(f"grasp failed: width {self.gripper.width * 1e3:.1f} mm, expected "
                             f"{self.tf.depth * 1e3:.1f} +- 10 mm (is the object in the hand?)")
        if self._obs is not None:
            t_end = time.monotonic() + self.release_timeout
            while True:
                o = self._obs.read()
                if o is not None and not o.get("held", False):
                    break
                if time.monotonic() > t_end:
                    raise RobotError("the simulator did not release the object into the hand")
                time.sleep(0.01)
        self.offset = np.zeros(3)
        self._preload(sc, start)
        if self._traj is not None:
            self._build_motion()
        self._started = False
        self._state = self._read(-1, 0.0)
        return self._state

    def _open_observer(self) -> _Observer | None:
        spec = self.observer_spec
        if spec in (None, "", "none"):
            return None
        if spec == "auto":
            if not self.host.startswith("127."):
                return None
            o = _Observer(f"{self.host}:{OBS_PORT}", timeout=0.2)
            if o.read() is None:
                o.close()
                return None
            o.timeout = 0.05
            return o
        o = _Observer(spec)
        if o.read() is None:
            o.close()
            raise RobotError(f"the object observer {spec} does not answer")
        return o

    def _preload(self, sc, start: StartPose) -> None:
        """Press the held object into its environment contacts, as the ``sim`` robot does:
        along the mean push whose reaction passes through the grasp centre (clamped into 0.8
        of each contact's friction cone), in ``preload_step`` moves until the normal load
        reaches ``preload_force`` (None: 0.85 of the grasp's force limit) or the travel
        ``preload_travel``. The load is the observer's environment force when there is one,
        else franky's external-force estimate along the push. The reached offset is added to
        every waypoint (the plan is executed as the deltas it describes)."""
        f = _franky()
        target = self.preload_force if self.preload_force is not None else \
            0.85 * sc.grasp.limit_force
        if target <= 0 or self.preload_travel <= 0:
            return
        d2 = preload_direction(sc, start)
        if d2 is None:
            return
        d3 = self.tf.vec_to_base(d2)
        p0 = self.tf.to_base(start.gripper_world)
        q = self.tf.quat_base_hand
        travel = 0.0
        self.preload_reached = self._load(d3)
        while self.preload_reached < target and travel < self.preload_travel:
            travel = min(self.preload_travel, travel + self.preload_step)
            m = f.CartesianMotion(f.RobotPose(f.Affine(p0 + travel * d3, q)),
                                  relative_dynamics_factor=f.RelativeDynamicsFactor(0.01, 0.01,
                                                                                    0.01))
            try:
                self.robot.move(m)
            except self._errors() as exc:
                raise self._wrap(exc, "pre-load") from None
            time.sleep(0.02)
            self.preload_reached = self._load(d3)
        self.preload_travel_done = travel
        self.offset = travel * d3

    def _load(self, d3: np.ndarray) -> float:
        if self._obs is not None:
            for _ in range(10):
                o = self._obs.read()
                if o is not None:
                    return float(o["env_normal_force"])
            raise RobotError("pre-load: the object observer stopped answering")
        F = np.asarray(self.robot.state.O_F_ext_hat_K)[:3]
        return float(max(0.0, -(F @ d3)))

    def prepare(self, traj: Trajectory) -> MappedMotion:
        """Map and check the whole trajectory before anything moves (no robot needed; the
        workspace box is checked with the pre-load travel as margin). Returns the mapping."""
        m = map_trajectory(traj, self.tf)
        check_motion(m, self.flimits, margin=self.preload_travel)
        self._traj = traj
        self._mapped = m
        return m

    def _build_motion(self) -> None:
        """The franky motion of the prepared trajectory, shifted by the pre-load offset."""
        f = _franky()
        m = map_trajectory(self._traj, self.tf, self.offset)
        check_motion(m, self.flimits)
        q = m.quat
        # Between waypoints Ruckig may go as fast as the dynamics limits allow: scale them to
        # the checked speed/accel (with headroom for the jerk-limited blends).
        vmax = float(self.robot.translation_velocity_limit.get())
        amax = float(self.robot.translation_acceleration_limit.get())
        vf = float(np.clip(1.5 * max(m.max_speed, 1e-4) / vmax, 1e-4, 1.0))
        af = float(np.clip(2.0 * max(m.max_accel, 1e-3) / amax, 1e-4, 1.0))
        wps = []
        for k in range(1, len(m.wp_t)):
            dt_ms = max(1, int(round((m.wp_t[k] - m.wp_t[k - 1]) * 1e3)))
            state = f.CartesianState(f.RobotPose(f.Affine(m.wp_p[k], q)),
                                     f.RobotVelocity(f.Twist(m.wp_v[k], np.zeros(3))))
            wps.append(f.CartesianWaypoint(state, minimum_time=f.Duration(dt_ms)))
        self._motion = f.CartesianWaypointMotion(
            wps, relative_dynamics_factor=f.RelativeDynamicsFactor(vf, af, af))
        self._mapped = m

    def _read(self, seq: int, t: float, stopped: bool = False, tries: int = 1) -> RobotState:
        cs = self.robot.current_cartesian_state
        p = np.asarray(cs.pose.end_effector_pose.translation) - self.offset
        v = np.asarray(cs.velocity.end_effector_twist.linear)
        pw = self.tf.to_world(p)
        vw = np.array([v @ self.tf.x_axis, v @ self.tf.y_axis])
        obj = None
        env = None
        if self._obs is not None:
            o = None
            for _ in range(tries):
                try:
                    o = self._obs.read()
                except RobotError:
                    self._faulted = True
                    raise
                if o is not None:
                    break
            if o is not None:
                self._last_obs = o
                obj = ObjectObservation(angle=o["angle"], p_world_obj=tuple(o["p_world_obj"]),
                                        grasp=tuple(o["grasp"]))
                env = float(o["env_normal_force"])
        return RobotState(seq=seq, t=t, p_world_gripper=(float(pw[0]), float(pw[1])),
                          v_world_gripper=(float(vw[0]), float(vw[1])), stopped=stopped,
                          obj=obj, env_normal_force=env)

    def send(self, setpoint: Setpoint) -> RobotState:
        if self.robot is None or self._motion is None:
            raise RobotError("franka: not connected or no motion prepared")
        if self._faulted:
            raise RobotError("franka: the robot faulted; connect again to run")
        try:
            if not self._started:
                self.robot.move(self._motion, asynchronous=True)
                self._started = True
                self._t_start = time.perf_counter()
                self._robot_time, self._robot_time_wall = -1, self._t_start
                self._robot_t0 = self.robot.state.time.to_sec()
            else:
                self.robot.poll_motion()
            self._watch()
            self._last_seq, self._last_t = setpoint.seq, setpoint.t
            self._state = self._read(setpoint.seq, setpoint.t)
            self._check_collision()
        except self._errors() as exc:
            raise self._wrap(exc, "motion") from None
        return self._state

    def _check_collision(self) -> None:
        """franka-sim raises no reflexes: its observer counts arm-environment contacts, and
        one ends the run as the real robot's collision reflex would."""
        n = (self._last_obs or {}).get("robot_env_contacts", 0)
        if n:
            self._faulted = True
            try:
                self.robot.stop()
            except self._errors():
                pass
            raise RobotError(f"franka motion: the arm touches the environment ({n} contacts in "
                             "the simulator; a real FR3 would stop with a collision reflex)")

    def read_state(self) -> RobotState:
        if self._state is None:
            raise RobotError("franka: not connected")
        return self._state

    def _path_progress(self, p_base: np.ndarray) -> float:
        """Arc length (m) of the point of the mapped waypoint polyline nearest ``p_base``."""
        w = self._mapped.wp_p
        if len(w) < 2:
            return 0.0
        seg = np.diff(w, axis=0)
        L2 = np.einsum("ij,ij->i", seg, seg)
        u = np.clip(np.einsum("ij,ij->i", p_base - w[:-1], seg) / np.maximum(L2, 1e-300), 0, 1)
        d = np.linalg.norm(w[:-1] + u[:, None] * seg - p_base, axis=1)
        k = int(np.argmin(d))
        s0 = np.concatenate([[0.0], np.cumsum(np.sqrt(L2))])
        return float(s0[k] + u[k] * math.sqrt(L2[k]))

    def _join_motion(self) -> None:
        """Wait for the motion's end, judged on the ROBOT's clock and the robot's own motion:
        :class:`RobotError` when the TCP has not advanced ``PROGRESS_STEP`` along the path for
        ``STALL_TIME`` s of robot time, or the motion has run ``OVERRUN_FACTOR`` x its planned
        time + ``STALL_TIME`` s; the watchdog catches a robot clock that stops.

        Why not a fixed deadline: when the client misses control cycles (a loaded host, no
        real-time kernel), franky extrapolates and Ruckig re-times the current waypoint from
        there, so the motion stretches in robot time while it still follows the path."""
        dur = float(self._mapped.t[-1]) if self._mapped is not None else 0.0
        t_cap = self._robot_t0 + OVERRUN_FACTOR * dur + STALL_TIME
        s_best, t_best = -math.inf, self._robot_t0
        while not self.robot.join_motion(timeout=0.02):
            self._watch()
            t = self._robot_time * 1e-3
            if self._mapped is not None:
                p = np.asarray(self.robot.current_cartesian_state.pose.end_effector_pose
                               .translation)
                s = self._path_progress(p)
                if s > s_best + PROGRESS_STEP:
                    s_best, t_best = s, t
            if t - t_best > STALL_TIME:
                self._faulted = True
                raise RobotError(f"franka: the motion made no progress along its path for "
                                 f"{t - t_best:.1f} s (robot time), {t - self._robot_t0:.1f} s "
                                 f"after it started (planned {dur:.1f} s)")
            if t > t_cap:
                self._faulted = True
                raise RobotError(f"franka: the motion did not finish {t_cap - self._robot_t0:.1f}"
                                 f" s (robot time) after it started ({OVERRUN_FACTOR:g}x its "
                                 f"planned {dur:.1f} s + {STALL_TIME:g} s)")

    def stop(self) -> RobotState:
        """At the end: wait for the motion to finish (:meth:`_join_motion`).
        After a fault: ``robot.stop()`` (it fails fast on a dead link) and no blocking call."""
        if self.robot is None:
            raise RobotError("franka: not connected")
        errors = self._errors()
        if self._faulted:
            try:
                self.robot.stop()
            except errors:
                pass
            self._started = False
            s = self._state or RobotState(-1, 0.0, (0.0, 0.0))
            self._state = RobotState(s.seq, s.t, s.p_world_gripper, (0.0, 0.0), True, s.obj,
                                     s.env_normal_force)
            return self._state
        try:
            if self._started:
                self._join_motion()
                self.motion_wall_time = time.perf_counter() - self._t_start
                self.motion_robot_time = self.robot.state.time.to_sec() - self._robot_t0
                self._started = False
            self._state = self._read(self._last_seq, self._last_t, stopped=True, tries=10)
        except errors as exc:
            raise self._wrap(exc, "motion") from None
        except RobotError:
            try:
                self.robot.stop()
            except errors:
                pass
            raise
        return self._state

    def close(self) -> None:
        if self._obs is not None:
            self._obs.close()
            self._obs = None
        if self._faulted:
            # libfranka's destructor joins its control thread, which waits for its own network
            # timeout on a dead link: keep the objects (the process exits soon after a fault).
            _ZOMBIES.append((self.robot, self.gripper))
        self.robot = None
        self.gripper = None


def _rot_from_quat(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
