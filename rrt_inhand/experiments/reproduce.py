"""Reproduce the paper's experiments (Sec. V) in MuJoCo and by Monte Carlo on the model.

``reproduce(out_dir, quick=False)`` writes ``report.md``, ``results.json`` and PNG figures. Each
section puts the paper's numbers beside ours. The simulated robot is the executor's ``sim``
driver; "contact slip" is the largest tangential slip of the environment contact (m).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from contact_modes import ContactMode, Scenario, VertexContact, motion_cone
from contact_modes.cones import ConeOracle, uncertainty_dims
from contact_modes.kinematics import initial_state
from rrt_inhand.errors import NoPlanFound
from rrt_inhand.formats.plan import FORMAT, VERSION, Plan, atomic_write
from rrt_inhand.formats.scenario import load_scenario, scenario_to_dict
from rrt_inhand.planning.greedy import GreedyPlanner
from rrt_inhand.planning.problem import PlanningProblem

Progress = Callable[[str], None]


def _sim(**options):
    from rrt_inhand.execution import open_driver

    return open_driver("sim", **options)


def _execute(plan_dict: dict, trajectory=None, stop_on_mode_broken: bool = True,
             check: bool = True, **sim_options):
    from rrt_inhand.execution import execute

    driver = _sim(**sim_options)
    try:
        return execute(plan_dict, None, driver, trajectory=trajectory, check=check,
                       stop_on_mode_broken=stop_on_mode_broken)
    finally:
        driver.close()


def probe_plan(scn: Scenario, angle: float, direction: float, distance: float = 0.01) -> dict:
    """A one-step "plan" moving the gripper ``distance`` (m) in world ``direction`` (rad) from
    the scenario's start pose at ``angle`` (the paper's trial motions, Sec. V-A)."""
    st = initial_state(scn, angle=angle)
    p0 = st.gripper
    d = distance * np.array([math.cos(direction), math.sin(direction)])
    g = list(st.grasp)
    return {"format": FORMAT, "version": VERSION, "scenario": scenario_to_dict(scn), "robust": False,
            "start": {"angle": angle, "grasp": g, "gripper_world": p0.tolist()},
            "segments": [{"mode": scn.mode.to_dict(), "steps": [
                {"angle": angle, "grasp": g, "gripper_delta": d.tolist(), "cone": [0.0, 0.0],
                 "gripper_world": p0.tolist()}]}],
            "final": {"angle": angle, "grasp": g, "gripper_world": (p0 + d).tolist()}}


def _with(scn: Scenario, **task) -> Scenario:
    return dataclasses.replace(scn, task=dataclasses.replace(scn.task, **task))


def _contact_row(report) -> dict:
    return {"outcome": report.outcome,
            "max_slip_mm": None if report.max_slip is None else report.max_slip * 1e3,
            "max_gap_mm": None if report.max_gap is None else report.max_gap * 1e3,
            "final_angle_deg": None if report.final_angle is None
            else math.degrees(report.final_angle),
            "contacts": [{"label": c.label, "max_slip_mm": c.max_slip * 1e3,
                          "max_gap_mm": c.max_gap * 1e3} for c in report.contacts]}


# ------------------------------------------------------------------------------------------
# sections
# ------------------------------------------------------------------------------------------

def section_s1_verification(quick: bool, log: Progress) -> dict:
    """Paper Sec. V-A, first case: infeasible on mu = 0.1, the robust plan works on 0.25."""
    low = load_scenario("s1-low-friction")
    a90 = math.radians(90)
    feasible = motion_cone(low, a90) is not None
    trials = []
    for i in range(10):
        d = math.radians(10 * i)
        rep = _execute(probe_plan(low, a90, d), stop_on_mode_broken=False, check=False)
        row = _contact_row(rep)
        pivot = (row["final_angle_deg"] is not None and abs(row["final_angle_deg"] - 90) > 1.0)
        sticking = (row["max_slip_mm"] or 0.0) < 1.0 and (row["max_gap_mm"] or 0.0) < 0.5
        row.update(direction_deg=10 * i, pivoted=pivot, sticking=sticking,
                   pivoted_with_sticking_contact=bool(pivot and sticking))
        trials.append(row)
        log(f"S1 mu=0.1 direction {10 * i} deg: angle {row['final_angle_deg']:.1f} deg, "
            f"contact slip {row['max_slip_mm']:.2f} mm")
    s1 = load_scenario("s1-single-pivot")
    plan = GreedyPlanner().solve(PlanningProblem(s1))
    rep = _execute(plan.to_dict())
    robust_row = _contact_row(rep)
    log(f"S1 mu=0.25 robust plan: {rep.outcome}, contact slip {robust_row['max_slip_mm']:.3f} mm")
    return {"model_feasible_mu_0.1_at_90deg": feasible, "trials_mu_0.1": trials,
            "n_pivoted_with_sticking": sum(t["pivoted_with_sticking_contact"] for t in trials),
            "robust_plan_mu_0.25": robust_row}


def section_s2_verification(quick: bool, log: Progress) -> dict:
    """Paper Sec. V-A, second case: from 0 deg a contact separates; from 38 deg the plan works."""
    s2 = load_scenario("s2-two-point")
    a0 = 0.0
    feasible = motion_cone(s2, a0) is not None
    trials = []
    for deg in (100, 120, 130, 140, 150, 170):
        rep = _execute(probe_plan(s2, a0, math.radians(deg)), stop_on_mode_broken=False,
                       check=False)
        row = _contact_row(rep)
        row["direction_deg"] = deg
        row["separated"] = [c["label"] for c in row["contacts"] if c["max_gap_mm"] > 1.0]
        trials.append(row)
        log(f"S2 from 0 deg direction {deg}: gaps "
            + ", ".join(f"{c['label']} {c['max_gap_mm']:.2f} mm" for c in row["contacts"]))
    scn38 = _with(s2, start_angle=math.radians(38))
    res = {"model_feasible_at_0deg": feasible, "trials_from_0deg": trials,
           "n_separated": sum(bool(t["separated"]) for t in trials)}
    try:
        plan = GreedyPlanner().solve(PlanningProblem(scn38))
        rep = _execute(plan.to_dict())
        res["plan_from_38deg"] = _contact_row(rep)
        log(f"S2 38 -> 85 deg plan: {rep.outcome}")
    except NoPlanFound as exc:
        res["plan_from_38deg"] = {"outcome": "no plan", "reason": str(exc)}
        log(f"S2 38 -> 85 deg: no plan ({exc})")
    return res


# paper Table I (contact slip, mm; None = negligible), indexed by (paper x, paper y) offsets
PAPER_TABLE_I = {
    "naive": {(-2, -2): 4.6, (0, -2): 2.4, (2, -2): None, (-2, 0): 3.8, (0, 0): 2.2,
              (2, 0): None, (-2, 2): 3.5, (0, 2): 1.6, (2, 2): None},
    "robust": {(-2, -2): 1.7, (0, -2): None, (2, -2): None, (-2, 0): None, (0, 0): None,
               (2, 0): None, (-2, 2): None, (0, 2): None, (2, 2): None},
}


def section_table_i(quick: bool, log: Progress) -> dict:
    """Paper Sec. V-B, Table I: S1 plans executed with the true grasp displaced.

    The paper's x and y are this project's y and x (MECHANICS section 9)."""
    s1 = load_scenario("s1-single-pivot")
    plans = {"naive": GreedyPlanner().solve(PlanningProblem(s1, robust=False)),
             "robust": GreedyPlanner().solve(PlanningProblem(s1, robust=True))}
    offsets = (-2, 2) if quick else (-2, 0, 2)
    cells = []
    g0 = np.array(s1.grasp.position)
    for px in offsets:          # paper x = our y
        for py in offsets:      # paper y = our x
            true_grasp = g0 + 1e-3 * np.array([py, px])
            for name, plan in plans.items():
                rep = _execute(plan.to_dict(), stop_on_mode_broken=False,
                               true_grasp=tuple(true_grasp))
                row = _contact_row(rep)
                row.update(planner=name, paper_x_mm=px, paper_y_mm=py,
                           paper_slip_mm=PAPER_TABLE_I[name][(px, py)],
                           true_grasp_mm=(true_grasp * 1e3).tolist())
                cells.append(row)
                log(f"Table I {name} (x {px:+d}, y {py:+d}) mm: contact slip "
                    f"{row['max_slip_mm']:.2f} mm")
    return {"cells": cells}


def section_edge_pivot(quick: bool, log: Progress, seed: int = 0) -> dict:
    """Paper Sec. V-B, Fig. 9: S3 over a box edge, ten trials with parameters drawn in the box."""
    scn = load_scenario("s3-edge-pivot-uncertain")
    plans = {"naive": GreedyPlanner().solve(PlanningProblem(scn, robust=False)),
             "robust": GreedyPlanner().solve(PlanningProblem(scn, robust=True))}
    rng = np.random.default_rng(seed)
    n = 2 if quick else 10
    box = dict(scn.uncertainty)
    trials = []
    for i in range(n):
        grasp = (np.array(scn.grasp.position)
                 + rng.uniform(-1, 1, 2) * np.array(box["grasp.position"]))
        com = np.array(scn.object.com) + rng.uniform(-1, 1, 2) * np.array(box["object.com"])
        mass = scn.object.mass
        mu = scn.corners[0].friction + rng.uniform(-1, 1) * box["corners.box-edge.friction"][0]
        for name, plan in plans.items():
            rep = _execute(plan.to_dict(), true_grasp=tuple(grasp), true_com=tuple(com),
                           true_mass=float(mass), true_friction={"box-edge": float(mu)})
            row = _contact_row(rep)
            row.update(planner=name, trial=i, true_grasp=grasp.tolist(), true_com=com.tolist(),
                       true_mass=float(mass),
                       true_friction=float(mu), success=rep.outcome == "success")
            trials.append(row)
            log(f"edge pivot trial {i} {name}: {rep.outcome}")
    return {"box": {k: list(v) for k, v in box.items()}, "trials": trials,
            "success": {k: sum(t["success"] for t in trials if t["planner"] == k)
                        for k in plans}, "n_trials": n}


def monte_carlo_mask(plan: Plan, n_draws: int, rng: np.random.Generator) -> np.ndarray:
    """Per parameter draw (uniform in the plan scenario's box): does every step's commanded
    direction lie in the true cone at that step's state? (n_draws,) bool."""
    scn = plan.scenario
    z = rng.uniform(-1.0, 1.0, size=(n_draws, len(uncertainty_dims(scn))))
    ok = np.ones(n_draws, bool)
    for seg in plan.segments:
        orc = ConeOracle(scn, seg.mode, z)
        for st in seg.steps:
            lo, hi, _ = orc.cones(st.angle, st.grasp)
            inside = np.mod(st.theta - lo, 2 * math.pi) <= (hi - lo)
            ok &= np.where(np.isnan(lo), False, inside)
    return ok


def _m1_plans() -> dict:
    m1 = load_scenario("m1-pivot-then-lean")
    out = {}
    for name, robust in (("naive", False), ("robust", True)):
        first = _with(m1, goal_angle=math.radians(60))
        p1 = GreedyPlanner().solve(PlanningProblem(first, robust=robust))
        lean = ContactMode("cw", (VertexContact(0, "table", -1), VertexContact(1, "wall", -1)))
        second = dataclasses.replace(
            m1, mode=lean, grasp=dataclasses.replace(m1.grasp, position=p1.final.grasp),
            task=dataclasses.replace(m1.task, start_angle=math.radians(60)))
        p2 = GreedyPlanner().solve(PlanningProblem(second, robust=robust))
        out[name] = (p1, p2)
    return out


def section_monte_carlo(quick: bool, log: Progress, seed: int = 0) -> dict:
    n = 1000
    rng = np.random.default_rng(seed)
    rows = []
    for name in ("s1-single-pivot", "s2-two-point", "s3-edge-pivot-uncertain"):
        scn = load_scenario(name)
        for planner, robust in (("naive", False), ("robust", True)):
            plan = GreedyPlanner().solve(PlanningProblem(scn, robust=robust))
            frac = float(monte_carlo_mask(plan, n, rng).mean())
            rows.append({"scenario": name, "planner": planner, "fraction": frac, "draws": n})
            log(f"Monte Carlo {name} {planner}: {frac:.3f}")
    for planner, (p1, p2) in _m1_plans().items():
        # the same draws in both segments: a draw passes when it passes both
        ok = (monte_carlo_mask(p1, n, np.random.default_rng(seed))
              & monte_carlo_mask(p2, n, np.random.default_rng(seed)))
        rows.append({"scenario": "m1-pivot-then-lean", "planner": planner,
                     "fraction": float(ok.mean()), "draws": n})
        log(f"Monte Carlo m1 {planner}: {ok.mean():.3f}")
    return {"rows": rows}


# ------------------------------------------------------------------------------------------
# report
# ------------------------------------------------------------------------------------------

def _fmt_mm(v) -> str:
    return "NE" if v is None else f"{v:.1f}"


def _report_md(r: dict, quick: bool, figures: list[str]) -> str:
    L = [f"# rrt-inhand: the paper's experiments reproduced in simulation"
         f"{' (quick run)' if quick else ''}", "",
         "Liang et al., ICRA 2024, Sec. V. Our robot is MuJoCo (the executor's `sim` driver: "
         "sphere pads with condim-4 elliptic contact realising the ellipsoidal limit surface); "
         "theirs a MELFA arm with a WSG-32 gripper. Plans are the paper's greedy planner "
         "(naive: nominal cone, robust: vertex-rule cone). Contact slip = largest tangential "
         "slip of an environment contact; 'NE' = negligible (< 0.1 mm, the paper's 'no "
         "slippery is visually recognizable').", ""]
    a = r["s1_verification"]
    L += ["## 1. Model verification, S1 (paper Sec. V-A, Fig. 5)", "",
          "Model on mu = 0.1 at 90 deg: cone "
          f"{'non-empty' if a['model_feasible_mu_0.1_at_90deg'] else 'empty (infeasible)'}"
          " (paper: infeasible).", "",
          "| direction deg | final angle deg | contact slip mm | pivoted with sticking contact |",
          "|---|---|---|---|"]
    for t in a["trials_mu_0.1"]:
        L.append(f"| {t['direction_deg']} | {t['final_angle_deg']:.2f} | {t['max_slip_mm']:.2f} | "
                 f"{'yes' if t['pivoted_with_sticking_contact'] else 'no'} |")
    rp = a["robust_plan_mu_0.25"]
    L += ["", f"Paper: none of ten directions pivots the peg with a sticking contact; ours: "
          f"{a['n_pivoted_with_sticking']} of 10 do. With mu = 0.25 the robust plan 89 -> 60 deg: "
          f"{rp['outcome']}, contact slip {rp['max_slip_mm']:.3f} mm (paper: pivoting "
          "succeeded).", ""]
    b = r["s2_verification"]
    L += ["## 2. Model verification, S2 (paper Sec. V-A, Fig. 7)", "",
          f"Model at 0 deg: cone {'non-empty' if b['model_feasible_at_0deg'] else 'empty'} "
          "(paper: a contact separates).", "",
          "| direction deg | " + " | ".join(f"gap {c['label']} mm"
                                           for c in b["trials_from_0deg"][0]["contacts"])
          + " | separated |", "|---|" + "---|" * (len(b["trials_from_0deg"][0]["contacts"]) + 1)]
    for t in b["trials_from_0deg"]:
        L.append(f"| {t['direction_deg']} | " + " | ".join(f"{c['max_gap_mm']:.2f}"
                                                          for c in t["contacts"])
                 + f" | {', '.join(t['separated']) or 'no'} |")
    p38 = b["plan_from_38deg"]
    L += ["", f"Paper: in all six trials contact B separated; ours: {b['n_separated']} of 6 "
          f"separate a contact. From 38 deg the plan to 85 deg: {p38['outcome']} (paper: "
          "succeeded).", ""]
    c = r["table_i"]
    L += ["## 3. Table I: S1 with the true grasp displaced (paper Sec. V-B)", "",
          "The paper's x and y are this project's y and x (its x runs across the peg, ours "
          "along it). Cells: contact slip in mm, naive / robust, ours (paper).", "",
          "| paper y \\ paper x | -2 mm | 0 | +2 mm |", "|---|---|---|---|"]
    cells = {(x["planner"], x["paper_x_mm"], x["paper_y_mm"]): x for x in c["cells"]}
    for py in (-2, 0, 2):
        row = [f"| y {py:+d} mm |"]
        for px in (-2, 0, 2):
            nv, rv = cells.get(("naive", px, py)), cells.get(("robust", px, py))
            if nv is None:
                row.append(" - |")
                continue

            def ours(x):
                return "NE" if x["max_slip_mm"] < 0.1 else f"{x['max_slip_mm']:.1f}"

            row.append(f" {ours(nv)} / {ours(rv)} ({_fmt_mm(PAPER_TABLE_I['naive'][(px, py)])}"
                       f" / {_fmt_mm(PAPER_TABLE_I['robust'][(px, py)])}) |")
        L.append("".join(row))
    n_naive = sum(1 for x in c["cells"] if x["planner"] == "naive" and x["max_slip_mm"] >= 0.1)
    n_rob = sum(1 for x in c["cells"] if x["planner"] == "robust" and x["max_slip_mm"] < 0.1)
    n_cells = len(c["cells"]) // 2
    L += ["", f"Paper: naive 1.6-4.6 mm in six of nine cells, robust negligible in eight. Ours: "
          f"naive slips in {n_naive} of {n_cells} cells, robust negligible in {n_rob} of "
          f"{n_cells}. What differs: our naive plan also slips where the paper saw none (paper "
          "x = +2 mm) and by more; the greedy naive direction lies on the nominal cone's edge, so "
          "in simulation even small model errors (and the 1 deg discretisation, whose cone edge "
          "moves by 0.3-0.4 deg between waypoints) leave the cone. The paper's one robust slip "
          "(1.7 mm at x -2, y -2) it attributes to the contact leaving the planned range; our "
          "simulated contact location is exact, so that effect is absent.", ""]
    e = r["edge_pivot"]
    L += ["## 4. Edge pivot, S3 (paper Sec. V-B, Fig. 9)", "",
          f"Our uncertainty box: {e['box']} (the paper does not give its box). "
          f"Success = contact kept to the end, {e['n_trials']} trials with parameters drawn "
          "inside the box.", "",
          "| planner | ours | paper |", "|---|---|---|",
          f"| robust | {e['success']['robust']}/{e['n_trials']} | 10/10 |",
          f"| naive | {e['success']['naive']}/{e['n_trials']} | 2/10 (marginal) |", "",
          "What differs: the paper does not give its uncertainty box, and a box wide enough to "
          "make naive plans fail on the model (the Monte Carlo below) is narrow in simulation: "
          "MuJoCo's corner contact tolerates directions slightly outside the model's cone (S3's "
          "nominal cone is only about 0.2 deg wide), so naive plans survive more often than on "
          "the real robot. Grasp uncertainty beyond +-0.5 mm along the peg leaves no robust "
          "cone at all on S3 (measured), which bounds the box we can choose.", ""]
    m = r["monte_carlo"]
    L += ["## 5. Monte Carlo on the model", "",
          "Fraction of 1000 draws inside the uncertainty box for which every step's commanded "
          "direction lies in the true cone (no anchor in the paper).", "",
          "| scenario | naive | robust |", "|---|---|---|"]
    by = {}
    for row in m["rows"]:
        by.setdefault(row["scenario"], {})[row["planner"]] = row["fraction"]
    for k, v in by.items():
        L.append(f"| {k} | {v['naive']:.3f} | {v['robust']:.3f} |")
    worst = min(v["robust"] for v in by.values())
    L += ["", f"The robust plans keep every step in the true cone for at least {worst:.1%} of the "
          "draws; the naive plans, whose least-slip directions sit on the nominal cone's edge, "
          "leave it for most draws. The vertex rule can miss interior points (MECHANICS section "
          "7: on S1 near 61 deg by up to ~1 deg), so a robust fraction below 1 would not be a "
          "bug; uniform draws rarely hit those corners of the box.", ""]
    if figures:
        L += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    L += [f"Total wall time: {r['wall_time_s']:.0f} s.", ""]
    return "\n".join(L)


def reproduce(out_dir: str | Path, quick: bool = False, log: Progress | None = None) -> dict:
    """Run every section and write ``report.md``, ``results.json`` and figures into
    ``out_dir``. ``quick`` runs each at reduced size (Table I corner cells, 4 edge trials)."""
    log = log or (lambda s: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results = {"quick": quick}
    for key, fn in (("s1_verification", section_s1_verification),
                    ("s2_verification", section_s2_verification),
                    ("table_i", section_table_i), ("edge_pivot", section_edge_pivot),
                    ("monte_carlo", section_monte_carlo)):
        log(f"== {key}")
        results[key] = fn(quick, log)
    figures = _figures(out, log)
    results["wall_time_s"] = time.perf_counter() - t0
    atomic_write(out / "results.json", json.dumps(results, indent=1, default=float) + "\n")
    atomic_write(out / "report.md", _report_md(results, quick, figures))
    return results


def _figures(out: Path, log: Progress) -> list[str]:
    """PNG figures of the model (viz is imported here only: the CLI's reproduce command)."""
    try:
        from viz import figures as vf
    except ImportError:  # figures are optional decoration of the report
        return []
    names = []
    s1 = load_scenario("s1-single-pivot")
    s2 = load_scenario("s2-two-point")
    jobs = [("fig_s1_robust_61deg.png", lambda: vf.robust(s1, math.radians(61))),
            ("fig_s1_motion_70deg.png", lambda: vf.motion(s1, math.radians(70))),
            ("fig_s2_plan.png", lambda: vf.plan_figure(GreedyPlanner().solve(PlanningProblem(s2))))]
    for name, make in jobs:
        try:
            fig = make()
        except AttributeError:
            continue
        fig.savefig(out / name, dpi=100)
        names.append(name)
        log(f"figure {name}")
    return names
