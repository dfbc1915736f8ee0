"""Forward kinematics invariants (MECHANICS.md section 6; paper Sec. III-C, eq. 2).

The gripper path integrated from the per-step gripper translations must agree with the grasp
point of the object pose that the contacts fix: on S1 vertex 0 sticks at the world origin, so
the grasp centre is at R(phi) @ grasp; on S2 both vertices stay on floor and wall. The model's
rates are also integrated independently (mechanics_reference + scipy solve_ivp) and compared.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from mechanics_reference import decompose_bruteforce, rot2
from scipy.integrate import solve_ivp

from contact_modes import motion_cone
from contact_modes.kinematics import ArcSolver, initial_state, step
from rrt_inhand.formats.scenario import load_scenario_dict

DEG = math.pi / 180.0


def integrate(scn, a0_deg, a1_deg, h_deg, method, choose):
    """Step from a0 to a1 (deg) with direction ``choose(state)`` per step; returns the states, the
    integrated gripper path (m, world) and the directions used."""
    state = initial_state(scn, angle=a0_deg * DEG)
    grip = [state.gripper.copy()]
    states, thetas = [state], []
    for _ in range(int(round(abs(a1_deg - a0_deg) / h_deg))):
        theta = choose(scn, state)
        stp = step(scn, state, theta, h_deg * DEG, method)
        grip.append(grip[-1] + stp.gripper_delta)
        state = stp.end
        states.append(state)
        thetas.append(theta)
    assert state.angle == pytest.approx(a1_deg * DEG, abs=1e-9)
    return states, np.array(grip), thetas


def cone_mid(scn, state):
    return motion_cone(scn, state.angle, state.grasp, state.mode).mid


def least_slip(scn, state):
    # the greedy planner's choice (MECHANICS 8): on a cone edge
    return ArcSolver(scn, state.angle, state.grasp, state.mode).least_slip().theta


def drift_s1(states, grip) -> np.ndarray:
    """|integrated gripper - R(phi) @ grasp| (m) along an S1 path: vertex 0 = object origin sticks
    at the world origin (task.anchor), so the grasp centre is at R(phi) @ grasp."""
    return np.array([np.linalg.norm(p - rot2(s.angle) @ np.array(s.grasp))
                     for s, p in zip(states, grip, strict=True)])


def test_s1_rk4_gripper_path_matches_the_pose(s1):
    states, grip, _ = integrate(s1, 89.0, 60.0, 1.0, "rk4", cone_mid)
    assert all(np.allclose(s.origin, 0.0, atol=1e-12) for s in states)  # vertex 0 sticks
    assert drift_s1(states, grip).max() < 1e-6
    # the object really slips in the hand along the way (the invariant is not trivial)
    assert np.linalg.norm(np.subtract(states[-1].grasp, states[0].grasp)) > 1e-3


def test_s1_euler_drift_is_first_order(s1):
    # MECHANICS 6: explicit Euler drifts by about 0.3 mm at 1 deg steps, 0.07 mm at 0.25 deg,
    # along the greedy (least-slip) directions; the cone middle gives about 0.46 mm
    d1 = drift_s1(*integrate(s1, 89.0, 60.0, 1.0, "euler", least_slip)[:2])[-1]
    d4 = drift_s1(*integrate(s1, 89.0, 60.0, 0.25, "euler", least_slip)[:2])[-1]
    assert 0.2e-3 < d1 < 0.35e-3
    assert 0.05e-3 < d4 < 0.09e-3
    assert 3.5 < d1 / d4 < 4.5
    m1 = drift_s1(*integrate(s1, 89.0, 60.0, 1.0, "euler", cone_mid)[:2])[-1]
    m4 = drift_s1(*integrate(s1, 89.0, 60.0, 0.25, "euler", cone_mid)[:2])[-1]
    assert 0.35e-3 < m1 < 0.55e-3
    assert 3.5 < m1 / m4 < 4.5
    # second order (rk2) and fourth order (rk4) are far better at 1 deg
    r2 = drift_s1(*integrate(s1, 89.0, 60.0, 1.0, "rk2", cone_mid)[:2])[-1]
    assert r2 < 0.02e-3


def _reference_rates(d, omega):
    """Integrate the reference rates (MECHANICS 6) with solve_ivp, one segment per direction:
    y = (phi, grasp_x, grasp_y, gripper_x, gripper_y) over the rotation magnitude."""
    def rhs(_, y, theta):
        dec = decompose_bruteforce(d, y[0], theta, grasp=y[1:3], n=401)
        assert dec is not None, (math.degrees(y[0]), math.degrees(theta))
        return np.concatenate([[omega], -(rot2(y[0]).T @ dec.v_h[:2]), dec.gripper])

    return rhs


@pytest.mark.parametrize(("name", "a0", "a1"), [("s1-single-pivot", 89.0, 60.0),
                                                 ("s2-two-point", 40.0, 85.0)])
def test_kernel_path_matches_independent_ode_solution(request, name, a0, a1):
    scn = request.getfixturevalue("s1" if name.startswith("s1") else "s2")
    d = load_scenario_dict(name)
    h = 1.0
    states, grip, thetas = integrate(scn, a0, a1, h, "rk4", cone_mid)
    omega = scn.mode.omega
    y = np.concatenate([[a0 * DEG], states[0].grasp, grip[0]])
    rhs = _reference_rates(d, omega)
    for k, theta in enumerate(thetas):
        sol = solve_ivp(rhs, (0.0, h * DEG), y, args=(theta,), method="DOP853", rtol=1e-11,
                        atol=1e-13)
        assert sol.success
        y = sol.y[:, -1]
        assert y[0] == pytest.approx(states[k + 1].angle, abs=1e-12)
        assert np.linalg.norm(y[1:3] - states[k + 1].grasp) < 1e-9
        assert np.linalg.norm(y[3:5] - grip[k + 1]) < 1e-9


def test_s2_contacts_stay_on_floor_and_wall(s2):
    # MECHANICS 9, S2: vertex 0 slides right (+t) on the floor y = 0, vertex 1 up (+t) the wall
    # x = 0. The pose implied by the integrated gripper path keeps both on their surfaces.
    states, grip, _ = integrate(s2, 40.0, 85.0, 0.5, "rk4", cone_mid)
    v = np.array(s2.object.vertices)
    floor, wall = s2.surface("floor"), s2.surface("wall")
    v0s, v1s = [], []
    for s, p in zip(states, grip, strict=True):
        R = rot2(s.angle)
        origin = p - R @ np.array(s.grasp)  # from the integrated gripper path
        v0, v1 = origin + R @ v[0], origin + R @ v[1]
        assert abs(floor.signed_distance(v0)) < 1e-6 and abs(wall.signed_distance(v1)) < 1e-6
        # the model's own pose agrees
        assert np.linalg.norm(origin - np.array(s.origin)) < 1e-6
        # and no other vertex goes through floor or wall
        for k in (2, 3):
            w = origin + R @ v[k]
            assert floor.signed_distance(w) > 0 and wall.signed_distance(w) > 0
        v0s.append(v0)
        v1s.append(v1)
    v0s, v1s = np.array(v0s), np.array(v1s)
    # slide signs: vertex 0 moves in +x along the floor, vertex 1 in +y up the wall
    assert (np.diff(v0s[:, 0]) > 0).all() and (np.diff(v1s[:, 1]) > 0).all()
    # exact geometry: the bottom face (length 0.027) spans the corner, v0 = (-0.027 cos phi, 0)
    phis = np.array([s.angle for s in states])
    assert np.abs(v0s[:, 0] + 0.027 * np.cos(phis)).max() < 1e-6
    assert np.abs(v1s[:, 1] - 0.027 * np.sin(phis)).max() < 1e-6
