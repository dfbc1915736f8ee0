"""Certification of a plan over the whole uncertainty box (issue 11, paper Sec. IV).

Two checks, both on the model (no simulator):

1. **Worst-case margin per step.** At each planned state the step's gripper direction is
   compared with the robust cone over the whole box (the sound cone, ``docs/robust-cones.md``):
   its margin there is a lower bound of the margin the direction has in the exact cone of
   every parameter point of the box. A step is certified when that margin is positive.
2. **Open-loop rollouts.** The plan's gripper motions (direction and length of every step) are
   replayed on the model with true parameters drawn from the box: its vertices, then ``draws``
   uniform points. The true state drifts from the planned one (a displaced grasp slips
   differently); at every step the direction must lie in the exact cone of the true model at
   the true state, i.e. the mode holds.

A plan is certified when every step has a positive worst-case margin and every rollout keeps
the mode at every step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from contact_modes import Cone, ContactMode, ModeError, intersect_arcs, motion_cone, wrap_angle
from contact_modes.cones import box_vertices
from contact_modes.geometry import rot
from contact_modes.kinematics import State, Step, arc_solver, solve_origin, step
from contact_modes.uncertainty import box_dims, scenario_at
from rrt_inhand.formats.plan import Plan
from rrt_inhand.planning.problem import PlanningProblem

__all__ = ["Certificate", "Rollout", "StepMargin", "certify", "harden", "rollout_points"]

HARDEN_SEED = 20240413  # the hardening draws differ from certify's default ones (seed 0)
# Random box points the hardening rolls out after the box vertices. None: on S1, S2,
# s2-goal-grasp (20 seeds), M1, s1-heavy and s3-edge-pivot-uncertain (27 plans) 50 draws gave
# the same plans as the vertices alone at about twice the time; `certify` (and `plan`'s own
# stamp) still judges every plan at random box points and the critical points.
HARDEN_DRAWS = 0


@dataclass(frozen=True)
class StepMargin:
    """Worst-case margin of step ``index`` (rad; negative: the direction leaves the robust
    cone by that much, ``-inf``: the robust cone is empty there)."""

    index: int
    angle: float
    margin: float

    @property
    def ok(self) -> bool:
        return self.margin > 0.0


@dataclass(frozen=True)
class Rollout:
    """One open-loop replay at box point ``z``: ``failed_step`` is the first step whose
    direction left the true cone (``None``: the mode held throughout), ``worst_margin`` the
    least margin (rad) of the directions in the true cones, ``final_angle`` the true final
    object angle (rad)."""

    z: tuple[float, ...]
    kind: str
    failed_step: int | None
    worst_margin: float
    final_angle: float
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.failed_step is None


@dataclass(frozen=True)
class Certificate:
    """The verdict and its evidence (angles in rad)."""

    steps: tuple[StepMargin, ...]
    rollouts: tuple[Rollout, ...]
    robust_method: str
    seed: int
    stats: dict = field(default_factory=dict, compare=False)

    @property
    def least_margin(self) -> float:
        return min(s.margin for s in self.steps)

    @property
    def certified(self) -> bool:
        return all(s.ok for s in self.steps) and all(r.ok for r in self.rollouts)

    def first_failure(self) -> str | None:
        """One line naming the first failing step and parameter point, or ``None``."""
        for s in self.steps:
            if not s.ok:
                what = ("the robust cone is empty" if s.margin == -math.inf else
                        f"its direction is {math.degrees(-s.margin):.3f} deg outside the "
                        "robust cone" if s.margin < 0 else "its direction is on the cone's edge")
                return f"step {s.index} at {math.degrees(s.angle):.3f} deg: {what}"
        for r in self.rollouts:
            if not r.ok:
                z = ", ".join(f"{v:+.3f}" for v in r.z)
                return (f"step {r.failed_step}: the mode breaks for the parameters at box point "
                        f"z = ({z}) ({r.kind}): {r.reason}")
        return None

    def to_dict(self) -> dict:
        return {
            "certified": self.certified,
            "robust_method": self.robust_method,
            "seed": self.seed,
            "least_margin_deg": math.degrees(self.least_margin)
            if math.isfinite(self.least_margin) else None,
            "first_failure": self.first_failure(),
            "steps": [{"index": s.index, "angle_deg": math.degrees(s.angle),
                       "worst_margin_deg": math.degrees(s.margin)
                       if math.isfinite(s.margin) else None, "ok": s.ok} for s in self.steps],
            "rollouts": {
                "count": len(self.rollouts),
                "failed": sum(not r.ok for r in self.rollouts),
                "least_margin_deg": math.degrees(min(r.worst_margin for r in self.rollouts))
                if self.rollouts else None,
                "failures": [{"z": list(r.z), "kind": r.kind, "step": r.failed_step,
                              "reason": r.reason} for r in self.rollouts if not r.ok][:20],
            },
        }


def _steps(plan: Plan) -> list[tuple[ContactMode, float, float, float, float]]:
    """Per step: mode, planned angle, direction theta (rad), length (m), rotation (rad)."""
    out = []
    flat = [(seg.mode, s) for seg in plan.segments for s in seg.steps]
    angles = [s.angle for _, s in flat] + [plan.final.angle]
    for k, (mode, s) in enumerate(flat):
        dx, dy = s.gripper_delta
        out.append((mode, s.angle, math.atan2(dy, dx), math.hypot(dx, dy),
                    abs(angles[k + 1] - angles[k])))
    return out


def _problem(plan: Plan, method: str | None) -> PlanningProblem:
    kw = {} if method is None else {"robust_method": method}
    return PlanningProblem(plan.scenario, robust=plan.robust, **kw)


def step_margins(plan: Plan, method: str | None = None) -> tuple[StepMargin, ...]:
    """Worst-case margin of every step's direction at its planned state (check 1): in the
    planning cone of the plan (the robust cone over the whole box for a robust plan)."""
    problem = _problem(plan, method)
    out = []
    for k, (seg_mode, s) in enumerate((seg.mode, s) for seg in plan.segments for s in seg.steps):
        cone = problem.cone(s.angle, s.grasp, seg_mode)
        out.append(StepMargin(k, s.angle, -math.inf if cone is None else cone.margin(s.theta)))
    return tuple(out)


def rollout(plan: Plan, z: np.ndarray, kind: str = "draw") -> Rollout:
    """Replay the plan's gripper motions open loop on the model at box point ``z`` (check 2)."""
    r = _Replay(plan, z)
    worst = math.inf
    zt = tuple(float(v) for v in z)
    for k, (seg_mode, _, theta, length, h_plan) in enumerate(_steps(plan)):
        cone = r.cone(seg_mode)
        if cone is None:
            return Rollout(zt, kind, k, -math.inf, r.state.angle, "the true cone is empty")
        m = cone.margin(theta)
        worst = min(worst, m)
        if m <= 0.0:
            return Rollout(zt, kind, k, worst, r.state.angle,
                           f"the direction is {math.degrees(-m):.3f} deg outside the true cone")
        try:
            r.advance(theta, length, h_plan)
        except ModeError as exc:
            return Rollout(zt, kind, k, 0.0, r.state.angle, str(exc))
    return Rollout(zt, kind, None, worst, r.state.angle)


