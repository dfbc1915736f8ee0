"""The timing law of a plan's gripper path: waypoints -> a trajectory sampled at a fixed rate.

This is the one time base of the project: the executor streams this trajectory, the CSV
waypoint table (:meth:`rrt_inhand.formats.plan.Plan.save_csv`) gives its waypoint times and the
animation of a plan page (:mod:`viz.plan`) plays on them. The default limits are the
executor's (:mod:`rrt_inhand.formats.limits`, re-exported here).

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
  chord between two samples straddling a corner cuts it by less than ``max_accel / rate_hz^2``);
- the last waypoint's time is the last sample's (the first sample at the end of the path), so
  ``waypoint_times[-1] == duration``: the table, the animation and the executor end together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rrt_inhand.formats.limits import (
    DEFAULT_CORNER_SHARE,
    DEFAULT_MAX_ACCEL,
    DEFAULT_MAX_SPEED,
    DEFAULT_RATE_HZ,
)

__all__ = [
    "DEFAULT_CORNER_SHARE",
    "DEFAULT_MAX_ACCEL",
    "DEFAULT_MAX_SPEED",
    "DEFAULT_RATE_HZ",
    "Trajectory",
    "time_parameterise",
]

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
        """Time of the last sample, s (also the last waypoint's time)."""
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


def _check_inputs(waypoints, rate_hz: float, max_speed: float, max_accel: float,
                  corner_share: float) -> np.ndarray:
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 2 or wp.shape[0] < 1:
        raise ValueError(f"waypoints must be (M, 2) with M >= 1, got shape {wp.shape}")
    if not np.all(np.isfinite(wp)):
        raise ValueError("waypoints must be finite")
    if not (rate_hz > 0 and max_speed > 0 and max_accel > 0):
        raise ValueError("rate_hz, max_speed and max_accel must be positive")
    if not 0.0 < corner_share < 1.0:
        raise ValueError(f"corner_share must lie in (0, 1), got {corner_share}")
    return wp


def _distinct_vertices(wp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Path vertices without zero-length segments, and the vertex of each waypoint.

    The first vertex is the first waypoint and the last vertex the last waypoint, exactly:
    waypoints within ``_ZERO_LENGTH`` of the end are merged into it, not into the vertex
    before them."""
    n = wp.shape[0]
    keep = [0]
    vert_of_wp = np.zeros(n, dtype=int)
    for i in range(1, n):
        if np.linalg.norm(wp[i] - wp[keep[-1]]) > _ZERO_LENGTH:
            keep.append(i)
        vert_of_wp[i] = len(keep) - 1
    # the tail: drop vertices the last waypoint is within _ZERO_LENGTH of, then end on it
    while len(keep) > 1 and np.linalg.norm(wp[n - 1] - wp[keep[-2]]) <= _ZERO_LENGTH:
        keep.pop()
    if len(keep) > 1:
        keep[-1] = n - 1
    np.minimum(vert_of_wp, len(keep) - 1, out=vert_of_wp)
    return wp[keep], vert_of_wp


def _vertex_speeds(u: np.ndarray, length: np.ndarray, seg_vmax: np.ndarray, max_speed: float,
                   a: float, dv_corner: float) -> np.ndarray:
    """Speeds at the vertices: rest at both ends, the corner rule inside, then reachable under
    the acceleration ``a`` (forward and backward passes)."""
    nseg = len(length)
    cap = np.full(nseg + 1, max_speed)
    cap[1:] = np.minimum(cap[1:], seg_vmax)
    cap[:-1] = np.minimum(cap[:-1], seg_vmax)
    cap[0] = cap[-1] = 0.0
    for i in range(1, nseg):
        c = float(np.clip(np.dot(u[i - 1], u[i]), -1.0, 1.0))
        jump = 2.0 * math.sin(0.5 * math.acos(c))  # |u_i - u_{i-1}|
        if jump > 1e-15:
            cap[i] = min(cap[i], dv_corner / jump)
    vv = cap.copy()
    for i in range(nseg):
        vv[i + 1] = min(vv[i + 1], math.sqrt(vv[i] ** 2 + 2.0 * a * length[i]))
    for i in range(nseg - 1, -1, -1):
        vv[i] = min(vv[i], math.sqrt(vv[i + 1] ** 2 + 2.0 * a * length[i]))
    return vv


def _profiles(vv: np.ndarray, length: np.ndarray, seg_vmax: np.ndarray, a: float):
    """Per segment trapezoid (or triangle) ``(v0, vp, v1, d_acc, d_cru, t_acc, t_cru, t_dec,
    L)`` and the segments' start times (nseg + 1,), s."""
    nseg = len(length)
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
    return profiles, seg_t0


def _sample_arc_length(t: np.ndarray, seg: np.ndarray, profiles, seg_t0: np.ndarray,
                       s_vert: np.ndarray, a: float) -> tuple[np.ndarray, np.ndarray]:
    """Arc length ``s`` (m) and speed (m/s) of the profile at the sample times ``t``."""
    n = len(t)
    s = np.empty(n)
    sdot = np.empty(n)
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
    return s, sdot


def time_parameterise(
    waypoints: np.ndarray,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    max_speed: float = DEFAULT_MAX_SPEED,
    max_accel: float = DEFAULT_MAX_ACCEL,
    corner_share: float = DEFAULT_CORNER_SHARE,
) -> Trajectory:
    """Sample the polyline through ``waypoints`` (M, 2) m at ``rate_hz`` under the limits.

    Returns a :class:`Trajectory` with ``|v| <= max_speed``, ``|v[k+1] - v[k]| <= max_accel /
    rate_hz``, ``|p[k+1] - p[k]| <= max_speed / rate_hz``, starting and ending at rest at the
    first and last waypoint (exactly). Waypoints closer than 1e-12 m to the previous distinct
    one are that point (a repeated waypoint); when all of them lie within 1e-12 m of the first,
    the trajectory is the one sample at rest there. See the module docstring for the profile.
    """
    wp = _check_inputs(waypoints, rate_hz, max_speed, max_accel, corner_share)
    dt = 1.0 / rate_hz
    a = (1.0 - corner_share) * max_accel
    verts, vert_of_wp = _distinct_vertices(wp)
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
    vv = _vertex_speeds(u, length, seg_vmax, max_speed, a, corner_share * max_accel * dt)
    profiles, seg_t0 = _profiles(vv, length, seg_vmax, a)
    total = float(seg_t0[-1])

    n = int(math.ceil(total * rate_hz - 1e-9)) + 1
    t = np.arange(n) * dt
    seg = np.minimum(np.searchsorted(seg_t0, t, side="right") - 1, nseg - 1)
    s, sdot = _sample_arc_length(t, seg, profiles, seg_t0, s_vert, a)
    seg_of_sample = np.minimum(np.searchsorted(s_vert, s, side="right") - 1, nseg - 1)
    p = verts[seg_of_sample] + (s - s_vert[seg_of_sample])[:, None] * u[seg_of_sample]
    v = sdot[:, None] * u[seg]
    v[-1] = 0.0

    # Waypoint bookkeeping: the last vertex is reached at the last sample.
    vert_t = seg_t0.copy()
    vert_t[-1] = t[-1]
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
