"""Run a plan on a robot driver and judge the run: contact mode kept, task met.

``execute(plan, scenario, driver)`` first checks the plan against itself and its scenario
(:func:`rrt_inhand.execution.check.check_plan`; a plan that contradicts itself is refused
before the driver is even connected), time-parameterises it (:mod:`.trajectory`), connects the
driver at the plan's start, checks the whole trajectory against the driver's limits before
anything moves, streams one setpoint per sample (paced in real time for real-time drivers) and
stops the driver at the end. When the driver observes the object (the simulator does), every
state is compared with the plan:

- each environment contact of the current segment's mode: the gap (separation, m, positive
  when apart; vertex-surface: the vertex's height over the surface; corner-face: the corner's
  distance outside the face), the travel (m): the contact point's displacement along the
  surface tangent ``t = (n_y, -n_x)`` (or the corner's along the face) since the segment
  started, and the slip: the travel minus the planned travel (0 for a sticking contact);
- at the end: the object angle against the task's goal angle and the plan's final angle, and
  the in-hand pose (grasp, object frame) against the task's goal grasp and the plan's.

Outcomes (:data:`OUTCOMES`):

- ``success``: the robot measured the object, the mode held, the final angle is within the
  task's ``goal_angle_tolerance`` of its goal and, when the task has a goal grasp, the grasp
  within ``goal_grasp_tolerance`` of it;
- ``unverified``: the plan ran to its end on a robot that measures no object (the kinematic
  robot, a bare position-controlled arm): nothing about the contacts or the task was checked;
- ``refused``: the plan failed the pre-flight check (raised as
  :class:`~rrt_inhand.errors.PlanRefused` with ``err.report``; nothing was sent);
- ``fault``: lost connection, rejected setpoint, watchdog, simulator failure (raised as
  :class:`~rrt_inhand.errors.RobotError` with the partial report as ``err.report``);
- ``mode_broken``: a gap above ``gap_tolerance``, a sticking contact slipping more than
  ``slip_tolerance``, or a sliding contact travelling more than ``slip_tolerance`` against its
  declared direction (streaming stops there unless ``stop_on_mode_broken`` is False). A
  sliding contact's deviation from the planned travel is reported (``max_slip``) but only
  breaks the mode with ``slide_tolerance`` set;
- ``task_missed``: the mode held but the final angle or grasp is out of the task's tolerance.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from contact_modes import Scenario
from contact_modes.scenario import Task
from rrt_inhand.errors import PlanFormatError, PlanRefused, RobotError
from rrt_inhand.execution.check import check_plan
from rrt_inhand.execution.driver import Driver, RobotState, Setpoint, StartPose
from rrt_inhand.execution.inputs import ContactSpec, PlanSpec, as_scenario, rot
from rrt_inhand.execution.trajectory import Trajectory, time_parameterise
from rrt_inhand.formats.limits import DEFAULT_MAX_ACCEL, DEFAULT_MAX_SPEED, DEFAULT_RATE_HZ
from rrt_inhand.formats.plan import Plan, plan_from_dict
from rrt_inhand.formats.scenario import scenario_to_dict

__all__ = [
    "OUTCOMES",
    "ContactReport",
    "ExecutionProgress",
    "ExecutionReport",
    "execute",
    "judge",
    "wait_until",
]

OUTCOMES = ("success", "unverified", "refused", "fault", "mode_broken", "task_missed")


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
    observe the object. ``angle_error`` / ``grasp_error`` compare the end with the plan's
    final pose, ``goal_angle_error`` / ``goal_grasp_error`` with the task's goal (the latter
    None without a goal grasp). ``send_interval_p50/p99`` are the inter-send intervals (s) of
    a real-time run; ``realtime_factor`` is the simulator's simulated/wall time;
    ``robot_motion_time`` the motion's duration on the robot's own clock (s; a driver that
    runs its own motion, e.g. the Franka, reports it: above ``trajectory_duration`` when the
    client missed control cycles);
    ``plan_check`` what the pre-flight check measured (:class:`.check.PlanCheck` as a dict)."""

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
    goal_angle: float | None = None
    goal_angle_error: float | None = None
    goal_angle_tolerance: float | None = None
    start_grasp: tuple[float, float] | None = None
    final_grasp: tuple[float, float] | None = None
    planned_final_grasp: tuple[float, float] | None = None
    grasp_error: float | None = None
    goal_grasp_error: float | None = None
    in_hand_slip: tuple[float, float] | None = None
    planned_in_hand_slip: tuple[float, float] | None = None
    max_tracking_error: float | None = None
    send_interval_p50: float | None = None
    send_interval_p99: float | None = None
    realtime_factor: float | None = None
    robot_motion_time: float | None = None
    plan_check: dict | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            raise ValueError(f"outcome must be one of {OUTCOMES}, got {self.outcome!r}")
        if self.setpoints_sent < 0 or self.setpoints_sent > max(self.setpoints_total, 0):
            raise ValueError(f"setpoints_sent {self.setpoints_sent} not in [0, "
                             f"{self.setpoints_total}]")

    @property
    def ok(self) -> bool:
        """True for ``success`` only (``unverified`` ran but checked nothing)."""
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


