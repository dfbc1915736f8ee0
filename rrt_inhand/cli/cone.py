"""``rrt-inhand cone SCENARIO [--angle-deg A] [--grasp X Y] [--json]``: the cones at one state
(the cone query of docs/formats.md)."""

from __future__ import annotations

import json
import math

from rrt_inhand.cli._args import DEFAULT_ROBUST, EXIT_OK, add_robust_method, add_state_options
from rrt_inhand.formats.angles import cone_deg


def register(sub) -> None:
    s = sub.add_parser("cone", help="motion cones at one state (nominal, linear, robust)")
    s.add_argument("scenario", help="scenario .toml file or built-in name")
    add_state_options(s)
    add_robust_method(s)
    s.add_argument("--json", action="store_true", help="print the JSON object")
    s.set_defaults(func=run)


def _cone_entry(res) -> dict:
    c = res.cone if hasattr(res, "cone") else res
    if c is None:
        out = {"feasible": False, "cone_deg": None}
        if hasattr(res, "reason"):
            out["reason"] = res.reason
        return out
    lo, hi = cone_deg(c.lo, c.hi)
    return {"feasible": True, "cone_deg": [lo, hi]}


def cone_query(scn, angle_deg: float | None = None, grasp=None,
               robust_method: str = DEFAULT_ROBUST) -> dict:
    """The ``cone`` query's JSON object (docs/formats.md): angles in degrees, grasp in m."""
    from contact_modes import linear_motion_cone, motion_cone_result, robust_motion_cone_result
    from rrt_inhand.formats.scenario import check_state

    a = math.radians(angle_deg) if angle_deg is not None else scn.task.start_angle
    g = scn.grasp.position if grasp is None else (float(grasp[0]), float(grasp[1]))
    check_state(scn, g)
    out = {"angle_deg": round(math.degrees(a), 9), "grasp": [g[0], g[1]],
           "nominal": _cone_entry(motion_cone_result(scn, a, g)),
           "linear": _cone_entry(linear_motion_cone(scn, a, g))}
    if scn.is_uncertain:
        out["robust"] = _cone_entry(robust_motion_cone_result(scn, a, g, method=robust_method))
        out["robust"]["method"] = robust_method
    return out


def run(args) -> int:
    from rrt_inhand.formats.scenario import load_scenario

    scn = load_scenario(args.scenario)
    q = cone_query(scn, args.angle_deg, args.grasp, args.robust_method)
    if args.json:
        print(json.dumps(q))
        return EXIT_OK
    print(f"{scn.name} at {q['angle_deg']:.3f} deg, grasp ({q['grasp'][0]:.4f}, "
          f"{q['grasp'][1]:.4f}) m")
    print(f"{'cone':<9} {'feasible':<9} {'lo deg':>10} {'hi deg':>10} {'width deg':>10}")
    for k in ("nominal", "linear", "robust"):
        if k not in q:
            continue
        e = q[k]
        if e["feasible"]:
            lo, hi = e["cone_deg"]
            print(f"{k:<9} {'yes':<9} {lo:>10.3f} {hi:>10.3f} {hi - lo:>10.3f}")
        else:
            print(f"{k:<9} {'no':<9} {'-':>10} {'-':>10} {'-':>10}  {e.get('reason', '')}")
    return EXIT_OK
