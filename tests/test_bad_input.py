"""Every class of bad input gets one line naming what is wrong and exit code 2 (README, "Bad
input"); nothing is written and no input file is lost."""

from __future__ import annotations

import copy
import json
import os
import stat

import pytest
import tomli_w

from rrt_inhand.cli import main
from rrt_inhand.errors import PlanFormatError, ScenarioError
from rrt_inhand.formats.files import MAX_FILE_BYTES, atomic_write
from rrt_inhand.formats.plan import plan_from_dict
from rrt_inhand.formats.scenario import load_scenario, load_scenario_dict, scenario_from_dict

BASE = load_scenario_dict("s1-single-pivot")


@pytest.fixture(scope="module")
def s1_plan():
    from rrt_inhand.planning.greedy import GreedyPlanner
    from rrt_inhand.planning.problem import PlanningProblem

    return GreedyPlanner().solve(PlanningProblem(load_scenario("s1-single-pivot")))


def _mut(fn) -> dict:
    d = copy.deepcopy(BASE)
    fn(d)
    return d


def _set(path: str, value):
    """A mutation setting ``d[a][b]...`` (ints index lists)."""
    keys = [int(k) if k.isdigit() else k for k in path.split("/")]

    def fn(d):
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value

    return fn


HUGE = 10 ** 400  # a JSON integer that overflows a float
SQUARE = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.082], [0.0, 0.082]]