def judge(task: Task, final: RobotState | None, broken: str | None) -> tuple[str, str]:
    """(outcome, reason) of a run that reached its end (or stopped on a broken mode) with
    ``final`` the last state (None: never observed) and ``broken`` why the mode broke."""
    if broken is not None:
        return "mode_broken", broken
    if final is None or final.obj is None:
        return ("unverified", "the plan ran to its end, but this robot measures no object: "
                "the contact mode and the task were not checked")
    err = final.obj.angle - task.goal_angle
    tol = task.goal_angle_tolerance
    if abs(err) > tol:
        return ("task_missed", f"final angle {math.degrees(final.obj.angle):.3f} deg is "
                f"{math.degrees(abs(err)):.3f} deg from the task's goal "
                f"{math.degrees(task.goal_angle):.3f} deg (tolerance {math.degrees(tol):.3f} deg)")
    if task.goal_grasp is not None:
        eg = math.dist(final.obj.grasp, task.goal_grasp)
        if eg > task.goal_grasp_tolerance:
            return ("task_missed", f"final grasp is {eg * 1e3:.3f} mm from the task's goal "
                    f"grasp (tolerance {task.goal_grasp_tolerance * 1e3:.3f} mm)")
    return ("success", f"the contact mode held and the task was met (final angle "
            f"{math.degrees(abs(err)):.3f} deg from the goal, tolerance "
            f"{math.degrees(tol):.3f} deg)")


