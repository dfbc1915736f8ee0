"""The executor's pre-flight check: a plan must agree with itself and with its scenario.

Before anything is sent to a robot, :func:`check_plan` walks the plan step by step with the
mechanics of :mod:`contact_modes` and refuses it (:class:`~rrt_inhand.errors.PlanRefused`,
naming the step and what is wrong) unless, at every step ``k`` (state = angle, grasp and the
object pose ``p_world_obj = gripper_world - R(angle) grasp`` in the segment's contact mode):

1. **contacts and penetration** -- every contact of the mode touches: a vertex lies on its
   surface and a corner on its face (within :data:`TOL_CONTACT`, the corner between the face's
   ends), and no other object vertex is inside a surface, nor another corner inside the object,
   by more than :data:`TOL_PENETRATION` (the planners' own ``penetration_tol``);
2. **cone** -- the direction of ``gripper_delta`` lies (within :data:`TOL_CONE`) in the motion
   cone recomputed at the state: :func:`contact_modes.robust_motion_cone` (its default method)
   when the plan says ``robust``, :func:`contact_modes.motion_cone` otherwise; and in the
   step's stored ``cone``;
3. **forward kinematics** -- :func:`contact_modes.kinematics.step` from the state with that
   direction and the plan's rotation increment (the next angle minus this one, which must turn
   the mode's way), with the planners' integrator (``"rk2"``), reproduces the step's
   ``gripper_delta``, the next grasp and the next ``gripper_world`` within :data:`TOL_FK`
   (the next pose may also be the integrated one moved onto its contacts, as the multi-mode
   planners store it: :func:`contact_modes.guards.project_state`);
4. **running sum** -- ``gripper_world[k+1] - gripper_world[k]`` equals ``gripper_delta[k]``
   within :data:`TOL_SUM_REL` times the plan's path length plus the integrator's own gap at
   that step (its gripper rate and its pose are two approximations of the same motion: the
   check recomputes the gap; 0.16 um per 1 deg RK2 step on S1, up to 17 um where RK2 falls
   back to an Euler step, on greedy and edge-pivot plans).

The final pose is checked like a state (1.). Multi-mode plans pass: a segment's first state is
checked in its own mode and the step before it in the previous one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contact_modes import (
    Cone,
    ContactMode,
    CornerContact,
    ModeError,
    Scenario,
    VertexContact,
    motion_cone,
    robust_motion_cone,
)
from contact_modes.errors import ContactModesError
from contact_modes.geometry import point_in_polygon, rot
from contact_modes.guards import project_state
from contact_modes.kinematics import State, Step, step
from rrt_inhand.errors import PlanRefused
from rrt_inhand.formats.plan import Plan, PlanPoint, PlanStep

__all__ = [
    "INTEGRATOR",
    "TOL_CONE",
    "TOL_CONTACT",
    "TOL_FK",
    "TOL_PENETRATION",
    "TOL_SUM_REL",
    "PlanCheck",
    "check_plan",
]

INTEGRATOR = "rk2"  # what rrt_inhand.planning integrates with (PlanningProblem.integrator)
TOL_SUM_REL = 1e-9  # m of running-sum error per m of path (beyond the integrator's own gap)
TOL_CONE = 1e-6  # rad a direction may lie outside its cone (greedy plans sit on an edge)
TOL_FK = 1e-6  # m: forward kinematics vs the plan (grasp, gripper position, gripper_delta)
TOL_CONTACT = 1e-6  # m: a mode's contact off its surface or face
TOL_PENETRATION = 1e-4  # m: another vertex inside a surface (the planners' penetration_tol)


@dataclass(frozen=True)
class PlanCheck:
    """What the check measured on an accepted plan. Lengths m, angles rad.

    ``cone`` names the cone the directions were checked in ("robust" or "nominal");
    ``min_margin`` is the least distance of a direction inside it (negative: outside by at most
    :data:`TOL_CONE`); ``max_fk_error`` the largest forward-kinematics mismatch;
    ``max_sum_error`` the largest ``|gripper_world[k] + gripper_delta[k] - gripper_world[k+1]|``
    and ``max_integrator_gap`` the largest of the integrator's own gaps allowed for it.
    """

    steps: int
    path_length: float
    cone: str
    min_margin: float
    max_fk_error: float
    max_sum_error: float
    max_integrator_gap: float
    max_contact_gap: float

    def __post_init__(self) -> None:
        if self.steps < 1 or self.cone not in ("robust", "nominal"):
            raise ValueError(f"invalid PlanCheck {self!r}")

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class _Where:
    """A step's place in the plan, for the messages."""

    segment: int
    index: int
    k: int
    n: int
    angle: float

    def __str__(self) -> str:
        return (f"segments[{self.segment}].steps[{self.index}] (step {self.k} of {self.n}, "
                f"{math.degrees(self.angle):.3f} deg)")


def _refuse(where: _Where | str, what: str) -> PlanRefused:
    return PlanRefused(f"plan refused: {where}: {what}; nothing was sent to the robot")


