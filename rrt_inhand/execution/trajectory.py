"""Time parameterisation: a plan's gripper waypoints -> a trajectory sampled at a fixed rate.

The path is the polyline through the waypoints (the ``gripper_world`` of every plan step, then
the final one; world frame, m). Along it the speed follows a segment-wise trapezoidal profile
under a speed limit ``max_speed`` (m/s) and an acceleration limit ``max_accel`` (m/s^2):

- the gripper starts and ends at rest;
- at a waypoint where the path turns by ``theta`` the speed is capped so that the velocity
  vector's jump across the corner, ``2 v sin(theta / 2)``, uses at most ``corner_share`` of the
  velocity change one sample may have (``max_accel / rate_hz``); the profile itself accelerates
  with ``(1 - corner_share) * max_accel``, so the sampled velocity never changes by more than
  ``max_accel / rate_hz`` between samples;
- every segment takes at least two sample periods (its speed is capped at ``L rate_hz / 2``);
- samples lie exactly on the polyline, so the trajectory passes through every waypoint (the
  chord between two samples straddling a corner cuts it by less than ``max_accel / rate_hz^2``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from rrt_inhand.execution.inputs import PlanSpec

__all__ = ["Trajectory", "plan_waypoints", "time_parameterise", "trajectory_from_plan"]

_ZERO_LENGTH = 1e-12  # m; shorter segments are merged (repeated waypoints)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A gripper trajectory sampled at ``rate_hz``.

    ``t`` (N,) s from 0, uniform steps ``1 / rate_hz``; ``p_world_gripper`` (N, 2) m;
    ``v_world_gripper`` (N, 2) m/s; ``waypoints`` (M, 2) m; ``waypoint_times`` (M,) s, when the
    path passes each waypoint; ``waypoint_index`` (N,) int, the index of the waypoint segment a
    sample lies on (``k`` means between waypoint ``k`` and ``k + 1``; ``M - 1`` after the end).
    """

    t: np.ndarray
    p_world_gripper: np.ndarray
    v_world_gripper: np.ndarray
    waypoints: np.ndarray
    waypoint_times: np.ndarray
    waypoint_index: np.ndarray
    rate_hz: float
    max_speed: float
    max_accel: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        if self.t.ndim != 1 or n < 1:
            raise ValueError("Trajectory.t must be a non-empty 1-D array")
        if self.p_world_gripper.shape != (n, 2) or self.v_world_gripper.shape != (n, 2):
            raise ValueError("Trajectory.p_world_gripper and v_world_gripper must be (N, 2)")
        if self.waypoints.ndim != 2 or self.waypoints.shape[1] != 2:
            raise ValueError("Trajectory.waypoints must be (M, 2)")
        if self.waypoint_times.shape != (self.waypoints.shape[0],):
            raise ValueError("Trajectory.waypoint_times must be (M,)")
        if self.waypoint_index.shape != (n,):
            raise ValueError("Trajectory.waypoint_index must be (N,)")
        if not (self.rate_hz > 0 and self.max_speed > 0 and self.max_accel > 0):
            raise ValueError("rate_hz, max_speed and max_accel must be positive")
        for name in ("t", "p_world_gripper", "v_world_gripper", "waypoints", "waypoint_times",
                     "waypoint_index"):
            getattr(self, name).setflags(write=False)

    @property
    def p(self) -> np.ndarray:
        """Alias of ``p_world_gripper`` (N, 2), m."""
        return self.p_world_gripper

    @property
    def v(self) -> np.ndarray:
        """Alias of ``v_world_gripper`` (N, 2), m/s."""
        return self.v_world_gripper

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate_hz

    @property
    def duration(self) -> float:
        """Time of the last sample, s."""
        return float(self.t[-1])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def peak_speed(self) -> float:
        """Largest sampled speed, m/s."""
        return float(np.max(np.linalg.norm(self.v_world_gripper, axis=1)))

    def peak_accel(self) -> float:
        """Largest velocity change between consecutive samples divided by the period, m/s^2."""
        if len(self) < 2:
            return 0.0
        dv = np.diff(self.v_world_gripper, axis=0)
        return float(np.max(np.linalg.norm(dv, axis=1)) * self.rate_hz)