# (mutation, key path the error must name, words the message must contain)
CASES = {
    # unknown keys at every level, with a "did you mean" when close
    "unknown top key": (_set("colour", "red"), "colour", "one of"),
    "unknown surface key": (_set("surfaces/0/roughness", 0.1), "surfaces[0].roughness", "one of"),
    "misspelt task key": (_set("task/goal_angle_tolerence_deg", 1.0),
                          "task.goal_angle_tolerence_deg", "did you mean 'goal_angle_tolerance_deg'"),
    "unknown contact key": (_set("mode/contacts/0/normal", [0, 1]), "mode.contacts[0].normal",
                            "one of"),
    "unknown grasp key": (_set("grasp/forse", 20.0), "grasp.forse", "did you mean 'force'"),
    # booleans and strings are never numbers; every number finite and in range
    "bool mass": (_set("object/mass", True), "object.mass", "a number"),
    "string friction": (_set("surfaces/0/friction", "0.25"), "surfaces[0].friction", "a number"),
    "huge int force": (_set("grasp/force", HUGE), "grasp.force", "in (0, 10000]"),
    "nan com": (_set("object/com", [float("nan"), 0.04]), "object.com[0]", "finite"),
    "mass too large": (_set("object/mass", 1000.0), "object.mass", "(0, 100]"),
    "zero mass": (_set("object/mass", 0.0), "object.mass", "(0, 100]"),
    "force too large": (_set("grasp/force", 2e4), "grasp.force", "(0, 10000]"),
    "friction above 10": (_set("surfaces/0/friction", 11.0), "surfaces[0].friction", "[0, 10]"),
    "negative friction": (_set("surfaces/0/friction", -0.1), "surfaces[0].friction", "[0, 10]"),
    "zero grasp friction": (_set("grasp/friction", 0.0), "grasp.friction", "(0, 10]"),
    "length beyond 10 m": (_set("surfaces/0/point", [11.0, 0.0]), "surfaces[0].point[0]",
                           "[-10, 10]"),
    "angle beyond 360": (_set("task/start_angle_deg", 400.0), "task.start_angle_deg",
                         "[-360, 360]"),
    "fingers as float": (_set("grasp/fingers", 2.0), "grasp.fingers", "whole number"),
    "slide as bool": (_set("mode/contacts/0/slide", True), "mode.contacts[0].slide",
                      "whole number"),
    "bad rotation": (_set("mode/rotation", "left"), "mode.rotation", '"cw" or "ccw"'),
    "non-unit normal": (_set("surfaces/0/normal", [0.0, 2.0]), "surfaces[0].normal",
                        "unit vector"),
    # geometry
    "clockwise polygon": (_set("object/vertices", SQUARE[::-1]), "object.vertices",
                          "counter-clockwise"),
    "self-intersecting": (_set("object/vertices", [[0, 0], [0.2, 0.082], [0.2, 0], [0, 0.082]]),
                          "object.vertices", "simple"),
    "65 vertices": (_set("object/vertices", [[0.1 * i / 64, (i % 2) * 0.01] for i in range(65)]),
                    "object.vertices", "at most 64"),
    "two vertices": (_set("object/vertices", SQUARE[:2]), "object.vertices", "at least 3"),
    "com off the object": (_set("object/com", [0.3, 0.041]), "object.com", "on the object"),
    "grasp off the object": (_set("grasp/position", [0.06, 0.2]), "grasp.position",
                             "on the object"),
    "goal grasp off the object": (_set("task/goal_grasp", [0.5, 0.0]), "task.goal_grasp",
                                  "on the object"),
    "vertex index out of range": (_set("mode/contacts/0/vertex", 7), "mode.contacts[0].vertex",
                                  "[0, 3]"),
    "unknown surface in mode": (_set("mode/contacts/0/surface", "floor"),
                                "mode.contacts[0].surface", "surface name"),
    "duplicate surface name": (lambda d: d["surfaces"].append(dict(d["surfaces"][0])),
                               "surfaces[1].name", "not used by another"),
    # uncertainty
    "negative half-width": (_set("uncertainty/grasp.position", [-0.001, 0.003]),
                            "uncertainty.grasp.position[0]", "[0, 10]"),
    "string half-width": (_set("uncertainty/object.mass", "0.01"), "uncertainty.object.mass",
                          "a number"),
    "unknown uncertain key": (_set("uncertainty/object.colour", 1.0), "uncertainty.object.colour",
                              "one of"),
    "11 uncertain dims": (lambda d: d["uncertainty"].update({
        "object.vertices.0": [0.001, 0.001], "object.vertices.1": [0.001, 0.001],
        "object.vertices.2": [0.001, 0.001], "object.mass": 0.001}),
        "uncertainty", "at most 10 uncertain dimensions"),
    # missing keys
    "missing mass": (lambda d: d["object"].pop("mass"), "object.mass", "missing"),
    "missing task": (lambda d: d.pop("task"), "task", "missing"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_scenario_value_names_its_key(case):
    fn, key, words = CASES[case]
    with pytest.raises(ScenarioError) as ei:
        scenario_from_dict(_mut(fn))
    msg = str(ei.value)
    assert ei.value.key == key, msg
    assert words in msg and "\n" not in msg


def test_valid_edge_values_are_accepted():
    # the bounds themselves are valid: 10 uncertain dims, 64 vertices, friction 0 and 10
    d = _mut(lambda d: d["uncertainty"].update({"object.vertices.0": [0.001, 0.001],
                                                "object.vertices.1": [0.001, 0.001],
                                                "object.mass": 0.001}))
    assert sum(1 for _, hw in scenario_from_dict(d).uncertainty for v in hw if v > 0) == 9
    d["uncertainty"]["object.vertices.2"] = [0.001, 0.0]
    assert len(scenario_from_dict(d).uncertainty) == 6
    d = _mut(_set("surfaces/0/friction", 0.0))
    assert scenario_from_dict(d).surfaces[0].friction == 0.0


def test_bad_scenario_in_a_plan_file_is_a_plan_format_error(s1_plan):
    d = s1_plan.to_dict()
    d["scenario"]["grasp"]["force"] = HUGE
    with pytest.raises(PlanFormatError, match=r"scenario\.grasp\.force"):
        plan_from_dict(d)
    d = s1_plan.to_dict()
    d["segments"][0]["steps"][0]["spin"] = 1
    with pytest.raises(PlanFormatError, match=r"segments\[0\]\.steps\[0\]\.spin: unknown key"):
        plan_from_dict(d)


# ------------------------------------------------------------------------------------------
# files


def _cli(capsys, *argv) -> tuple[int, str]:
    code = main(list(argv))
    err = capsys.readouterr().err
    return code, err


def test_scenario_files_must_be_regular_utf8_and_small(tmp_path, capsys):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # opening it for reading would block: it must be refused unopened
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (MAX_FILE_BYTES + 1))
    latin = tmp_path / "latin.toml"
    latin.write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    folder = tmp_path / "dir.toml"
    folder.mkdir()
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 500 + "]" * 500 + "\n")
    broken = tmp_path / "broken.toml"
    broken.write_text("name = \n[object")
    for path, words in ((fifo, "not a regular file"), (big, "at most 10485760 bytes"),
                        (latin, "not UTF-8"), (folder, "is a directory"),
                        (deep, "nested deeper than 32"), (broken, "not valid TOML"),
                        (tmp_path / "none.toml", "no such scenario file")):
        code, err = _cli(capsys, "cone", str(path))
        assert code == 2, (path, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and words in lines[0] and "Traceback" not in err, err


def test_unknown_builtin_name_suggests_the_close_one(capsys):
    code, err = _cli(capsys, "cone", "s1-single-pivt")
    assert code == 2 and "did you mean 's1-single-pivot'" in err


# ------------------------------------------------------------------------------------------
# options: validated by the parser, one line, exit 2, before any work


@pytest.mark.parametrize("argv, words", [
    (["plan", "s1-single-pivot", "--out", "{d}/p.json", "--time-limit", "0"], "(0, 86400]"),
    (["plan", "s1-single-pivot", "--out", "{d}/p.json", "--time-limit", "inf"], "not a finite"),
    (["plan", "s1-single-pivot", "--out", "{d}/p.json", "--time-limit", "nan"], "not a finite"),
    (["plan", "s1-single-pivot", "--out", "{d}/p.json", "--iterations", "0"], "[1, "),
    (["plan", "s1-single-pivot", "--out", "{d}/p.json", "--seed", "-1"], "[0, 4294967295]"),
    (["plan", "s1-single-pivot", "--out", "{d}/p.json", "--seed", str(2 ** 32)], "[0, 4294967295]"),
    (["plan", "s1-single-pivot", "--out", "{d}/p.json", "--seed", "1.5"], "not a whole number"),
    (["plan", "s1-single-pivot", "--out", "{d}/p.txt"], "ending in .json"),
    (["plan", "s1-single-pivot", "--out", "{d}/p.json", "--graph", "{d}/g.txt"],
     "ending in .json or .graphml"),
    (["plan", "s1-single-pivot", "--out", "{d}/p.json", "--csv", "{d}/w.json"], "ending in .csv"),
    (["plan", "s1-single-pivot", "--out", "{d}/p.json", "--html", "{d}/p.htm"], "ending in .html"),
    (["cone", "s1-single-pivot", "--angle-deg", "nan"], "not a finite number"),
    (["cone", "s1-single-pivot", "--angle-deg", "1e400"], "not a finite number"),
    (["cone", "s1-single-pivot", "--angle-deg", "720"], "[-360, 360]"),
    (["cone", "s1-single-pivot", "--grasp", "0.06"], "expected 2 arguments"),
    (["cone", "s1-single-pivot", "--grasp", "0.06", "0.5"], "on the object"),
    (["execute", "{d}/p.json", "--rate", "5000"], "[1, 2000]"),
    (["execute", "{d}/p.json", "--rate", "0.5"], "[1, 2000]"),
    (["execute", "{d}/p.json", "--max-speed", "0"], "(0, 1]"),
    (["execute", "{d}/p.json", "--max-speed", "5"], "(0, 1]"),
    (["execute", "{d}/p.json", "--max-accel", "-1"], "(0, 10]"),
    (["execute", "{d}/p.json", "--report", "{d}/r.txt"], "ending in .json"),
    (["figure", "motion", "s1-single-pivot", "--out", "{d}/f.gif"], "ending in .png"),
])
def test_bad_options_are_one_line_and_exit_2(tmp_path, capsys, argv, words):
    code, err = _cli(capsys, *[a.format(d=tmp_path) for a in argv])
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], err
    assert not any(tmp_path.iterdir())  # nothing written