def certify(plan: Plan, draws: int = 100, seed: int = 0, method: str | None = None,
            extra_points: np.ndarray | None = None) -> Certificate:
    """Certify ``plan`` (see the module docstring). ``draws`` uniform box points (seeded by
    ``seed``) follow the box vertices and ``extra_points`` (rows in ``[-1, 1]^D``, e.g. the
    worst-case points of the robust cone)."""
    if draws < 0:
        raise ValueError("draws must be >= 0")
    points = rollout_points(plan.scenario, draws, seed)
    if extra_points is not None and box_dims(plan.scenario):
        points[len(points) - draws:len(points) - draws] = [
            ("critical", z) for z in np.atleast_2d(extra_points)]
    rollouts = [rollout(plan, z, kind) for kind, z in points]
    return Certificate(step_margins(plan, method), tuple(rollouts),
                       _problem(plan, method).robust_method, seed)


def rollout_points(scn, draws: int, seed: int) -> list[tuple[str, np.ndarray]]:
    """The box points of the rollouts: the vertices, then ``draws`` uniform points."""
    d = box_dims(scn)
    if d == 0:
        return [("nominal", np.zeros(0))]
    rng = np.random.default_rng(seed)
    return ([("vertex", z) for z in box_vertices(d)]
            + [("draw", z) for z in rng.uniform(-1.0, 1.0, size=(draws, d))])


