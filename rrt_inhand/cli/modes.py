"""``rrt-inhand modes``: the feasible contact modes at one configuration, with their cones.

The configuration is the scenario's object at ``--angle-deg`` (default ``task.start_angle_deg``)
with the grasp ``--grasp`` (default ``grasp.position``), placed by the scenario's starting mode
(or at ``--origin``). Modes come from :func:`contact_modes.enumerate.classify_modes`.
"""

from __future__ import annotations

import json
import math

from rrt_inhand.cli._args import add_state_options, bounded, length_m
from rrt_inhand.formats.angles import cone_deg


def _entry(cone, reason: str | None = None) -> dict:
    if cone is None:
        out = {"feasible": False, "cone_deg": None}
        if reason is not None:
            out["reason"] = reason
        return out
    lo, hi = cone_deg(cone.lo, cone.hi)
    return {"feasible": True, "cone_deg": [lo, hi]}


def modes_query(scn, angle_deg: float | None = None, grasp=None, origin=None, tol: float = 1e-6,
                include_infeasible: bool = False) -> dict:
    """The ``modes`` command's JSON object: the configuration, its active contacts and the
    candidate modes with nominal (and, with uncertainty, robust) cones in degrees. Only
    nominally feasible modes unless ``include_infeasible``."""
    from contact_modes.enumerate import active_contacts, classify_modes, mode_cone
    from contact_modes.kinematics import solve_origin
    from rrt_inhand.formats.scenario import check_state

    a = math.radians(angle_deg) if angle_deg is not None else scn.task.start_angle
    g = scn.grasp.position if grasp is None else (float(grasp[0]), float(grasp[1]))
    check_state(scn, g)
    o = solve_origin(scn, a, scn.mode) if origin is None else origin
    config = (a, g, (float(o[0]), float(o[1])))
    active = active_contacts(scn, config, tol)
    modes = []
    for cand in classify_modes(scn, config, tol):
        if cand.cone is None and not include_infeasible:
            continue
        e = {"mode": cand.mode.to_dict(), "label": cand.mode.label(),
             "nominal": _entry(cand.cone, cand.reason)}
        if scn.is_uncertain:
            r = mode_cone(scn, config, cand.mode, tol, robust=True, active=active)
            e["robust"] = _entry(r.cone, r.reason)
        modes.append(e)
    return {"angle_deg": round(math.degrees(a), 9), "grasp": [g[0], g[1]],
            "origin": [config[2][0], config[2][1]], "tol": tol,
            "active": [c.to_dict() for c in active], "modes": modes}


def run(args) -> int:
    from rrt_inhand.formats.scenario import load_scenario

    scn = load_scenario(args.scenario)
    q = modes_query(scn, args.angle_deg, args.grasp, args.origin, args.tol, args.all)
    if args.json:
        print(json.dumps(q))
        return 0
    print(f"{scn.name} at {q['angle_deg']:.3f} deg, grasp ({q['grasp'][0]:.4f}, "
          f"{q['grasp'][1]:.4f}) m, origin ({q['origin'][0]:.4f}, {q['origin'][1]:.4f}) m")
    act = ", ".join(f"v{c['vertex']}@{c['surface']}" if "vertex" in c else
                    f"{c['corner']}@f{c['face']} ({c['along']:.4f} m)" for c in q["active"])
    print(f"active contacts: {act or 'none'}")
    if not q["modes"]:
        print("no feasible mode")
        return 0
    width = max(len(m["label"]) for m in q["modes"])
    cols = ["nominal deg"] + (["robust deg"] if scn.is_uncertain else [])
    print(f"{'mode':<{width}}  " + "  ".join(f"{c:<20}" for c in cols))
    for m in q["modes"]:
        cells = []
        for k in ("nominal", "robust"):
            if k not in m:
                continue
            e = m[k]
            cells.append(f"[{e['cone_deg'][0]:8.3f}, {e['cone_deg'][1]:8.3f}]" if e["feasible"]
                         else f"- {e.get('reason', '')}")
        print(f"{m['label']:<{width}}  " + "  ".join(f"{c:<20}" for c in cells))
    return 0


def register(sub) -> None:
    """Add the ``modes`` sub-command to the ``rrt-inhand`` parser ."""
    s = sub.add_parser("modes", help="feasible contact modes at one configuration, with cones")
    s.add_argument("scenario", help="scenario .toml file or built-in name")
    add_state_options(s)
    s.add_argument("--origin", type=length_m, nargs=2, metavar=("X", "Y"), default=None,
                   help="object-frame origin in the world (m); default: placed by [mode]")
    s.add_argument("--tol", type=bounded(0.0, 0.01, lo_open=True, what=" m"), default=1e-6,
                   help="contact distance tolerance (m)")
    s.add_argument("--all", action="store_true", help="also list infeasible modes and why")
    s.add_argument("--json", action="store_true", help="print the JSON object")
    s.set_defaults(func=run)
