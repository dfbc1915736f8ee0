"""Run a plan on a robot driver and report how faithfully the contact mode held.

``execute(plan, scenario, driver)`` time-parameterises the plan (:mod:`.trajectory`), connects
the driver at the plan's start, checks the whole trajectory against the driver's limits before
anything moves, streams one setpoint per sample (paced in real time for real-time drivers) and
stops the driver at the end. When the driver observes the object (the simulator does), every
state is compared with the plan:

- each environment contact of the current segment's mode: the gap (separation, m, positive
  when apart; vertex-surface: the vertex's height over the surface; corner-face: the corner's
  distance outside the face), the travel (m): the contact point's displacement along the
  surface tangent ``t = (n_y, -n_x)`` (or the corner's along the face) since the segment
  started, and the slip: the travel minus the planned travel (0 for a sticking contact);
- at the end: the object angle against the plan's final angle, and the in-hand pose (grasp,
  object frame) against the plan's final grasp.

Outcomes: ``success``; ``mode_broken`` (a gap above ``gap_tolerance``, a sticking contact
slipping more than ``slip_tolerance``, or a sliding contact travelling more than
``slip_tolerance`` against its declared direction; streaming stops there unless
``stop_on_mode_broken`` is False). A sliding contact's deviation from the planned travel is
reported (``max_slip``) but only breaks the mode with ``slide_tolerance`` set. A fault
(lost connection, rejected setpoint, watchdog, simulator failure) raises
:class:`~rrt_inhand.errors.RobotError` with the partial report as ``err.report``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from contact_modes import Scenario
from rrt_inhand.errors import PlanFormatError, RobotError
from rrt_inhand.execution.driver import Driver, RobotState, Setpoint, StartPose
from rrt_inhand.execution.inputs import ContactSpec, PlanSpec, as_scenario, rot
from rrt_inhand.execution.trajectory import Trajectory, time_parameterise
from rrt_inhand.formats.limits import DEFAULT_MAX_ACCEL, DEFAULT_MAX_SPEED, DEFAULT_RATE_HZ

__all__ = [
    "ContactReport",
    "ExecutionProgress",
    "ExecutionReport",
    "execute",
    "wait_until",
]

OUTCOMES = ("success", "mode_broken", "fault")


@dataclass(frozen=True)
class ContactReport:
    """One environment contact over one plan segment. Lengths in m; ``travel`` and
    ``planned_travel`` are the final ones, signed along the contact tangent."""

    segment: int
    label: str
    slide: int
    max_gap: float
    max_slip: float
    final_gap: float
    final_slip: float
    travel: float
    planned_travel: float

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ExecutionProgress:
    """Passed to the progress callback: sample ``index`` of ``total``, trajectory time ``t``
    (s), the latest ``state``, and the worst gap and slip so far (m, None if unobserved)."""

    index: int
    total: int
    t: float
    state: RobotState
    max_gap: float | None
    max_slip: float | None


@dataclass(frozen=True)
class ExecutionReport:
    """What happened. Lengths m, angles rad, times s; ``None`` where the robot could not
    observe the object. ``send_interval_p50/p99`` are the inter-send intervals (s) of a
    real-time run; ``realtime_factor`` is the simulator's simulated/wall time."""

    outcome: str
    reason: str
    setpoints_sent: int
    setpoints_total: int
    trajectory_duration: float
    wall_time: float
    contacts: tuple[ContactReport, ...] = ()
    max_gap: float | None = None
    max_slip: float | None = None
    final_angle: float | None = None
    planned_final_angle: float | None = None
    angle_error: float | None = None
    start_grasp: tuple[float, float] | None = None
    final_grasp: tuple[float, float] | None = None
    planned_final_grasp: tuple[float, float] | None = None
    grasp_error: float | None = None
    in_hand_slip: tuple[float, float] | None = None
    planned_in_hand_slip: tuple[float, float] | None = None
    max_tracking_error: float | None = None
    send_interval_p50: float | None = None
    send_interval_p99: float | None = None
    realtime_factor: float | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            raise ValueError(f"outcome must be one of {OUTCOMES}, got {self.outcome!r}")

    @property
    def ok(self) -> bool:
        return self.outcome == "success"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["contacts"] = [c.to_dict() for c in self.contacts]
        for k, v in list(d.items()):
            if isinstance(v, tuple):
                d[k] = list(v)
            elif isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent)