class _Run:
    """The bookkeeping of one execution: what was sent, observed and broken."""

    def __init__(self, spec: PlanSpec, sc: Scenario, traj: Trajectory, driver: Driver,
                 tolerances: tuple[float, float, float | None]) -> None:
        self.spec, self.sc, self.traj, self.driver = spec, sc, traj, driver
        self.poses = spec.poses
        self.n = len(traj)
        self.gap_tol, self.slip_tol, self.slide_tol = tolerances
        self.wall0 = time.perf_counter()
        self.trackers: dict[tuple[int, int], _ContactTracker] = {}
        self.sent = 0
        self.send_times: list[float] = []
        self.track_err = 0.0
        self.first_obs: RobotState | None = None
        self.last: RobotState | None = None
        self.broken: str | None = None
        self.plan_check: dict | None = None

    # -- observation ---------------------------------------------------------------------------
    def _fraction(self, j: int, seq: int) -> float:
        """Path fraction of sample ``seq`` between waypoints j and j + 1 (samples lie on the
        polyline); sliding contacts' planned travel is interpolated with it."""
        if j + 1 >= len(self.poses):
            return 0.0
        w0, w1 = self.traj.waypoints[j], self.traj.waypoints[j + 1]
        seg = w1 - w0
        L2 = float(seg @ seg)
        if L2 <= 0:
            return 0.0
        p_k = self.traj.p_world_gripper[seq]
        return float(np.clip((p_k - w0) @ seg / L2, 0.0, 1.0))

    def observe(self, state: RobotState) -> None:
        """Track the gripper and, when observed, each contact of the current segment."""
        if 0 <= state.seq < self.n:
            e = math.dist(state.p_world_gripper, self.traj.p_world_gripper[state.seq])
            self.track_err = max(self.track_err, e)
        if state.obj is None or state.seq < 0:
            return
        if self.first_obs is None:
            self.first_obs = state
        seq = min(state.seq, self.n - 1)
        j = int(self.traj.waypoint_index[seq])
        step = self.spec.steps[min(j, len(self.spec.steps) - 1)]
        f = self._fraction(j, seq)
        p_obj = np.asarray(state.obj.p_world_obj)
        for i, c in enumerate(step.contacts):
            tr = self.trackers.get((step.segment, i))
            if tr is None:
                tr = self.trackers[(step.segment, i)] = _ContactTracker(c, step.segment, self.sc)
            u0 = tr.planned_u(self.poses[j])
            u_plan = u0 if j + 1 >= len(self.poses) else \
                (1 - f) * u0 + f * tr.planned_u(self.poses[j + 1])
            tr.update(state.obj.angle, p_obj, u_plan)
            self._judge_contact(tr, state.t)

    def _judge_contact(self, tr: _ContactTracker, t: float) -> None:
        if self.broken is None:
            why = tr.broken(self.gap_tol, self.slip_tol, self.slide_tol)
            if why is not None:
                self.broken = (f"{why} at t = {t:.3f} s (tolerances: gap "
                               f"{self.gap_tol * 1e3:.3g} mm, slip {self.slip_tol * 1e3:.3g} mm)")

    def worst(self) -> tuple[float | None, float | None]:
        if not self.trackers:
            return None, None
        return (max(t.max_gap for t in self.trackers.values()),
                max(t.max_slip for t in self.trackers.values()))

    # -- the report ----------------------------------------------------------------------------
    def _final_fields(self) -> dict:
        fin = self.last if self.last is not None and self.last.obj is not None else None
        if fin is None:
            return {}
        spec, task = self.spec, self.sc.task
        ga = np.asarray(fin.obj.grasp)
        g0 = np.asarray(self.first_obs.obj.grasp) if self.first_obs is not None else ga
        return dict(
            final_angle=fin.obj.angle, planned_final_angle=spec.final.angle,
            angle_error=fin.obj.angle - spec.final.angle, goal_angle=task.goal_angle,
            goal_angle_error=fin.obj.angle - task.goal_angle,
            goal_angle_tolerance=task.goal_angle_tolerance,
            start_grasp=tuple(map(float, g0)), final_grasp=tuple(map(float, ga)),
            planned_final_grasp=spec.final.grasp,
            grasp_error=float(np.linalg.norm(ga - np.asarray(spec.final.grasp))),
            goal_grasp_error=None if task.goal_grasp is None
            else float(np.linalg.norm(ga - np.asarray(task.goal_grasp))),
            in_hand_slip=tuple(map(float, ga - g0)),
            planned_in_hand_slip=tuple(map(float, np.asarray(spec.final.grasp)
                                           - np.asarray(spec.start.grasp))))

    def report(self, outcome: str, reason: str) -> ExecutionReport:
        mg, ms = self.worst()
        kw = self._final_fields()
        if len(self.send_times) > 2:
            iv = np.diff(np.asarray(self.send_times))
            kw.update(send_interval_p50=float(np.percentile(iv, 50)),
                      send_interval_p99=float(np.percentile(iv, 99)))
        rtf = getattr(self.driver, "realtime_factor", None)
        if isinstance(rtf, float) and math.isfinite(rtf):
            kw["realtime_factor"] = rtf
        rmt = getattr(self.driver, "motion_robot_time", None)
        if isinstance(rmt, float) and math.isfinite(rmt):
            kw["robot_motion_time"] = rmt
        return ExecutionReport(
            outcome=outcome, reason=reason, setpoints_sent=self.sent, setpoints_total=self.n,
            trajectory_duration=self.traj.duration, wall_time=time.perf_counter() - self.wall0,
            contacts=tuple(t.report() for _, t in sorted(self.trackers.items())),
            max_gap=mg, max_slip=ms, max_tracking_error=self.track_err if self.sent else None,
            plan_check=self.plan_check, **kw)

    def fault(self, exc: RobotError) -> RobotError:
        """Stop and release the robot; attach the partial report to ``exc``."""
        try:
            self.driver.stop()
        except RobotError:
            pass
        finally:
            try:
                self.driver.close()
            except RobotError:
                pass
        exc.report = self.report("fault", str(exc))  # type: ignore[attr-defined]
        return exc


def _stream(run: _Run, progress: Callable[[ExecutionProgress], None] | None,
            progress_every: int, stop_on_mode_broken: bool) -> None:
    """Send every setpoint (paced for real-time drivers), observing each state."""
    traj, driver, n = run.traj, run.driver, run.n
    paced = bool(getattr(driver, "realtime", False))
    t_origin = time.perf_counter()
    for k in range(n):
        if paced:
            wait_until(t_origin + float(traj.t[k]))
        sp = Setpoint(seq=k, t=float(traj.t[k]), p_world_gripper=tuple(traj.p[k]),
                      v_world_gripper=tuple(traj.v[k]))
        run.send_times.append(time.perf_counter())
        run.last = driver.send(sp)
        run.sent += 1
        run.observe(run.last)
        if progress is not None and (k % max(1, progress_every) == 0 or k == n - 1):
            mg, ms = run.worst()
            progress(ExecutionProgress(index=k, total=n, t=sp.t, state=run.last, max_gap=mg,
                                       max_slip=ms))
        if run.broken is not None and stop_on_mode_broken:
            break
    run.last = driver.stop()
    if run.last.seq == n - 1:
        run.observe(run.last)