def test_out_never_replaces_a_device_fifo_directory_or_the_input(tmp_path, capsys):
    dev = tmp_path / "dev.json"
    os.mknod(dev, 0o600 | stat.S_IFCHR, os.makedev(1, 3))  # a character device (/dev/null's)
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    folder = tmp_path / "dir.json"
    folder.mkdir()
    scn = tmp_path / "s.toml"
    scn.write_text(tomli_w.dumps(BASE))
    for target in (dev, fifo, folder):
        code, err = _cli(capsys, "plan", "s1-single-pivot", "--out", str(target))
        assert code == 2 and "not a regular file" in err
    assert stat.S_ISCHR(os.stat(dev).st_mode) and stat.S_ISFIFO(os.stat(fifo).st_mode)
    # the input file itself, and the same file named twice
    code, err = _cli(capsys, "figure", "motion", str(scn), "--out", str(tmp_path / "f.png"))
    assert code == 0
    plan = tmp_path / "p.json"
    code, err = _cli(capsys, "plan", "s1-single-pivot", "--planner", "greedy", "--out", str(plan),
                     "--tree", str(plan))
    assert code == 2 and "named twice" in err
    assert not plan.exists()
    code, _ = _cli(capsys, "plan", "s1-single-pivot", "--planner", "greedy", "--out", str(plan))
    assert code == 0
    before = plan.read_bytes()
    code, err = _cli(capsys, "execute", str(plan), "--robot", "kinematic", "--report", str(plan))
    assert code == 2 and "is an input file" in err
    assert plan.read_bytes() == before


def test_atomic_write_refuses_non_regular_targets_and_keeps_the_old_file(tmp_path):
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="not a regular file"):
        atomic_write(fifo, "{}")
    f = tmp_path / "keep.json"
    f.write_text("old")

    with pytest.raises(TypeError):
        atomic_write(f, 12345)  # type: ignore[arg-type]  # the write fails half-way
    assert f.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_grasp_option_must_lie_on_the_object_for_modes_too(capsys):
    code, err = _cli(capsys, "modes", "s1-single-pivot", "--grasp", "0.5", "0.5")
    assert code == 2 and "--grasp" in err and "on the object" in err


def test_plan_json_with_nan_or_huge_numbers(tmp_path, s1_plan, capsys):
    text = s1_plan.to_json().replace('"angle": ', '"angle": NaN, "x": ', 1)
    p = tmp_path / "nan.json"
    p.write_text(text)
    code, err = _cli(capsys, "show", str(p))
    assert code == 2 and "not valid JSON" in err
    d = s1_plan.to_dict()
    d["segments"][0]["steps"][0]["angle"] = HUGE
    p.write_text(json.dumps(d))
    code, err = _cli(capsys, "show", str(p))
    assert code == 2 and "segments[0].steps[0].angle" in err


def test_load_scenario_accepts_all_builtins():
    from rrt_inhand.formats.scenario import builtin_scenarios

    for name in builtin_scenarios():
        assert load_scenario(name).name