def _mm(x: float) -> str:
    return f"{x * 1e3:.4g} mm"


def state_of(scn: Scenario, p: PlanStep | PlanPoint, mode: ContactMode) -> State:
    """The kinematic state of a planned point in ``mode``: the object origin from
    ``gripper_world`` and the grasp, each corner contact's ``along`` from the corner's position
    on its face."""
    R = rot(p.angle)
    o = np.asarray(p.gripper_world) - R @ np.asarray(p.grasp)
    contacts = []
    for c in mode.contacts:
        if isinstance(c, CornerContact):
            a, u, _ = scn.object.face(c.face)
            along = float((R.T @ (np.asarray(scn.corner(c.corner).point) - o) - a) @ u)
            c = CornerContact(c.corner, c.face, along, c.slide)
        contacts.append(c)
    return State(float(p.angle), (float(p.grasp[0]), float(p.grasp[1])),
                 (float(o[0]), float(o[1])), ContactMode(mode.rotation, tuple(contacts)))


def _contact_gap(scn: Scenario, state: State, c) -> tuple[float, str]:
    """(gap m, >0 apart, <0 inside; label) of one contact of the mode."""
    if isinstance(c, VertexContact):
        srf = scn.surface(c.surface)
        v = state.vertices_world(scn)[c.vertex]
        return float(srf.signed_distance(v)), f"vertex {c.vertex} on {c.surface}"
    R = rot(state.angle)
    a, u, length = scn.object.face(c.face)
    ru = R @ u
    n_out = np.array([ru[1], -ru[0]])  # outward normal of a CCW polygon's face
    d = np.asarray(scn.corner(c.corner).point) - (np.asarray(state.origin) + R @ a)
    label = f"corner {c.corner} on face {c.face}"
    if not -TOL_CONTACT <= c.along <= length + TOL_CONTACT:
        raise ValueError(f"{label} is {_mm(c.along)} along a face {_mm(length)} long "
                         "(off the face)")
    return float(n_out @ d), label


def _check_contacts(scn: Scenario, state: State, where: _Where | str) -> float:
    """Check 1 (module docstring); returns the largest |gap| of the mode's contacts (m)."""
    worst = 0.0
    own = set()
    for c in state.mode.contacts:
        try:
            gap, label = _contact_gap(scn, state, c)
        except ValueError as exc:
            raise _refuse(where, str(exc)) from None
        if gap < -TOL_CONTACT:
            raise _refuse(where, f"{label} penetrates by {_mm(-gap)} (the mode has it touching; "
                          f"tolerance {_mm(TOL_CONTACT)})")
        if gap > TOL_CONTACT:
            raise _refuse(where, f"{label} is {_mm(gap)} apart although the mode has it "
                          f"touching (tolerance {_mm(TOL_CONTACT)})")
        worst = max(worst, abs(gap))
        own.add(c.key)
    pts = state.vertices_world(scn)
    for srf in scn.surfaces:
        d = srf.signed_distance(pts)
        for i in np.nonzero(d < -TOL_PENETRATION)[0]:
            if VertexContact(int(i), srf.name, 0).key not in own:
                raise _refuse(where, f"vertex {int(i)} penetrates {srf.name} by {_mm(-d[i])} "
                              f"(tolerance {_mm(TOL_PENETRATION)})")
    touching = {c.corner for c in state.mode.contacts if isinstance(c, CornerContact)}
    for cn in scn.corners:
        if cn.name not in touching and _inside_depth(pts, cn.point) > TOL_PENETRATION:
            raise _refuse(where, f"corner {cn.name} is {_mm(_inside_depth(pts, cn.point))} "
                          f"inside the object (tolerance {_mm(TOL_PENETRATION)})")
    return worst


def _inside_depth(poly: np.ndarray, p) -> float:
    """How deep (m) point ``p`` lies inside the convex polygon ``poly`` (0 outside)."""
    p = np.asarray(p, dtype=float)
    if not point_in_polygon(p, poly):
        return 0.0
    e = np.roll(poly, -1, axis=0) - poly
    n = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.linalg.norm(e, axis=1)[:, None]
    return float(np.min(-np.sum((p - poly) * n, axis=1)))


def _check_cone(scn: Scenario, st: PlanStep, state: State, robust: bool,
                where: _Where) -> float:
    """Check 2; returns the direction's margin (rad) in the recomputed cone."""
    theta = st.theta
    kind = "robust" if robust else "nominal"
    cone = (robust_motion_cone(scn, state.angle, state.grasp, state.mode) if robust
            else motion_cone(scn, state.angle, state.grasp, state.mode))
    if cone is None:
        raise _refuse(where, f"the {kind} motion cone is empty at this state (the plan moves "
                      f"the gripper towards {math.degrees(theta):.3f} deg)")
    margin = cone.margin(theta)
    if margin < -TOL_CONE:
        lo, hi = cone.degrees()
        raise _refuse(where, f"direction {math.degrees(theta):.3f} deg is outside the {kind} "
                      f"motion cone [{lo:.3f}, {hi:.3f}] deg at this state, by "
                      f"{math.degrees(-margin):.3f} deg")
    stored = Cone(*st.cone)
    if stored.margin(theta) < -TOL_CONE:
        lo, hi = stored.degrees()
        raise _refuse(where, f"direction {math.degrees(theta):.3f} deg is outside the step's "
                      f"stored cone [{lo:.3f}, {hi:.3f}] deg, by "
                      f"{math.degrees(-stored.margin(theta)):.3f} deg")
    return margin