class _Replay:
    """One true model replaying gripper motions open loop (see :func:`rollout`)."""

    def __init__(self, plan: Plan, z: np.ndarray) -> None:
        self.true, off = scenario_at(plan.scenario, z)
        s0, mode = plan.start, plan.segments[0].mode
        grasp = (s0.grasp[0] + off[0], s0.grasp[1] + off[1])
        self.state = State(s0.angle, grasp, tuple(solve_origin(self.true, s0.angle, mode)), mode)

    def cone(self, mode: ContactMode) -> Cone | None:
        if mode.key != self.state.mode.key:
            st = self.state
            self.state = State(st.angle, st.grasp, st.origin, mode)
        return motion_cone(self.true, self.state.angle, self.state.grasp, self.state.mode)

    def advance(self, theta: float, length: float, h_plan: float) -> None:
        """Move the gripper by ``length`` (m) in direction ``theta``; :class:`ModeError` when
        the model cannot (the direction is on or outside its cone's edge)."""
        probe = step(self.true, self.state, theta, h_plan)
        moved = float(np.hypot(*probe.gripper_delta))
        h = h_plan * length / moved if moved > 0 else h_plan
        self.state = step(self.true, self.state, theta, h).end if abs(h - h_plan) > 1e-12 \
            else probe.end


def _common(arcs: list[Cone], shrink: list[float]) -> Cone | None:
    """The arc common to every arc shrunk by its margin (``None`` when there is none)."""
    lo = np.array([c.lo + m for c, m in zip(arcs, shrink, strict=True)])
    hi = np.array([c.hi - m for c, m in zip(arcs, shrink, strict=True)])
    if np.any(hi < lo):
        return None
    common = intersect_arcs(np.array([wrap_angle(x) for x in lo]),
                            np.array([wrap_angle(a) + (b - a) for a, b in zip(lo, hi, strict=True)]))
    return None if common is None else Cone(*common)


def _nearest(theta: float, c: Cone) -> float:
    """``theta`` when it lies in ``c``, else the nearer end of ``c``."""
    if c.contains(theta):
        return theta
    return c.lo if abs(wrap_angle(theta - c.lo)) <= abs(wrap_angle(theta - c.hi)) else c.hi


def _aim(scn, state: State, theta: float, common: Cone, least_slip: bool) -> float:
    """The direction of a hardened step inside ``common``: the least-slip one (the paper's
    objective, MECHANICS 8) or, for a task with a goal grasp, the planned one moved in."""
    if least_slip:
        dec = arc_solver(scn, state.angle, state.grasp[0], state.grasp[1],
                         state.mode).least_slip(common)
        if dec is not None:
            return dec.theta
    return _nearest(theta, common)


HardenProgress = Callable[[int, int, float], None]
"""``progress(steps_done, steps, slip_so_far m)``, called after every hardened step."""


def _direction(scn, state: State, theta: float, cone: Cone, true_cones: list[Cone], keep: float,
               true_margin: float, least_slip: bool) -> float | None:
    """The hardened direction of one step (see :func:`harden`), ``None`` when there is none.

    The least-slip (or nearest-planned) direction of the cone shrunk by ``keep`` and the true
    cones. When no direction keeps ``keep`` (a cone narrower than ``2 keep``, or true cones
    that leave only directions nearer an edge), the one nearest the cone's middle among those
    the true cones allow: the largest margin the step can have."""
    tm = [true_margin] * len(true_cones)
    bare = _common([cone, *true_cones], [0.0] + tm)
    if bare is None:
        return None
    common = None if 2.0 * keep >= cone.width else _common([cone, *true_cones], [keep] + tm)
    if common is None:
        return _nearest(cone.lo + 0.5 * cone.width, bare)
    return _aim(scn, state, theta, common, least_slip)