def _inputs(plan, scenario) -> tuple[Plan | None, PlanSpec, Scenario]:
    """(the plan value if known, the executor's view of it, the scenario to run in)."""
    if isinstance(plan, PlanSpec):
        if scenario is None and plan.plan is None:
            raise PlanFormatError("no scenario given and the plan carries none")
        sc = plan.plan.scenario if scenario is None else as_scenario(scenario)
        return plan.plan, plan, sc
    if not isinstance(plan, Plan | Mapping) and hasattr(plan, "to_dict"):
        plan = plan.to_dict()
    value = plan if isinstance(plan, Plan) else plan_from_dict(plan)
    sc = value.scenario if scenario is None else as_scenario(scenario)
    return value, PlanSpec.from_plan(value), sc


def _refused(spec: PlanSpec, traj: Trajectory, exc: PlanRefused) -> PlanRefused:
    exc.report = ExecutionReport(  # type: ignore[attr-defined]
        outcome="refused", reason=str(exc), setpoints_sent=0, setpoints_total=len(traj),
        trajectory_duration=traj.duration, wall_time=0.0,
        planned_final_angle=spec.final.angle, planned_final_grasp=spec.final.grasp)
    return exc


def execute(
    plan: Mapping | Plan | PlanSpec,
    scenario: Mapping | Scenario | None,
    driver: Driver,
    *,
    check: bool = True,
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
    """Execute ``plan`` (the plan JSON dict, a :class:`~rrt_inhand.formats.plan.Plan`, or a
    :class:`PlanSpec`) in ``scenario`` (a scenario table or value; None: the plan's own) on
    ``driver``; returns an :class:`ExecutionReport` (outcomes in the module docstring).

    ``check`` (default True) runs the pre-flight check first (:func:`.check.check_plan`;
    :class:`~rrt_inhand.errors.PlanRefused` with ``err.report`` on failure, before the driver
    is connected); only deliberate probes of the robot (motions that are not plans) turn it
    off. The trajectory is ``trajectory`` or the plan time-parameterised at ``rate_hz`` (Hz)
    under ``max_speed`` (m/s) and ``max_accel`` (m/s^2). ``slip_tolerance``, ``gap_tolerance``
    and ``slide_tolerance`` (m; see the module docstring) define a broken mode. ``progress``
    is called every ``progress_every`` samples and at the end. Raises :class:`RobotError` on
    a fault (``err.report`` holds the partial report), :class:`PlanFormatError` /
    ``ScenarioError`` on bad inputs.
    """
    value, spec, sc = _inputs(plan, scenario)
    poses = spec.poses
    traj = trajectory or time_parameterise(
        np.asarray([p.gripper_world for p in poses]), rate_hz=rate_hz, max_speed=max_speed,
        max_accel=max_accel)
    if traj.waypoints.shape[0] != len(poses):
        raise ValueError(f"trajectory has {traj.waypoints.shape[0]} waypoints, the plan "
                         f"{len(poses)}")
    run = _Run(spec, sc, traj, driver, (gap_tolerance, slip_tolerance, slide_tolerance))
    if check:
        if value is None:
            raise PlanFormatError("cannot check a PlanSpec built without its plan "
                                  "(PlanSpec.from_plan keeps it)")
        try:
            run.plan_check = check_plan(value, sc).to_dict()
        except PlanRefused as exc:
            raise _refused(spec, traj, exc) from None
    start = StartPose(angle=spec.start.angle, grasp=spec.start.grasp,
                      gripper_world=spec.start.gripper_world)
    prepare = getattr(driver, "prepare", None)
    try:
        if callable(prepare):
            # A driver that runs the whole trajectory as one motion (franka) maps and checks
            # it before anything moves: its connect already moves (grasp, pre-load).
            prepare(traj)
        run.last = driver.connect(scenario_to_dict(sc), start)
        _check_limits(traj, driver)
    except RobotError as exc:
        raise run.fault(exc) from None
    try:
        _stream(run, progress, progress_every, stop_on_mode_broken)
    except RobotError as exc:
        raise run.fault(exc) from None
    finally:
        if run.last is not None and run.last.stopped:
            try:
                driver.close()
            except RobotError:
                pass
    fin = run.last if run.first_obs is not None else None
    return run.report(*judge(sc.task, fin, run.broken))