class _ContactTracker:
    """Gap and slip of one contact over one segment (see the module docstring)."""

    def __init__(self, c: ContactSpec, segment: int, sc: Scenario) -> None:
        self.c = c
        self.segment = segment
        self.sc = sc
        self.ref: tuple[float, float] | None = None  # (actual u0, planned u0)
        self.max_gap = -math.inf
        self.max_slip = 0.0
        self.gap = math.nan
        self.slip = 0.0
        self.travel = 0.0
        self.planned_travel = 0.0

    def _coords(self, angle: float, p_obj: np.ndarray) -> tuple[float, float]:
        """(gap, tangential coordinate) of the contact at an object pose."""
        R = rot(angle)
        verts = self.sc.object.vertices_array
        if self.c.kind == "vertex":
            s = self.sc.surface(self.c.surface)
            x = p_obj + R @ verts[self.c.vertex % len(verts)]
            n = np.asarray(s.normal)
            t = np.array([n[1], -n[0]])
            d = x - np.asarray(s.point)
            return float(n @ d), float(t @ d)
        k = self.c.face % len(verts)
        a = p_obj + R @ verts[k]
        e = R @ (verts[(k + 1) % len(verts)] - verts[k])
        e = e / np.linalg.norm(e)
        n_out = np.array([e[1], -e[0]])
        d = np.asarray(self.sc.corner(self.c.corner).point) - a
        return float(n_out @ d), float(e @ d)

    def planned_u(self, pose) -> float:
        """Tangential coordinate of the contact at a planned pose."""
        return self._coords(pose.angle, pose.p_world_obj)[1]

    def update(self, angle: float, p_obj: np.ndarray, u_plan: float) -> None:
        """``u_plan``: the planned tangential coordinate at this sample (ignored when the
        contact sticks: its planned travel is 0)."""
        gap, u = self._coords(angle, p_obj)
        if self.c.slide == 0:
            u_plan = 0.0
        if self.ref is None:
            self.ref = (u, u_plan)
        self.gap = gap
        self.travel = u - self.ref[0]
        self.planned_travel = u_plan - self.ref[1]
        self.slip = self.travel - self.planned_travel
        self.max_gap = max(self.max_gap, gap)
        self.max_slip = max(self.max_slip, abs(self.slip))

    def report(self) -> ContactReport:
        return ContactReport(segment=self.segment, label=self.c.label, slide=self.c.slide,
                             max_gap=float(self.max_gap), max_slip=float(self.max_slip),
                             final_gap=float(self.gap), final_slip=float(self.slip),
                             travel=float(self.travel),
                             planned_travel=float(self.planned_travel))

    def broken(self, gap_tol: float, slip_tol: float, slide_tol: float | None) -> str | None:
        """Why the mode is broken at this contact now, or None."""
        c = self.c
        if self.gap > gap_tol:
            return f"{c.label} separated by {self.gap * 1e3:.3g} mm"
        if c.slide == 0 and abs(self.slip) > slip_tol:
            return f"{c.label} slipped {self.slip * 1e3:.3g} mm (it should stick)"
        if c.slide != 0 and -c.slide * self.travel > slip_tol:
            return (f"{c.label} slid {abs(self.travel) * 1e3:.3g} mm against its planned "
                    "direction")
        if c.slide != 0 and slide_tol is not None and abs(self.slip) > slide_tol:
            return f"{c.label} slid {self.slip * 1e3:.3g} mm off its planned travel"
        return None


def wait_until(deadline: float, spin: float = 1e-3) -> None:
    """Sleep until ``time.perf_counter() >= deadline``; the last ``spin`` s busy-wait."""
    while True:
        rest = deadline - time.perf_counter()
        if rest <= 0:
            return
        if rest > spin:
            time.sleep(rest - spin)


def _check_limits(traj: Trajectory, driver: Driver) -> None:
    lim = driver.limits
    if traj.max_speed > lim.max_speed * (1 + 1e-9):
        raise RobotError(f"trajectory speed limit {traj.max_speed} m/s exceeds the robot's "
                         f"{lim.max_speed} m/s")
    if traj.max_accel > lim.max_accel * (1 + 1e-9):
        raise RobotError(f"trajectory acceleration limit {traj.max_accel} m/s^2 exceeds the "
                         f"robot's {lim.max_accel} m/s^2")
    x0, x1, y0, y1 = lim.workspace
    p = traj.p_world_gripper
    outside = ~((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1))
    if np.any(outside):
        k = int(np.argmax(outside))
        raise RobotError(f"trajectory sample {k} at {tuple(p[k])} m leaves the robot's "
                         f"workspace {lim.workspace}")


