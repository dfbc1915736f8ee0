"""Each bad-scenario error of INTERFACES.md: one line naming the key, exit code 2, no traceback."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys

import pytest
import tomli_w

from contact_modes import motion_cone_result
from rrt_inhand.errors import ScenarioError
from rrt_inhand.formats.scenario import load_scenario, load_scenario_dict, scenario_from_dict

BASE = load_scenario_dict("s1-single-pivot")


def _mut(fn):
    d = copy.deepcopy(BASE)
    fn(d)
    return d


CASES = {
    "missing key": (lambda d: d["object"].pop("mass"), "object.mass"),
    "non-CCW polygon": (lambda d: d["object"].update(vertices=BASE["object"]["vertices"][::-1]),
                        "object.vertices"),
    "self-intersecting polygon": (
        lambda d: d["object"].update(vertices=[[0, 0], [0.2, 0.082], [0.2, 0], [0, 0.082]]),
        "object.vertices"),
    "non-unit normal": (lambda d: d["surfaces"][0].update(normal=[0.0, 2.0]),
                        "surfaces[0].normal"),
    "negative friction": (lambda d: d["surfaces"][0].update(friction=-0.1),
                          "surfaces[0].friction"),
    "unknown surface name": (lambda d: d["mode"]["contacts"][0].update(surface="floor"),
                             "mode.contacts[0].surface"),
    "CoM outside the object": (lambda d: d["object"].update(com=[0.3, 0.041]), "object.com"),
    "bad slide": (lambda d: d["mode"]["contacts"][0].update(slide=2), "mode.contacts[0].slide"),
    "unknown uncertainty key": (lambda d: d["uncertainty"].update({"object.colour": 1.0}),
                                "uncertainty.object.colour"),
    "bad rotation": (lambda d: d["mode"].update(rotation="left"), "mode.rotation"),
    "not a number": (lambda d: d["object"].update(mass="heavy"), "object.mass"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_scenario_names_the_key(case):
    fn, key = CASES[case]
    with pytest.raises(ScenarioError) as ei:
        scenario_from_dict(_mut(fn))
    assert ei.value.key == key
    msg = str(ei.value)
    assert msg.startswith(key) and "expected" in msg and "\n" not in msg


@pytest.mark.parametrize("case", ["missing key", "non-unit normal", "unknown surface name"])
def test_cli_bad_scenario_exit_2_without_traceback(tmp_path, case):
    fn, key = CASES[case]
    p = tmp_path / "bad.toml"
    p.write_text(tomli_w.dumps(_mut(fn)))
    out = subprocess.run([sys.executable, "-m", "rrt_inhand", "cone", str(p), "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0]


def test_grip_that_cannot_hold_is_an_error_for_plan_not_for_cone(tmp_path):
    # paper assumption 3 (G^T D G < 1) is checked where a plan starts, not when a file is read
    from rrt_inhand.planning.problem import PlanningProblem

    scn = scenario_from_dict(_mut(lambda d: d["grasp"].update(force=0.05)))
    with pytest.raises(ScenarioError) as ei:
        PlanningProblem(scn)
    assert ei.value.key == "grasp.force" and "assumption 3" in str(ei.value)
    p = tmp_path / "weak.toml"
    p.write_text(tomli_w.dumps(_mut(lambda d: d["grasp"].update(force=0.05))))
    plan = subprocess.run([sys.executable, "-m", "rrt_inhand", "plan", str(p), "--out",
                           str(tmp_path / "p.json")], capture_output=True, text=True, timeout=120)
    assert plan.returncode == 2 and "grasp.force" in plan.stderr
    assert not (tmp_path / "p.json").exists()
    # the heavy peg holds at 70 deg although its task starts at 89 deg: the query answers
    cone = subprocess.run([sys.executable, "-m", "rrt_inhand", "cone", "s1-heavy", "--angle-deg",
                           "70", "--json"], capture_output=True, text=True, timeout=120)
    assert cone.returncode == 0, cone.stderr
    assert json.loads(cone.stdout)["nominal"]["feasible"] is True


def test_cli_broken_toml_and_missing_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("name = \n[object")
    for arg in (str(p), str(tmp_path / "nope.toml")):
        out = subprocess.run([sys.executable, "-m", "rrt_inhand", "cone", arg],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 2 and "Traceback" not in out.stderr
        assert len(out.stderr.strip().splitlines()) == 1


def test_cannot_hold_at_other_angles_is_an_empty_cone_with_reason():
    # INTERFACES: at other angles a cone query where the grasp cannot hold returns an empty cone
    d = _mut(lambda d: d["grasp"].update(force=6.0))
    scn = scenario_from_dict(d)  # holds at the start angle (89 deg: small gravity moment)
    res = motion_cone_result(scn, math.radians(0.0))
    assert res.cone is None and "cannot hold" in res.reason


def test_builtin_names_accepted_wherever_a_path_is(s1):
    assert load_scenario("s1-single-pivot") == s1