def _forward(scn: Scenario, st: PlanStep, state: State, nxt: PlanStep | PlanPoint,
             where: _Where) -> Step:
    """Forward kinematics of one step (check 3's integration)."""
    h = state.mode.omega * (nxt.angle - st.angle)
    if not h > 0:
        raise _refuse(where, f"the next angle {math.degrees(nxt.angle):.4f} deg does not turn "
                      f"{state.mode.rotation} as the mode does")
    try:
        return step(scn, state, st.theta, h, INTEGRATOR)
    except ModeError as exc:
        raise _refuse(where, f"the mechanics cannot take this step ({exc})") from None


def _check_step(scn: Scenario, st: PlanStep, fk: Step, nxt: PlanStep | PlanPoint,
                tol_sum: float, where: _Where) -> tuple[float, float, float]:
    """Checks 4 then 3 of one step; returns (fk error, sum error, integrator gap) in m."""
    gw0, gw1 = np.asarray(st.gripper_world), np.asarray(nxt.gripper_world)
    ends = (fk.end, project_state(scn, fk.end))
    e_gw = min(float(np.linalg.norm(e.gripper - gw1)) for e in ends)
    end = min(ends, key=lambda e: float(np.linalg.norm(e.gripper - gw1)))
    gap = float(np.linalg.norm(end.gripper - gw0 - fk.gripper_delta))
    e_sum = float(np.linalg.norm(gw0 + np.asarray(st.gripper_delta) - gw1))
    if e_sum > gap + tol_sum:
        raise _refuse(where, f"gripper_world + gripper_delta is {_mm(e_sum)} from the next "
                      f"step's gripper_world (not the running sum; allowed {tol_sum:.3g} m "
                      f"plus the integrator's own {gap:.3g} m)")
    e_delta = float(np.linalg.norm(fk.gripper_delta - np.asarray(st.gripper_delta)))
    e_grasp = float(np.linalg.norm(np.asarray(end.grasp) - np.asarray(nxt.grasp)))
    for what, err in (("gripper_delta", e_delta), ("next grasp", e_grasp),
                      ("next gripper_world", e_gw)):
        if err > TOL_FK:
            raise _refuse(where, f"forward kinematics ({INTEGRATOR}) from this state gives a "
                          f"{what} {_mm(err)} from the plan's (tolerance {_mm(TOL_FK)})")
    return max(e_delta, e_grasp, e_gw), e_sum, gap


def check_plan(plan: Plan, scenario: Scenario | None = None) -> PlanCheck:
    """Check ``plan`` against itself and ``scenario`` (None: the plan's own) as the module
    docstring says; raises :class:`~rrt_inhand.errors.PlanRefused` naming the first step at
    fault, else returns what it measured."""
    scn = plan.scenario if scenario is None else scenario
    for i, seg in enumerate(plan.segments):
        try:
            scn.check_mode(seg.mode, f"segments[{i}].mode")
        except ContactModesError as exc:
            raise _refuse(f"segments[{i}]", f"its mode does not fit the scenario ({exc})") from None
    flat = [(i, j, seg.mode, st) for i, seg in enumerate(plan.segments)
            for j, st in enumerate(seg.steps)]
    points = [st for *_, st in flat] + [plan.final]
    length = float(sum(math.hypot(*st.gripper_delta) for *_, st in flat))
    tol_sum = TOL_SUM_REL * length
    margin, fk_err, sum_err, gap_max, contact = math.inf, 0.0, 0.0, 0.0, 0.0
    for k, (i, j, mode, st) in enumerate(flat):
        where = _Where(i, j, k, len(flat), st.angle)
        state = state_of(scn, st, mode)
        contact = max(contact, _check_contacts(scn, state, where))
        margin = min(margin, _check_cone(scn, st, state, plan.robust, where))
        fk = _forward(scn, st, state, points[k + 1], where)
        e_fk, e_sum, gap = _check_step(scn, st, fk, points[k + 1], tol_sum, where)
        fk_err, sum_err, gap_max = max(fk_err, e_fk), max(sum_err, e_sum), max(gap_max, gap)
    final = state_of(scn, plan.final, plan.segments[-1].mode)
    contact = max(contact, _check_contacts(scn, final, "final"))
    return PlanCheck(steps=len(flat), path_length=length,
                     cone="robust" if plan.robust else "nominal", min_margin=float(margin),
                     max_fk_error=fk_err, max_sum_error=sum_err, max_integrator_gap=gap_max,
                     max_contact_gap=contact)
