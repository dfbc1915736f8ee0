"""The robot driver interface and the values that cross it.

A driver moves the gripper (grasp centre, world frame, translation only) along streamed
setpoints: ``connect`` once, ``send`` one :class:`Setpoint` per sample of the trajectory
(sequence numbers 0, 1, 2, ... and strictly increasing trajectory times), ``read_state``
whenever, ``stop`` at the end or on any fault, ``close`` to release it. Drivers with
``realtime = True`` (a remote robot) expect the caller to send each setpoint at its time;
simulated drivers (``realtime = False``) advance their own clock by the setpoint's time step.

:class:`LimitGuard` is the one implementation of the motion limits (workspace box, speed,
acceleration, sequence and time order); the reference server and the in-process kinematic
driver apply it to every setpoint before it can move anything.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from rrt_inhand.errors import RobotError

__all__ = [
    "Driver",
    "KinematicDriver",
    "LimitGuard",
    "LimitViolation",
    "Limits",
    "ObjectObservation",
    "RobotState",
    "Setpoint",
    "StartPose",
]

_REL_TOL = 1e-6  # relative slack on the limits (float round-off of a limit-hugging trajectory)
_ABS_TOL = 1e-9  # m, m/s slack


def _pair(v: object, name: str) -> tuple[float, float]:
    try:
        x, y = (float(c) for c in v)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair of numbers, got {v!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return (x, y)


@dataclass(frozen=True)
class Setpoint:
    """One streamed command: gripper position ``p_world_gripper`` (m) and velocity
    ``v_world_gripper`` (m/s, fed forward) at trajectory time ``t`` (s), number ``seq``."""

    seq: int
    t: float
    p_world_gripper: tuple[float, float]
    v_world_gripper: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if isinstance(self.seq, bool) or not isinstance(self.seq, int | np.integer) or self.seq < 0:
            raise ValueError(f"Setpoint.seq must be a non-negative int, got {self.seq!r}")
        if not math.isfinite(self.t):
            raise ValueError(f"Setpoint.t must be finite, got {self.t!r}")
        object.__setattr__(self, "seq", int(self.seq))
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "p_world_gripper", _pair(self.p_world_gripper, "p_world_gripper"))
        object.__setattr__(self, "v_world_gripper", _pair(self.v_world_gripper, "v_world_gripper"))


@dataclass(frozen=True)
class ObjectObservation:
    """The object as observed (simulator or vision): ``angle`` (rad), ``p_world_obj`` (m, the
    object frame origin, world frame) and the in-hand pose ``grasp`` (object frame, m)."""

    angle: float
    p_world_obj: tuple[float, float]
    grasp: tuple[float, float]

    def to_dict(self) -> dict:
        return {"angle": self.angle, "p_world_obj": list(self.p_world_obj),
                "grasp": list(self.grasp)}

    @classmethod
    def from_dict(cls, d: Mapping) -> ObjectObservation:
        return cls(angle=float(d["angle"]), p_world_obj=_pair(d["p_world_obj"], "p_world_obj"),
                   grasp=_pair(d["grasp"], "grasp"))


@dataclass(frozen=True)
class RobotState:
    """Robot feedback.

    ``seq`` of the last applied setpoint (-1 before the first), its trajectory time ``t`` (s),
    the measured gripper position/velocity (robot frame = world frame as the robot knows it,
    m, m/s), ``stopped`` (motion halted and held), ``obj`` when the robot observes the object,
    ``env_normal_force`` (N, total normal load on the environment contacts) when known.
    """

    seq: int
    t: float
    p_world_gripper: tuple[float, float]
    v_world_gripper: tuple[float, float] = (0.0, 0.0)
    stopped: bool = False
    obj: ObjectObservation | None = None
    env_normal_force: float | None = None

    def to_dict(self) -> dict:
        d = {"seq": self.seq, "t": self.t, "p": list(self.p_world_gripper),
             "v": list(self.v_world_gripper), "stopped": self.stopped}
        if self.obj is not None:
            d["object"] = self.obj.to_dict()
        if self.env_normal_force is not None:
            d["env_normal_force"] = self.env_normal_force
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> RobotState:
        obj = d.get("object")
        f = d.get("env_normal_force")
        return cls(seq=int(d["seq"]), t=float(d["t"]), p_world_gripper=_pair(d["p"], "p"),
                   v_world_gripper=_pair(d.get("v", (0.0, 0.0)), "v"),
                   stopped=bool(d.get("stopped", False)),
                   obj=None if obj is None else ObjectObservation.from_dict(obj),
                   env_normal_force=None if f is None else float(f))


@dataclass(frozen=True)
class StartPose:
    """Where execution starts: object ``angle`` (rad), planned ``grasp`` (object frame, m) and
    ``gripper_world`` (m). Simulated robots build the scene from it; real ones check it."""

    angle: float
    grasp: tuple[float, float]
    gripper_world: tuple[float, float]

    def to_dict(self) -> dict:
        return {"angle": self.angle, "grasp": list(self.grasp),
                "gripper_world": list(self.gripper_world)}

    @classmethod
    def from_dict(cls, d: Mapping) -> StartPose:
        a = float(d["angle"])
        if not math.isfinite(a):
            raise ValueError(f"angle must be finite, got {a!r}")
        return cls(angle=a, grasp=_pair(d["grasp"], "grasp"),
                   gripper_world=_pair(d["gripper_world"], "gripper_world"))


@dataclass(frozen=True)
class Limits:
    """Motion limits: ``workspace`` = (x_min, x_max, y_min, y_max) m, ``max_speed`` m/s,
    ``max_accel`` m/s^2, ``max_start_offset`` m (first setpoint vs the current position)."""

    workspace: tuple[float, float, float, float] = (-1.0, 1.0, -1.0, 1.0)
    max_speed: float = 0.05
    max_accel: float = 0.5
    max_start_offset: float = 1e-3

    def __post_init__(self) -> None:
        x0, x1, y0, y1 = (float(c) for c in self.workspace)
        if not (x0 < x1 and y0 < y1):
            raise ValueError(f"workspace must be (x_min, x_max, y_min, y_max), got "
                             f"{self.workspace!r}")
        object.__setattr__(self, "workspace", (x0, x1, y0, y1))
        for name in ("max_speed", "max_accel", "max_start_offset"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive, got {v!r}")
            object.__setattr__(self, name, v)

    def to_dict(self) -> dict:
        return {"workspace": list(self.workspace), "max_speed": self.max_speed,
                "max_accel": self.max_accel, "max_start_offset": self.max_start_offset}

    @classmethod
    def from_dict(cls, d: Mapping) -> Limits:
        return cls(workspace=tuple(d["workspace"]), max_speed=d["max_speed"],
                   max_accel=d["max_accel"],
                   max_start_offset=d.get("max_start_offset", cls.max_start_offset))

    def contains(self, p: tuple[float, float]) -> bool:
        x0, x1, y0, y1 = self.workspace
        return x0 <= p[0] <= x1 and y0 <= p[1] <= y1


class LimitViolation(RobotError):
    """A setpoint broke a limit or the stream order; ``code`` is the protocol error code
    ("workspace", "speed", "accel", "out_of_order", "start_offset")."""

    def __init__(self, code: str, message: str) -> None:
        self.code = code
        super().__init__(f"{code}: {message}")


@dataclass
class LimitGuard:
    """Checks a setpoint stream against :class:`Limits` before anything is applied.

    Rules (each with a relative slack of 1e-6): ``seq`` is the previous + 1 (the first is 0);
    ``t`` increases strictly; ``p`` lies in the workspace; ``|v| <= max_speed`` and
    ``|p - p_prev| <= max_speed (t - t_prev)``; ``|v - v_prev| <= max_accel (t - t_prev)``; the
    first setpoint lies within ``max_start_offset`` of the robot's position and starts from
    rest as the robot does (``v_prev = 0``).
    """

    limits: Limits
    position: tuple[float, float]
    last: Setpoint | None = field(default=None)

    def check(self, sp: Setpoint) -> None:
        """Raise :class:`LimitViolation` if ``sp`` may not be applied; else accept it."""
        lim = self.limits
        p = np.asarray(sp.p_world_gripper)
        v = np.asarray(sp.v_world_gripper)
        if not lim.contains(sp.p_world_gripper):
            raise LimitViolation("workspace", f"setpoint {sp.seq} at {tuple(p)} m is outside "
                                 f"the workspace {lim.workspace}")
        speed = float(np.linalg.norm(v))
        if speed > lim.max_speed * (1 + _REL_TOL) + _ABS_TOL:
            raise LimitViolation("speed", f"setpoint {sp.seq} velocity {speed:.6g} m/s exceeds "
                                 f"{lim.max_speed} m/s")
        if self.last is None:
            if sp.seq != 0:
                raise LimitViolation("out_of_order", f"first setpoint has seq {sp.seq}, "
                                     "expected 0")
            off = float(np.linalg.norm(p - np.asarray(self.position)))
            if off > lim.max_start_offset:
                raise LimitViolation("start_offset", f"first setpoint is {off:.6g} m from the "
                                     f"robot, more than {lim.max_start_offset} m")
            # From rest within one period-equivalent: the first step's velocity must be
            # reachable; with no earlier time, accept |v| <= max_speed (checked above).
        else:
            prev = self.last
            if sp.seq != prev.seq + 1:
                raise LimitViolation("out_of_order", f"setpoint seq {sp.seq} after {prev.seq}, "
                                     f"expected {prev.seq + 1}")
            dt = sp.t - prev.t
            if not dt > 0:
                raise LimitViolation("out_of_order", f"setpoint {sp.seq} time {sp.t} s is not "
                                     f"after {prev.t} s")
            step = float(np.linalg.norm(p - np.asarray(prev.p_world_gripper)))
            if step > lim.max_speed * dt * (1 + _REL_TOL) + _ABS_TOL:
                raise LimitViolation("speed", f"setpoint {sp.seq} moves {step:.6g} m in "
                                     f"{dt:.6g} s, faster than {lim.max_speed} m/s")
            dv = float(np.linalg.norm(v - np.asarray(prev.v_world_gripper)))
            if dv > lim.max_accel * dt * (1 + _REL_TOL) + _ABS_TOL:
                raise LimitViolation("accel", f"setpoint {sp.seq} changes velocity by "
                                     f"{dv:.6g} m/s in {dt:.6g} s, more than {lim.max_accel} "
                                     "m/s^2")
        self.last = sp


@runtime_checkable
class Driver(Protocol):
    """What :func:`rrt_inhand.execution.execute` needs from a robot.

    Every method raises :class:`rrt_inhand.errors.RobotError` on a fault (lost connection,
    rejected setpoint, watchdog); after a fault the robot side has stopped.

    Optional: ``prepare(trajectory)``, called once before ``connect`` with the whole
    :class:`~rrt_inhand.execution.trajectory.Trajectory`, for a driver that runs it as one
    motion (the Franka driver maps and checks it there; ``RobotError`` refuses it).
    """

    realtime: bool

    @property
    def limits(self) -> Limits:
        """The robot's motion limits (known after ``connect``)."""
        ...

    def connect(self, scenario: Mapping, start: StartPose) -> RobotState:
        """Open the robot for a run from ``start``; returns the state at rest there."""
        ...

    def send(self, setpoint: Setpoint) -> RobotState:
        """Apply (stream) one setpoint; returns the latest state known."""
        ...

    def read_state(self) -> RobotState:
        """The latest state known."""
        ...

    def stop(self) -> RobotState:
        """Halt motion and hold position; returns the state at rest."""
        ...

    def close(self) -> None:
        """Release the robot (idempotent)."""
        ...