def plan_waypoints(plan: Mapping | PlanSpec) -> np.ndarray:
    """Waypoints of a plan: every step's ``gripper_world``, then ``final``'s (M, 2) m.

    ``plan`` is the plan JSON dict (or a parsed :class:`PlanSpec`); a malformed plan raises
    :class:`PlanFormatError`.
    """
    spec = plan if isinstance(plan, PlanSpec) else PlanSpec.from_dict(plan)
    return np.asarray([pose.gripper_world for pose in spec.poses], dtype=float)


def trajectory_from_plan(
    plan: Mapping | PlanSpec,
    *,
    rate_hz: float = 250.0,
    max_speed: float = 0.01,
    max_accel: float = 0.1,
    corner_share: float = 0.25,
) -> Trajectory:
    """:func:`time_parameterise` applied to :func:`plan_waypoints` of ``plan``."""
    return time_parameterise(plan_waypoints(plan), rate_hz=rate_hz, max_speed=max_speed,
                             max_accel=max_accel, corner_share=corner_share)


def time_parameterise(  # noqa: C901 - to split
    waypoints: np.ndarray,
    *,
    rate_hz: float = 250.0,
    max_speed: float = 0.01,
    max_accel: float = 0.1,
    corner_share: float = 0.25,
) -> Trajectory:
    """Sample the polyline through ``waypoints`` (M, 2) m at ``rate_hz`` under the limits.

    Returns a :class:`Trajectory` with ``|v| <= max_speed``, ``|v[k+1] - v[k]| <= max_accel /
    rate_hz``, ``|p[k+1] - p[k]| <= max_speed / rate_hz``, starting and ending at rest at the
    first and last waypoint. See the module docstring for the profile.
    """
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 2 or wp.shape[0] < 1:
        raise ValueError(f"waypoints must be (M, 2) with M >= 1, got shape {wp.shape}")
    if not np.all(np.isfinite(wp)):
        raise ValueError("waypoints must be finite")
    if not (rate_hz > 0 and max_speed > 0 and max_accel > 0):
        raise ValueError("rate_hz, max_speed and max_accel must be positive")
    if not 0.0 < corner_share < 1.0:
        raise ValueError(f"corner_share must lie in (0, 1), got {corner_share}")
    dt = 1.0 / rate_hz
    a = (1.0 - corner_share) * max_accel
    dv_corner = corner_share * max_accel * dt

    # Distinct path vertices (merge zero-length segments); map each waypoint to one.
    keep = [0]
    for i in range(1, wp.shape[0]):
        if np.linalg.norm(wp[i] - wp[keep[-1]]) > _ZERO_LENGTH:
            keep.append(i)
    verts = wp[keep]
    vert_of_wp = np.searchsorted(np.asarray(keep), np.arange(wp.shape[0]), side="right") - 1
    nseg = verts.shape[0] - 1
    if nseg == 0:
        return _build(np.zeros(1), np.repeat(verts[:1], 1, axis=0), np.zeros((1, 2)), wp,
                      np.zeros(wp.shape[0]), np.full(1, wp.shape[0] - 1), rate_hz, max_speed,
                      max_accel)
    d = np.diff(verts, axis=0)
    length = np.linalg.norm(d, axis=1)
    u = d / length[:, None]
    s_vert = np.concatenate([[0.0], np.cumsum(length)])

    # Each segment takes at least two sample periods, so one sample interval never straddles
    # two corners (the corner rule bounds the velocity jump of one corner).
    seg_vmax = np.minimum(max_speed, 0.5 * length * rate_hz)
    # Speed caps at the vertices: rest at both ends, corner rule inside.
    cap = np.full(nseg + 1, max_speed)
    cap[1:] = np.minimum(cap[1:], seg_vmax)
    cap[:-1] = np.minimum(cap[:-1], seg_vmax)
    cap[0] = cap[-1] = 0.0
    for i in range(1, nseg):
        c = float(np.clip(np.dot(u[i - 1], u[i]), -1.0, 1.0))
        jump = 2.0 * math.sin(0.5 * math.acos(c))  # |u_i - u_{i-1}|
        if jump > 1e-15:
            cap[i] = min(cap[i], dv_corner / jump)
    # Forward / backward passes: reachable vertex speeds under the acceleration a.
    vv = cap.copy()
    for i in range(nseg):
        vv[i + 1] = min(vv[i + 1], math.sqrt(vv[i] ** 2 + 2.0 * a * length[i]))
    for i in range(nseg - 1, -1, -1):
        vv[i] = min(vv[i], math.sqrt(vv[i + 1] ** 2 + 2.0 * a * length[i]))

    # Per segment trapezoid (or triangle): entry u0, exit u1, peak vp.
    seg_t0 = np.zeros(nseg + 1)
    profiles = []
    for i in range(nseg):
        v0, v1, L = vv[i], vv[i + 1], length[i]
        vp = min(seg_vmax[i], math.sqrt(max(0.5 * (2.0 * a * L + v0 * v0 + v1 * v1), 0.0)))
        vp = max(vp, v0, v1)
        d_acc = (vp * vp - v0 * v0) / (2.0 * a)
        d_dec = (vp * vp - v1 * v1) / (2.0 * a)
        d_cru = max(L - d_acc - d_dec, 0.0)
        t_acc = (vp - v0) / a
        t_dec = (vp - v1) / a
        t_cru = d_cru / vp if vp > 0 else 0.0
        profiles.append((v0, vp, v1, d_acc, d_cru, t_acc, t_cru, t_dec, L))
        seg_t0[i + 1] = seg_t0[i] + t_acc + t_cru + t_dec
    total = float(seg_t0[-1])

    n = int(math.ceil(total * rate_hz - 1e-9)) + 1
    t = np.arange(n) * dt
    s = np.empty(n)
    sdot = np.empty(n)
    seg = np.minimum(np.searchsorted(seg_t0, t, side="right") - 1, nseg - 1)
    for k in range(n):
        i = int(seg[k])
        v0, vp, v1, d_acc, d_cru, t_acc, t_cru, t_dec, L = profiles[i]
        tau = min(t[k] - seg_t0[i], t_acc + t_cru + t_dec)
        if tau <= t_acc:
            ds, sp = v0 * tau + 0.5 * a * tau * tau, v0 + a * tau
        elif tau <= t_acc + t_cru:
            ds, sp = d_acc + vp * (tau - t_acc), vp
        else:
            tt = tau - t_acc - t_cru
            ds, sp = d_acc + d_cru + vp * tt - 0.5 * a * tt * tt, max(vp - a * tt, v1)
        s[k] = s_vert[i] + min(max(ds, 0.0), L)
        sdot[k] = sp
    s[-1], sdot[-1] = s_vert[-1], 0.0
    seg_of_sample = np.minimum(np.searchsorted(s_vert, s, side="right") - 1, nseg - 1)
    p = verts[seg_of_sample] + (s - s_vert[seg_of_sample])[:, None] * u[seg_of_sample]
    v = sdot[:, None] * u[seg]
    v[-1] = 0.0

    # Waypoint bookkeeping.
    vert_t = seg_t0
    wp_times = vert_t[vert_of_wp]
    # Sample k lies on waypoint segment j: the last waypoint whose time is <= t_k.
    wp_index = np.searchsorted(wp_times, t + 1e-12, side="right") - 1
    wp_index = np.clip(wp_index, 0, wp.shape[0] - 1)
    wp_index[-1] = wp.shape[0] - 1
    return _build(t, p, v, wp, wp_times, wp_index, rate_hz, max_speed, max_accel,
                  duration_exact=total)


def _build(t, p, v, wp, wp_times, wp_index, rate_hz, max_speed, max_accel, duration_exact=0.0):
    return Trajectory(t=np.asarray(t, float), p_world_gripper=np.asarray(p, float),
                      v_world_gripper=np.asarray(v, float), waypoints=np.asarray(wp, float),
                      waypoint_times=np.asarray(wp_times, float),
                      waypoint_index=np.asarray(wp_index, int), rate_hz=float(rate_hz),
                      max_speed=float(max_speed), max_accel=float(max_accel),
                      meta={"duration_exact": float(duration_exact)})
