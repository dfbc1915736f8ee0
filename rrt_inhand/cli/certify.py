"""``rrt-inhand certify PLAN.json [--json] [--draws N] [--seed S]``: is the plan robust over the
whole uncertainty box? Exit 0 certified, 3 not certified (the first failing step and parameter
point are named), 2 bad input."""

from __future__ import annotations

import json
import math
import sys

from rrt_inhand.cli._args import EXIT_OK, add_robust_method, integer, seed


def register(sub) -> None:
    s = sub.add_parser("certify", help="check a plan over the whole uncertainty box "
                                       "(worst-case margins and open-loop model rollouts)")
    s.add_argument("plan", help="plan JSON file")
    s.add_argument("--draws", type=integer(0, 100_000), default=100,
                   help="random box points rolled out after the box vertices (default 100)")
    s.add_argument("--seed", type=seed, default=0, help="seed of the random draws")
    add_robust_method(s)
    s.add_argument("--json", action="store_true", help="print the certificate as JSON")
    s.set_defaults(func=run)


def run(args) -> int:
    from rrt_inhand.errors import NotCertified
    from rrt_inhand.formats.plan import load_plan
    from rrt_inhand.planning.certify import certify

    plan = load_plan(args.plan)
    n_vert = 2 ** sum(1 for _, hw in plan.scenario.uncertainty for v in hw if v > 0)
    print(f"certifying {args.plan}: {len(plan.steps)} steps, {n_vert} box vertices + "
          f"{args.draws} draws", file=sys.stderr)
    cert = certify(plan, draws=args.draws, seed=args.seed, method=args.robust_method)
    if args.json:
        print(json.dumps(cert.to_dict()))
    else:
        _print(cert)
    if not cert.certified:
        raise NotCertified(cert.first_failure())
    return EXIT_OK


def _print(cert) -> None:
    print(f"{'#':>4} {'angle deg':>10} {'worst-case margin deg':>22}  ok")
    for s in cert.steps:
        m = "-inf" if not math.isfinite(s.margin) else f"{math.degrees(s.margin):.4f}"
        print(f"{s.index:>4} {math.degrees(s.angle):>10.3f} {m:>22}  {'yes' if s.ok else 'NO'}")
    failed = [r for r in cert.rollouts if not r.ok]
    least = min(r.worst_margin for r in cert.rollouts)
    print(f"rollouts: {len(cert.rollouts) - len(failed)}/{len(cert.rollouts)} keep the mode "
          f"(least margin in the true cones {math.degrees(least):.4f} deg)")
    print(f"certified: {'yes' if cert.certified else 'no'}")
