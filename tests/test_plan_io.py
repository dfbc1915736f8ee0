"""Plan files: round trip and each validation error (INTERFACES.md, Exported plan)."""

from __future__ import annotations

import csv
import json
import math

import pytest

from rrt_inhand import GreedyPlanner, PlanFormatError, PlanningProblem, load_plan, plan_from_dict


@pytest.fixture(scope="module")
def plan(s2):
    return GreedyPlanner().solve(PlanningProblem(s2))


def test_round_trip(tmp_path, plan):
    p = tmp_path / "plan.json"
    plan.save(p)
    back = load_plan(p)
    assert back.scenario == plan.scenario and back.robust == plan.robust
    assert back.steps == plan.steps and back.final == plan.final
    assert back.to_dict() == json.loads(p.read_text())


def test_file_layout(tmp_path, plan):
    d = json.loads(plan.to_json())
    assert d["format"] == "rrt-inhand-plan" and d["version"] == 1 and d["robust"] is True
    step = d["segments"][0]["steps"][0]
    assert set(step) >= {"angle", "grasp", "gripper_delta", "cone"}
    assert step["angle"] == pytest.approx(math.radians(40))
    # each step's next state is the next step's start; steps at most 1 deg
    angles = [s["angle"] for s in d["segments"][0]["steps"]] + [d["final"]["angle"]]
    assert max(abs(b - a) for a, b in zip(angles, angles[1:], strict=False)) <= math.radians(1) + 1e-12
    assert d["final"]["angle"] == pytest.approx(math.radians(85))


def test_csv_waypoints(tmp_path, plan):
    p = tmp_path / "w.csv"
    plan.save_csv(p)
    rows = list(csv.DictReader(p.open()))
    assert list(rows[0]) == ["time_s", "gripper_x_m", "gripper_y_m", "object_angle_deg", "mode"]
    assert len(rows) == len(plan.steps) + 1
    assert float(rows[0]["time_s"]) == 0 and float(rows[-1]["object_angle_deg"]) == pytest.approx(85)
    times = [float(r["time_s"]) for r in rows]
    assert times == sorted(times)


def _mutated(plan, fn):
    d = json.loads(plan.to_json())
    fn(d)
    return d


ERRORS = {
    "format": (lambda d: d.update(format="something-else"), "format"),
    "version": (lambda d: d.update(version=2), "version"),
    "missing": (lambda d: d.pop("final"), "final"),
    "nan": (lambda d: d["segments"][0]["steps"][3].update(grasp=[float("nan"), 0.0]), "grasp"),
    "degrees": (lambda d: [s.update(angle=math.degrees(s["angle"]))
                           for s in d["segments"][0]["steps"]], "angle"),
    "cone order": (lambda d: d["segments"][0]["steps"][0].update(cone=[1.0, 0.5]), "cone"),
    "bad mode": (lambda d: d["segments"][0]["mode"].update(rotation="up"), "rotation"),
    "scenario": (lambda d: d["scenario"]["object"].pop("mass"), "scenario.object.mass"),
    "robust type": (lambda d: d.update(robust="yes"), "robust"),
}


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_validation_errors(plan, case):
    fn, key = ERRORS[case]
    with pytest.raises(PlanFormatError) as ei:
        plan_from_dict(_mutated(plan, fn))
    assert key in str(ei.value)


def test_not_json_and_missing_file(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(PlanFormatError, match="not valid JSON"):
        load_plan(p)
    with pytest.raises(PlanFormatError, match="no such plan file"):
        load_plan(tmp_path / "missing.json")


def test_atomic_save_keeps_old_file_on_failure(tmp_path, plan, monkeypatch):
    p = tmp_path / "plan.json"
    p.write_text("precious")
    monkeypatch.setattr(type(plan), "to_json", lambda self: (_ for _ in ()).throw(RuntimeError))
    with pytest.raises(RuntimeError):
        plan.save(p)
    assert p.read_text() == "precious"
    assert list(tmp_path.iterdir()) == [p]
