"""Each bad-scenario error of INTERFACES.md: one line naming the key, exit code 2, no traceback."""

from __future__ import annotations

import copy
import math
import subprocess
import sys

import pytest
import tomli_w

from contact_modes import Scenario, ScenarioError, motion_cone_result
from rrt_inhand.scenario_io import load_scenario, load_scenario_dict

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
                        "surfaces.table.normal"),
    "negative friction": (lambda d: d["surfaces"][0].update(friction=-0.1),
                          "surfaces.table.friction"),
    "unknown surface name": (lambda d: d["mode"]["contacts"][0].update(surface="floor"),
                             "mode.contacts.0.surface"),
    "CoM outside the object": (lambda d: d["object"].update(com=[0.3, 0.041]), "object.com"),
    "grasp cannot hold": (lambda d: d["grasp"].update(force=0.05), "grasp.force"),
    "bad slide": (lambda d: d["mode"]["contacts"][0].update(slide=2), "mode.contacts.slide"),
    "unknown uncertainty key": (lambda d: d["uncertainty"].update({"object.colour": 1.0}),
                                "uncertainty.object.colour"),
    "bad rotation": (lambda d: d["mode"].update(rotation="left"), "mode.rotation"),
    "not a number": (lambda d: d["object"].update(mass="heavy"), "object.mass"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_scenario_names_the_key(case):
    fn, key = CASES[case]
    with pytest.raises(ScenarioError) as ei:
        Scenario.from_dict(_mut(fn))
    assert ei.value.key == key
    msg = str(ei.value)
    assert msg.startswith(key) and "expected" in msg and "\n" not in msg


@pytest.mark.parametrize("case", ["missing key", "non-unit normal", "grasp cannot hold"])
def test_cli_bad_scenario_exit_2_without_traceback(tmp_path, case):
    fn, key = CASES[case]
    p = tmp_path / "bad.toml"
    p.write_text(tomli_w.dumps(_mut(fn)))
    out = subprocess.run([sys.executable, "-m", "rrt_inhand", "cone", str(p), "--json"],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0]


def test_cli_broken_toml_and_missing_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("name = \n[object")
    for arg in (str(p), str(tmp_path / "nope.toml")):
        out = subprocess.run([sys.executable, "-m", "rrt_inhand", "cone", arg],
                             capture_output=True, text=True)
        assert out.returncode == 2 and "Traceback" not in out.stderr
        assert len(out.stderr.strip().splitlines()) == 1


def test_cannot_hold_at_other_angles_is_an_empty_cone_with_reason():
    # INTERFACES: at other angles a cone query where the grasp cannot hold returns an empty cone
    d = _mut(lambda d: d["grasp"].update(force=6.0))
    scn = Scenario.from_dict(d)  # holds at the start angle (89 deg: small gravity moment)
    res = motion_cone_result(scn, math.radians(0.0))
    assert res.cone is None and "cannot hold" in res.reason


def test_builtin_names_accepted_wherever_a_path_is(s1):
    assert load_scenario("s1-single-pivot") == s1