class KinematicDriver:
    """An in-process ideal robot: the gripper is exactly at the last accepted setpoint.

    Setpoints pass through :class:`LimitGuard` first; a violation stops the robot and raises.
    ``applied`` lists every setpoint applied (for tests and dry runs).
    """

    realtime = False

    def __init__(self, limits: Limits | None = None) -> None:
        self._limits = limits or Limits()
        self._guard: LimitGuard | None = None
        self._state: RobotState | None = None
        self.applied: list[Setpoint] = []

    @property
    def limits(self) -> Limits:
        return self._limits

    def connect(self, scenario: Mapping, start: StartPose) -> RobotState:
        p = start.gripper_world
        if not self._limits.contains(p):
            raise RobotError(f"start position {p} m is outside the workspace "
                             f"{self._limits.workspace}")
        self._guard = LimitGuard(self._limits, p)
        self._state = RobotState(seq=-1, t=0.0, p_world_gripper=p)
        self.applied = []
        return self._state

    def _require(self) -> RobotState:
        if self._state is None or self._guard is None:
            raise RobotError("driver is not connected")
        return self._state

    def send(self, setpoint: Setpoint) -> RobotState:
        state = self._require()
        if state.stopped:
            raise RobotError("robot is stopped; connect again to run")
        try:
            self._guard.check(setpoint)
        except LimitViolation:
            self._state = RobotState(state.seq, state.t, state.p_world_gripper, (0.0, 0.0), True)
            raise
        self.applied.append(setpoint)
        self._state = RobotState(setpoint.seq, setpoint.t, setpoint.p_world_gripper,
                                 setpoint.v_world_gripper)
        return self._state

    def read_state(self) -> RobotState:
        if self._state is None:
            raise RobotError("driver is not connected")
        return self._state

    def stop(self) -> RobotState:
        s = self.read_state()
        self._state = RobotState(s.seq, s.t, s.p_world_gripper, (0.0, 0.0), True)
        return self._state

    def close(self) -> None:
        self._guard = None
