"""Scenarios and hand-built plans for the executor tests (no planner needed).

``pivot_plan`` integrates the nominal mechanics of MECHANICS.md (sections 3-6) for one sticking
vertex contact, always choosing the arc point ``psi`` (the environment force's position inside
its friction cone, 0..pi/2), so its steps lie inside the motion cone with a margin; it stores
each step's nominal cone (``contact_modes.motion_cone``) and a task from its start to its end,
and passes the executor's pre-flight check (its independent integration agrees with the
check's RK2 step to 1e-7 m). ``lift_plan`` contradicts the mechanics on purpose: execute it
with ``check=False``.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np

S1 = {
    "name": "paper-single-pivot",
    "object": {"vertices": [[0.0, 0.0], [0.2, 0.0], [0.2, 0.082], [0.0, 0.082]],
               "mass": 0.085, "com": [0.1, 0.041]},
    "grasp": {"position": [0.06, 0.01], "friction": 0.4, "force": 20.0, "patch_radius": 0.01,
              "fingers": 2},
    "surfaces": [{"name": "table", "point": [0.0, 0.0], "normal": [0.0, 1.0],
                  "friction": 0.25}],
    "mode": {"rotation": "cw", "contacts": [{"vertex": 0, "surface": "table", "slide": 0}]},
    "task": {"start_angle_deg": 89.0, "goal_angle_deg": 60.0},
    "uncertainty": {"grasp.position": [0.003, 0.003], "object.com": [0.003, 0.003]},
}


def s1(**changes) -> dict:
    """A deep copy of S1 with dotted-key changes, e.g. ``s1(**{"surfaces.0.friction": 0.1})``."""
    sc = copy.deepcopy(S1)
    for key, value in changes.items():
        *path, last = key.split(".")
        node = sc
        for p in path:
            node = node[int(p)] if isinstance(node, list) else node[p]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return sc


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def _cross(r: np.ndarray, f: np.ndarray) -> float:
    return float(r[0] * f[1] - r[1] * f[0])


def _setup(scenario: dict, angle: float, grasp: np.ndarray):
    obj, g, surf = scenario["object"], scenario["grasp"], scenario["surfaces"][0]
    R = _rot(angle)
    verts = np.asarray(obj["vertices"], float)
    p_obj = np.asarray(surf["point"], float) - R @ verts[0]
    gw = p_obj + R @ grasp
    cw = p_obj + R @ np.asarray(obj["com"], float)
    f_cap = g["fingers"] * g["friction"] * g["force"]
    kappa = g.get("kappa", 0.6 * g["patch_radius"])
    tau = np.array([f_cap**2, f_cap**2, (kappa * f_cap) ** 2])
    grav = np.array([0.0, -9.81 * obj["mass"]])
    G = np.array([*grav, _cross(cw - gw, grav)])
    n = np.asarray(surf["normal"], float)
    t = np.array([n[1], -n[0]])
    mu = surf["friction"]
    r = p_obj + R @ verts[0] - gw
    w1, w2 = (np.array([*(n + s * mu * t), _cross(r, n + s * mu * t)]) for s in (1.0, -1.0))
    omega = -1.0  # cw
    e = np.array([-omega * (-r)[1], omega * (-r)[0], omega])
    return G, w1, w2, tau, e


def _arc(G, w1, w2, tau, psi):
    """Load W (N, 3) on the limit surface at arc points ``psi`` (N,)."""
    wd = np.cos(psi)[:, None] * w1 + np.sin(psi)[:, None] * w2
    D = 1.0 / tau
    a = np.sum(wd * D * wd, axis=1)
    b = wd @ (D * G)
    c = G @ (D * G) - 1.0
    s = (-b + np.sqrt(b * b - a * c)) / a
    return G + s[:, None] * wd


def pivot_rates(scenario: dict, angle: float, grasp: np.ndarray, psi: float) -> tuple:
    """Per radian of rotation (cw): in-hand slip ``v_h`` (world, m/rad) and gripper velocity
    ``d`` (world, m/rad) for the sticking contact of vertex 0 on the first surface, at the arc
    point ``psi``; also the load ``W`` and the limit-surface ``tau``."""
    G, w1, w2, tau, e = _setup(scenario, angle, np.asarray(grasp, float))
    W = _arc(G, w1, w2, tau, np.array([psi]))[0]
    if not W[2] * e[2] > 0:
        raise ValueError(f"arc point psi={psi} is not admissible at angle {angle}")
    alpha = tau[2] / abs(W[2])
    v_h = alpha * W[:2] / tau[:2]
    return v_h, e[:2] - v_h, W, tau


def admissible_psi(scenario: dict, angle: float, grasp: np.ndarray, frac: float) -> float:
    """The arc point ``frac`` of the way from the admissibility boundary (``W_m = 0``, pure
    in-hand slide) to ``psi = pi/2`` (the environment force on its friction-cone edge)."""
    G, w1, w2, tau, e = _setup(scenario, angle, np.asarray(grasp, float))
    psi = np.linspace(0.0, math.pi / 2, 4001)
    ok = _arc(G, w1, w2, tau, psi)[:, 2] * e[2] > 0
    if not ok[-1]:
        raise ValueError(f"no admissible arc point at angle {angle}")
    lo = psi[int(np.argmax(ok))]
    return lo + frac * (math.pi / 2 - lo)


def pivot_plan(scenario: dict, start_deg: float, goal_deg: float, frac: float = 0.5,
               step_deg: float = 1.0, substeps: int = 8) -> dict:
    """A plan JSON dict (with gripper_world) for a cw pivot about vertex 0 of ``scenario``,
    each substep (midpoint rule) at the arc point :func:`admissible_psi` ``(frac)``.
    Memoised; returns a fresh copy."""
    key = (json.dumps(scenario, sort_keys=True), start_deg, goal_deg, frac, step_deg, substeps)
    if key not in _PLANS:
        _PLANS[key] = _pivot_plan(scenario, start_deg, goal_deg, frac, step_deg, substeps)
    return copy.deepcopy(_PLANS[key])


_PLANS: dict = {}


def _pivot_plan(scenario, start_deg, goal_deg, frac, step_deg, substeps):
    from contact_modes import motion_cone
    from rrt_inhand.formats.scenario import scenario_from_dict

    scn = scenario_from_dict(scenario)
    grasp = np.asarray(scenario["grasp"]["position"], float)
    verts = np.asarray(scenario["object"]["vertices"], float)
    anchor = np.asarray(scenario["surfaces"][0]["point"], float)
    n_steps = int(round((start_deg - goal_deg) / step_deg))
    h = math.radians(step_deg) / substeps
    angle = math.radians(start_deg)

    def gw(a, g):
        return (anchor - _rot(a) @ verts[0] + _rot(a) @ g).tolist()

    steps = []
    for _ in range(n_steps):
        g0, a0 = grasp.copy(), angle
        for _ in range(substeps):
            def rate(a, g):
                v_h = pivot_rates(scenario, a, g, admissible_psi(scenario, a, g, frac))[0]
                return _rot(a).T @ v_h
            g_mid = grasp - 0.5 * h * rate(angle, grasp)
            grasp = grasp - h * rate(angle - 0.5 * h, g_mid)
            angle -= h
        delta = np.asarray(gw(angle, grasp)) - np.asarray(gw(a0, g0))
        cone = motion_cone(scn, a0, tuple(g0))  # the step's stored cone (the executor checks it)
        steps.append({"angle": a0, "grasp": g0.tolist(), "gripper_delta": delta.tolist(),
                      "cone": [cone.lo, cone.hi], "gripper_world": gw(a0, g0)})
    start = steps[0]
    # the plan's own task: from its start to its end (execute() judges the end against it)
    task = dict(scenario["task"], start_angle_deg=start_deg, goal_angle_deg=goal_deg)
    return {
        "format": "rrt-inhand-plan", "version": 1, "scenario": dict(scenario, task=task),
        "robust": False,
        "start": {"angle": start["angle"], "grasp": start["grasp"],
                  "gripper_world": start["gripper_world"]},
        "segments": [{"mode": copy.deepcopy(scenario["mode"]), "steps": steps}],
        "final": {"angle": angle, "grasp": grasp.tolist(), "gripper_world": gw(angle, grasp)},
        "stats": {"source": "tests/executor_cases.pivot_plan", "psi_frac": frac},
    }


def lift_plan(scenario: dict, angle_deg: float, lift: float = 0.003, steps: int = 5) -> dict:
    """A plan that raises the gripper straight up by ``lift`` m at a fixed angle and grasp:
    the object leaves the table (a broken mode)."""
    grasp = np.asarray(scenario["grasp"]["position"], float)
    verts = np.asarray(scenario["object"]["vertices"], float)
    anchor = np.asarray(scenario["surfaces"][0]["point"], float)
    a = math.radians(angle_deg)
    g0 = anchor - _rot(a) @ verts[0] + _rot(a) @ grasp
    pts = [g0 + np.array([0.0, lift * i / steps]) for i in range(steps + 1)]
    st = [{"angle": a, "grasp": grasp.tolist(), "gripper_delta": (pts[i + 1] - pts[i]).tolist(),
           "cone": [0.0, 0.0], "gripper_world": pts[i].tolist()} for i in range(steps)]
    return {"format": "rrt-inhand-plan", "version": 1, "scenario": scenario, "robust": False,
            "start": {"angle": a, "grasp": grasp.tolist(), "gripper_world": pts[0].tolist()},
            "segments": [{"mode": copy.deepcopy(scenario["mode"]), "steps": st}],
            "final": {"angle": a, "grasp": grasp.tolist(), "gripper_world": pts[-1].tolist()}}


def start_server(tmp_path, *args: str):
    """Start ``python -m rrt_inhand.execution.server`` in a subprocess on a free loopback port.

    Returns ``(process, port, log_path)``; the caller terminates the process.
    """
    import os
    import pathlib
    import subprocess
    import sys

    import rrt_inhand.execution as ex

    log = tmp_path / "server.log"
    env = dict(os.environ)
    root = str(pathlib.Path(ex.__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen(
        [sys.executable, "-m", "rrt_inhand.execution.server", "--port", "0", "--log", str(log),
         *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()
    if not line.startswith("listening on "):
        proc.kill()
        raise RuntimeError(f"server did not start: {line!r} {proc.stderr.read()!r}")
    port = int(line.split()[2].rsplit(":", 1)[1])
    return proc, port, log


def read_log(path) -> list[dict]:
    import json

    with open(path, encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]