def execute(  # noqa: C901 - to split
    plan: Mapping | PlanSpec,
    scenario: Mapping | None,
    driver: Driver,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    max_speed: float = DEFAULT_MAX_SPEED,
    max_accel: float = DEFAULT_MAX_ACCEL,
    trajectory: Trajectory | None = None,
    slip_tolerance: float = 1e-3,
    gap_tolerance: float = 5e-4,
    slide_tolerance: float | None = None,
    stop_on_mode_broken: bool = True,
    progress: Callable[[ExecutionProgress], None] | None = None,
    progress_every: int = 25,
) -> ExecutionReport:
    """Execute ``plan`` (the plan JSON dict, or an object with ``to_dict()`` giving one) in
    ``scenario`` (the scenario dict or an object with ``to_dict()``; None: the plan's own
    ``scenario``) on ``driver``; returns an :class:`ExecutionReport`.

    The trajectory is ``trajectory`` or the plan time-parameterised at ``rate_hz`` (Hz) under
    ``max_speed`` (m/s) and ``max_accel`` (m/s^2). ``slip_tolerance``, ``gap_tolerance`` and
    ``slide_tolerance`` (m; see the module docstring) define a broken mode. ``progress`` is
    called every ``progress_every`` samples and at the end. Raises :class:`RobotError` on a
    fault (``err.report`` holds the partial report), :class:`PlanFormatError` /
    ``ScenarioError`` on bad inputs.
    """
    if not isinstance(plan, Mapping | PlanSpec) and hasattr(plan, "to_dict"):
        plan = plan.to_dict()  # a rrt_inhand.formats.plan.Plan
    spec = plan if isinstance(plan, PlanSpec) else PlanSpec.from_dict(plan)
    if scenario is None:
        if isinstance(plan, PlanSpec) or "scenario" not in plan:
            raise PlanFormatError("no scenario given and the plan carries none")
        scenario = plan["scenario"]
    sc = as_scenario(scenario)
    poses = spec.poses
    traj = trajectory or time_parameterise(
        np.asarray([p.gripper_world for p in poses]), rate_hz=rate_hz, max_speed=max_speed,
        max_accel=max_accel)
    if traj.waypoints.shape[0] != len(poses):
        raise ValueError(f"trajectory has {traj.waypoints.shape[0]} waypoints, the plan "
                         f"{len(poses)}")
    start = StartPose(angle=spec.start.angle, grasp=spec.start.grasp,
                      gripper_world=spec.start.gripper_world)
    n = len(traj)
    wall0 = time.perf_counter()
    trackers: dict[tuple[int, int], _ContactTracker] = {}
    sent = 0
    send_times: list[float] = []
    track_err = 0.0
    first_obs: RobotState | None = None
    last: RobotState | None = None
    broken: str | None = None

    def observe(k: int, state: RobotState) -> None:
        nonlocal first_obs, broken, track_err
        if 0 <= state.seq < n:
            e = math.dist(state.p_world_gripper, traj.p_world_gripper[state.seq])
            track_err = max(track_err, e)
        if state.obj is None or state.seq < 0:
            return
        if first_obs is None:
            first_obs = state
        j = int(traj.waypoint_index[min(state.seq, n - 1)])
        step = spec.steps[min(j, len(spec.steps) - 1)]
        # Path fraction of this sample between waypoints j and j + 1 (samples lie on the
        # polyline); sliding contacts' planned travel is interpolated with it.
        f = 0.0
        if j + 1 < len(poses):
            w0, w1 = traj.waypoints[j], traj.waypoints[j + 1]
            seg = w1 - w0
            L2 = float(seg @ seg)
            if L2 > 0:
                p_k = traj.p_world_gripper[min(state.seq, n - 1)]
                f = float(np.clip((p_k - w0) @ seg / L2, 0.0, 1.0))
        p_obj = np.asarray(state.obj.p_world_obj)
        for i, c in enumerate(step.contacts):
            key = (step.segment, i)
            tr = trackers.get(key)
            if tr is None:
                tr = trackers[key] = _ContactTracker(c, step.segment, sc)
            u0 = tr.planned_u(poses[j])
            u_plan = u0 if j + 1 >= len(poses) else (1 - f) * u0 + f * tr.planned_u(poses[j + 1])
            tr.update(state.obj.angle, p_obj, u_plan)
            if broken is None:
                why = tr.broken(gap_tolerance, slip_tolerance, slide_tolerance)
                if why is not None:
                    broken = (f"{why} at t = {state.t:.3f} s (tolerances: gap "
                              f"{gap_tolerance * 1e3:.3g} mm, slip {slip_tolerance * 1e3:.3g} mm)")

    def worst() -> tuple[float | None, float | None]:
        if not trackers:
            return None, None
        return (max(t.max_gap for t in trackers.values()),
                max(t.max_slip for t in trackers.values()))

    def make_report(outcome: str, reason: str) -> ExecutionReport:
        mg, ms = worst()
        kw: dict = {}
        fin = last if last is not None and last.obj is not None else None
        if fin is not None:
            ga = np.asarray(fin.obj.grasp)
            g0 = np.asarray(first_obs.obj.grasp) if first_obs is not None else ga
            kw.update(
                final_angle=fin.obj.angle, planned_final_angle=spec.final.angle,
                angle_error=fin.obj.angle - spec.final.angle,
                start_grasp=tuple(map(float, g0)), final_grasp=tuple(map(float, ga)),
                planned_final_grasp=spec.final.grasp,
                grasp_error=float(np.linalg.norm(ga - np.asarray(spec.final.grasp))),
                in_hand_slip=tuple(map(float, ga - g0)),
                planned_in_hand_slip=tuple(map(float, np.asarray(spec.final.grasp)
                                               - np.asarray(spec.start.grasp))))
        if len(send_times) > 2:
            iv = np.diff(np.asarray(send_times))
            kw.update(send_interval_p50=float(np.percentile(iv, 50)),
                      send_interval_p99=float(np.percentile(iv, 99)))
        rtf = getattr(driver, "realtime_factor", None)
        if isinstance(rtf, float) and math.isfinite(rtf):
            kw["realtime_factor"] = rtf
        return ExecutionReport(
            outcome=outcome, reason=reason, setpoints_sent=sent, setpoints_total=n,
            trajectory_duration=traj.duration, wall_time=time.perf_counter() - wall0,
            contacts=tuple(t.report() for _, t in sorted(trackers.items())),
            max_gap=mg, max_slip=ms, max_tracking_error=track_err if sent else None, **kw)

    def fault(exc: RobotError) -> RobotError:
        try:
            driver.stop()
        except RobotError:
            pass
        finally:
            try:
                driver.close()
            except RobotError:
                pass
        exc.report = make_report("fault", str(exc))  # type: ignore[attr-defined]
        return exc

    try:
        last = driver.connect(scenario, start)
        _check_limits(traj, driver)
    except RobotError as exc:
        raise fault(exc) from None
    paced = bool(getattr(driver, "realtime", False))
    t_origin = time.perf_counter()
    try:
        for k in range(n):
            if paced:
                wait_until(t_origin + float(traj.t[k]))
            sp = Setpoint(seq=k, t=float(traj.t[k]), p_world_gripper=tuple(traj.p[k]),
                          v_world_gripper=tuple(traj.v[k]))
            send_times.append(time.perf_counter())
            last = driver.send(sp)
            sent += 1
            observe(k, last)
            if progress is not None and (k % max(1, progress_every) == 0 or k == n - 1):
                mg, ms = worst()
                progress(ExecutionProgress(index=k, total=n, t=sp.t, state=last, max_gap=mg,
                                           max_slip=ms))
            if broken is not None and stop_on_mode_broken:
                break
        last = driver.stop()
        if last.seq == n - 1:
            observe(n - 1, last)
    except RobotError as exc:
        raise fault(exc) from None
    finally:
        if last is not None and last.stopped:
            try:
                driver.close()
            except RobotError:
                pass
    if broken is not None:
        return make_report("mode_broken", broken)
    return make_report("success", "the plan ran to its end within the contact tolerances")
