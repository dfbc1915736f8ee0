"""``rrt-inhand reproduce --quick``: every section runs and the qualitative results hold."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytest.importorskip("mujoco")
pytestmark = [pytest.mark.mujoco, pytest.mark.slow]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    r = subprocess.run([sys.executable, "-m", "rrt_inhand", "reproduce", "--quick", "--out",
                        str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return out, json.loads((out / "results.json").read_text()), (out / "report.md").read_text()


def test_s1_verification(report):
    _, r, _ = report
    a = r["s1_verification"]
    # paper Sec. V-A: the model says infeasible on mu = 0.1 and no direction pivots with sticking
    assert a["model_feasible_mu_0.1_at_90deg"] is False
    assert len(a["trials_mu_0.1"]) == 10 and a["n_pivoted_with_sticking"] == 0
    assert a["robust_plan_mu_0.25"]["outcome"] == "success"


def test_s2_verification(report):
    _, r, _ = report
    b = r["s2_verification"]
    assert b["model_feasible_at_0deg"] is False
    assert b["n_separated"] == 6  # paper: contact separated in all six trials
    assert b["plan_from_38deg"]["outcome"] == "success"


def test_table_i_corners_robust_keeps_the_contact_where_naive_loses_it(report):
    _, r, _ = report
    cells = r["table_i"]["cells"]
    assert {(c["paper_x_mm"], c["paper_y_mm"]) for c in cells} == {(-2, -2), (-2, 2), (2, -2),
                                                                     (2, 2)}
    naive = {(c["paper_x_mm"], c["paper_y_mm"]): c["max_slip_mm"] for c in cells
             if c["planner"] == "naive"}
    robust = {(c["paper_x_mm"], c["paper_y_mm"]): c["max_slip_mm"] for c in cells
              if c["planner"] == "robust"}
    for k in naive:
        assert robust[k] < 0.1 < 1.0 < naive[k], k


def test_monte_carlo_robust_at_least_naive(report):
    _, r, _ = report
    by = {}
    for row in r["monte_carlo"]["rows"]:
        assert row["draws"] >= 1000
        by.setdefault(row["scenario"], {})[row["planner"]] = row["fraction"]
    assert set(by) == {"s1-single-pivot", "s2-two-point", "s3-edge-pivot-uncertain",
                       "m1-pivot-then-lean"}
    for v in by.values():
        assert v["robust"] >= v["naive"]


def test_report_has_every_section_and_figures(report):
    out, r, md = report
    for head in ("## 1.", "## 2.", "## 3. Table I", "## 4. Edge pivot", "## 5. Monte Carlo"):
        assert head in md
    assert "paper's x and y are this project's y and x" in md
    assert r["edge_pivot"]["n_trials"] >= 2
    pngs = list(out.glob("*.png"))
    assert len(pngs) >= 1 and all(p.stat().st_size > 5000 for p in pngs)
