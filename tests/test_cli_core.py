"""The ``scenarios``, ``cone`` and ``show`` commands (INTERFACES.md cone query)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def run(*args):
    return subprocess.run([sys.executable, "-m", "rrt_inhand", *args], capture_output=True,
                          text=True)


def test_scenarios_lists_every_builtin():
    out = run("scenarios")
    assert out.returncode == 0
    names = [line.split()[0] for line in out.stdout.splitlines()]
    for n in ("s1-single-pivot", "s1-low-friction", "s1-heavy", "s2-two-point", "s3-edge-pivot",
              "m1-pivot-then-lean"):
        assert n in names


def test_cone_json_matches_interfaces_example():
    # INTERFACES.md: the example numbers are S1 at 70 deg
    out = run("cone", "s1-single-pivot", "--angle-deg", "70", "--json")
    assert out.returncode == 0
    q = json.loads(out.stdout)
    assert set(q) == {"angle_deg", "grasp", "nominal", "linear", "robust"}
    assert q["angle_deg"] == 70.0 and q["grasp"] == [0.06, 0.01]
    for key, (lo, hi) in {"nominal": (-100.33, -11.62), "linear": (-100.14, -11.62)}.items():
        assert q[key]["feasible"] is True
        assert q[key]["cone_deg"] == pytest.approx([lo, hi], abs=0.01)
    # the example's robust numbers are the vertex rule's; the default (sound) cone lies inside
    # them (measured [-96.735, -14.588])
    vert = json.loads(run("cone", "s1-single-pivot", "--angle-deg", "70", "--json",
                          "--robust-method", "vertex").stdout)["robust"]
    assert vert["method"] == "vertex" and vert["cone_deg"] == pytest.approx([-96.73, -14.55],
                                                                           abs=0.01)
    lo, hi = q["robust"]["cone_deg"]
    assert q["robust"]["method"] == "sound"
    assert vert["cone_deg"][0] - 1e-6 <= lo < hi <= vert["cone_deg"][1] + 1e-6


def test_cone_defaults_and_empty_cone_is_null():
    out = run("cone", "s1-low-friction", "--json")
    q = json.loads(out.stdout)
    assert out.returncode == 0 and q["angle_deg"] == 90.0
    assert q["nominal"] == {"feasible": False, "cone_deg": None,
                            "reason": q["nominal"]["reason"]}


def test_cone_grasp_override_and_box_method():
    out = run("cone", "s1-single-pivot", "--angle-deg", "61", "--grasp", "0.06", "0.01",
              "--json", "--robust-method", "box")
    q = json.loads(out.stdout)
    vert = json.loads(run("cone", "s1-single-pivot", "--angle-deg", "61", "--json",
                          "--robust-method", "vertex").stdout)
    lo_b, hi_b = q["robust"]["cone_deg"]
    lo_v, hi_v = vert["robust"]["cone_deg"]
    assert lo_b > lo_v + 0.5 and hi_b <= hi_v + 1e-9  # the vertex rule is 1.06 deg too wide here
    sound = json.loads(run("cone", "s1-single-pivot", "--angle-deg", "61", "--json").stdout)
    lo_s, hi_s = sound["robust"]["cone_deg"]
    # true worst case [-24.650, -23.177] (tests/test_sound_cones.py): sound within 0.04 deg
    assert -24.651 < lo_s < -24.60 and hi_s == pytest.approx(-23.177, abs=1e-3)


def test_cone_table_is_readable():
    out = run("cone", "s1-single-pivot", "--angle-deg", "70")
    lines = out.stdout.splitlines()
    assert "width deg" in lines[1]
    nominal = lines[2].split()
    assert nominal[:2] == ["nominal", "yes"]
    assert float(nominal[2]) == pytest.approx(-100.325, abs=1e-3)
    assert float(nominal[4]) == pytest.approx(88.709, abs=1e-3)


def test_unknown_command_exit_2():
    out = run("frobnicate")
    assert out.returncode == 2 and "Traceback" not in out.stderr