def harden(plan: Plan, draws: int = HARDEN_DRAWS, seed: int = HARDEN_SEED, true_margin: float =
           math.radians(0.05), method: str | None = None, rollouts: bool = True,
           margin: float | None = None, progress: HardenProgress | None = None) -> Plan | None:
    """A copy of ``plan`` whose every direction also keeps the mode open loop for the box
    vertices and ``draws`` random box points (with ``true_margin`` rad inside each true cone),
    staying inside the planning cone with the margin where possible; among those
    directions it takes the least-slip one (without a goal grasp) or the one nearest the
    planned direction (with one); in a planning cone narrower than twice the margin, the one
    nearest the cone's middle (its largest possible margin). The states
    are re-integrated on the model (same rotation increments, so the same angles). ``None``
    when no direction satisfies all of them at some step or a re-integrated state leaves the
    problem's valid set. With ``rollouts=False`` it only re-aims the plan into the planning
    cone (``method``, default the sound cone). ``margin`` (rad) is how far inside the planning
    cone's edges the directions stay (default: each step's margin in its stored cone).

    Without a goal grasp the result depends on the input plan only through its rotation
    increments: every direction is chosen anew at the re-integrated state."""
    problem = _problem(plan, method)
    replays = ([_Replay(plan, z) for _, z in rollout_points(plan.scenario, draws, seed)]
               if rollouts else [])
    least_slip = plan.scenario.task.goal_grasp is None
    scn = plan.scenario
    s0 = plan.start
    mode0 = plan.segments[0].mode
    state = State(s0.angle, s0.grasp, tuple(np.asarray(s0.gripper_world)
                                            - rot(s0.angle) @ np.asarray(s0.grasp)), mode0)
    out: list[tuple[Step, Cone]] = []
    flat = [(seg.mode, s) for seg in plan.segments for s in seg.steps]
    slip = 0.0
    for (seg_mode, ps), (_, _, theta, _, h) in zip(flat, _steps(plan), strict=True):
        if seg_mode.key != state.mode.key:
            state = State(state.angle, state.grasp, state.origin, seg_mode)
        cone = problem.cone(state.angle, state.grasp, state.mode)
        true_cones = [r.cone(seg_mode) for r in replays]
        if cone is None or any(c is None for c in true_cones):
            return None
        # the planner's margin (rad), else the step's own
        keep = max(0.0, ps.margin if margin is None else margin)
        new = _direction(scn, state, theta, cone, true_cones, keep, true_margin, least_slip)
        if new is None:
            return None
        st = step(scn, state, new, h, problem.integrator)
        if problem.invalid_reason(st.end) is not None:
            return None
        out.append((st, cone))
        length = float(np.hypot(*st.gripper_delta))
        try:
            for r in replays:
                r.advance(new, length, h)
        except ModeError:
            return None
        state = st.end
        if progress is not None:
            slip += st.slip
            progress(len(out), len(flat), slip)
    if not problem.at_goal(state):
        return None
    stats = {k: v for k, v in plan.stats.items()
             if k not in ("steps", "total_slip_m", "least_margin_deg")}
    stats["hardened"] = {"points": len(replays), "seed": seed,
                         "true_margin_deg": math.degrees(true_margin)}
    return Plan.from_steps(scn, plan.robust, out, stats)


PLAN_DRAWS = 32  # random box points `plan` rolls out (after the vertices) for stats.certified


def stamp(plan: Plan, draws: int = PLAN_DRAWS, seed: int = 0) -> Certificate:
    """Certify ``plan`` and record the verdict in ``plan.stats``: ``certified``,
    ``worst_case_margin_deg`` (the least worst-case margin of its steps) and
    ``certify_rollouts`` (how many box points were rolled out)."""
    cert = certify(plan, draws=draws, seed=seed)
    plan.stats["certified"] = cert.certified
    plan.stats["worst_case_margin_deg"] = (math.degrees(cert.least_margin)
                                           if math.isfinite(cert.least_margin) else None)
    plan.stats["certify_rollouts"] = len(cert.rollouts)
    return cert
