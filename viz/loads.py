"""What the mechanics predicts at each step of a plan: the two cones and the loads on the object.

Per step (the state at its start, its contact mode and its gripper direction ``theta``):

- the nominal motion cone (:func:`contact_modes.motion_cone`) and the robust one: the plan's own
  planning cone when the plan is robust, else the vertex-rule robust cone when the scenario
  declares uncertainty (:func:`contact_modes.robust_motion_cone`), else none;
- the loads (MECHANICS.md sections 3-6): the arc point of the nominal WS-LS arc whose gripper
  direction is ``theta`` (:meth:`contact_modes.kinematics.ArcSolver.decompose`) gives the ray
  multipliers ``t`` (N) and the load ``W = G + t1 w1 + t2 w2``; the environment's contact
  forces are ``t_k f_k`` with ``f_k`` the force ray directions (``n +- mu t`` of a sticking
  contact both act at its point; two sliding contacts get one ray each; a single sliding contact
  ``s* f_1``), and gravity ``G = (0, -m g)`` acts at the CoM.

All forces in N in the world frame, points in m in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contact_modes import Cone, ContactModesError, motion_cone, robust_motion_cone
from contact_modes import _kernel as K
from contact_modes.geometry import rot
from contact_modes.kinematics import ArcSolver
from contact_modes.modes import CornerContact, VertexContact

__all__ = ["StepLoads", "step_loads"]

from contact_modes.constants import GRAVITY as G_ACC


@dataclass(frozen=True, eq=False)
class StepLoads:
    """Cones and loads at one plan step.

    ``nominal`` and ``robust`` (rad, ``Cone`` or None); ``W`` (3,) the load on the limit
    surface (N, N, N m about the grasp centre; None when the direction has no arc point);
    ``contact_points`` (k, 2) m and ``contact_forces`` (k, 2) N, world frame, the environment's
    force on the object at each contact of the mode; ``com`` (2,) m and ``gravity`` (2,) N.
    """

    nominal: Cone | None
    robust: Cone | None
    W: np.ndarray | None
    contact_points: np.ndarray
    contact_forces: np.ndarray
    com: np.ndarray
    gravity: np.ndarray

    def __post_init__(self) -> None:
        if self.contact_points.shape != self.contact_forces.shape or (
                self.contact_points.ndim != 2 or self.contact_points.shape[1] != 2):
            raise ValueError("StepLoads: contact_points and contact_forces must both be (k, 2)")
        if self.com.shape != (2,) or self.gravity.shape != (2,):
            raise ValueError("StepLoads: com and gravity must be (2,)")


def _contact_point_world(scn, c, angle: float, origin: np.ndarray) -> np.ndarray:
    if isinstance(c, VertexContact):
        return origin + rot(angle) @ np.asarray(scn.object.vertices[c.vertex], dtype=float)
    assert isinstance(c, CornerContact)
    return np.asarray(scn.corner(c.corner).point, dtype=float)


def _forces(sol: ArcSolver, theta: float) -> tuple[np.ndarray, np.ndarray] | None:
    """``(W, forces (k, 2))`` at direction ``theta``; None when it has no arc point."""
    try:
        dec = sol.decompose(theta)
    except ContactModesError:
        return None
    f1, f2 = sol.L[1, :2], sol.L[2, :2]
    t1, t2 = float(dec.t[0]), float(dec.t[1])
    if sol.kind == K.KIND_STICK:
        forces = np.array([t1 * f1 + t2 * f2])
    elif sol.kind == K.KIND_SLIDE2:
        forces = np.array([t1 * f1, t2 * f2])
    else:  # one sliding contact: W* = G + s* w1
        forces = np.array([t1 * f1])
    return np.asarray(dec.W, dtype=float), forces


def step_loads(scn, mode, angle: float, grasp, origin, theta: float,
               planning_cone: tuple[float, float] | None = None,
               planning_is_robust: bool = True) -> StepLoads:
    """Cones and loads at a state: object ``angle`` (rad), ``grasp`` (m, object frame), object
    frame ``origin`` in the world (m), contact ``mode``, gripper direction ``theta`` (rad).

    ``planning_cone`` (rad ``[lo, hi]``) is the plan's stored cone; with
    ``planning_is_robust`` it is shown as the robust cone, otherwise the robust cone is computed
    (vertex rule) when the scenario is uncertain.
    """
    g = (float(grasp[0]), float(grasp[1]))
    o = np.asarray(origin, dtype=float)
    nominal = motion_cone(scn, angle, g, mode)
    robust = None
    if planning_cone is not None and planning_is_robust:
        robust = Cone(float(planning_cone[0]), float(planning_cone[1]))
    elif scn.is_uncertain:
        robust = robust_motion_cone(scn, angle, g, mode)
    com = o + rot(angle) @ np.asarray(scn.object.com, dtype=float)
    gravity = np.array([0.0, -scn.object.mass * G_ACC])
    points = np.array([_contact_point_world(scn, c, angle, o) for c in mode.contacts]
                      ).reshape(-1, 2)
    sol = ArcSolver(scn, angle, g, mode)
    res = _forces(sol, theta) if sol.status == K.OK else None
    if res is None:
        return StepLoads(nominal, robust, None, np.zeros((0, 2)), np.zeros((0, 2)), com, gravity)
    W, forces = res
    if sol.kind == K.KIND_STICK:
        points = points[:1]
    return StepLoads(nominal, robust, W, points[:len(forces)], forces, com, gravity)


def angle_of(v: np.ndarray) -> float:
    """Direction (rad) of a planar vector."""
    return math.atan2(float(v[1]), float(v[0]))
