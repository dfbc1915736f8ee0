"""One angle normalisation in every printed cone (``cone``, ``modes``, ``show``) and
``view --png``."""

from __future__ import annotations

import json
import math
import os
import re

import numpy as np
import pytest

from contact_modes import motion_cone
from rrt_inhand.cli import main
from rrt_inhand.formats.angles import cone_deg, direction_deg

NUM = r"-?\d+\.\d+"


def test_cone_deg_puts_lo_in_the_half_open_circle():
    # [-pi, -pi + 0.2 rad]: lo = -180 is outside (-180, 180], so it is printed as 180
    assert cone_deg(-math.pi, -math.pi + 0.2) == (180.0, round(180.0 + math.degrees(0.2), 6))
    # a lo that rounds to -180 at 6 decimals is 180 too, the width is kept
    assert cone_deg(math.radians(-179.9999999), math.radians(-170.0)) == (180.0, 190.0)
    # lo beyond +180 wraps down, hi follows by the width
    lo, hi = cone_deg(4.0, 4.5)
    assert lo == pytest.approx(math.degrees(4.0) - 360.0, abs=1e-6)
    assert hi - lo == pytest.approx(math.degrees(0.5), abs=1e-6)
    assert cone_deg(-1e-12, 0.5)[0] == 0.0 and math.copysign(1.0, cone_deg(-1e-12, 0.5)[0]) > 0
    # a direction inside the cone is printed between its edges
    assert direction_deg(math.radians(-175.0), 180.0, 192.0) == pytest.approx(185.0)
    assert direction_deg(math.radians(10.0), -30.0, 20.0) == pytest.approx(10.0)
    # on the lo edge up to rounding: still printed next to lo, not 360 deg away
    assert direction_deg(math.radians(-136.4550001), -136.455, -58.725) == pytest.approx(
        -136.455, abs=1e-6)


def test_modes_prints_every_cone_with_lo_in_range(m1, capsys):
    # the case: M1 at 60 deg, where cw slide- on the table meets the two-contact mode
    assert main(["modes", "m1-pivot-then-lean", "--angle-deg", "60", "--json"]) == 0
    q = json.loads(capsys.readouterr().out)
    cones = [(m["label"], m[k]["cone_deg"]) for m in q["modes"] for k in ("nominal", "robust")
             if k in m and m[k]["feasible"]]
    assert len(cones) >= 4
    for _, (lo, hi) in cones:
        assert -180.0 < lo <= 180.0 and hi >= lo
    # the two-contact modes' widths are the exact cone's (independent query, MECHANICS 5)
    from rrt_inhand.formats.scenario import mode_from_dict

    for m in q["modes"]:
        mode = mode_from_dict(m["mode"])
        if len(mode.contacts) != 2:
            continue
        ref = motion_cone(m1, math.radians(60.0), m1.grasp.position, mode)
        lo, hi = m["nominal"]["cone_deg"]
        assert hi - lo == pytest.approx(math.degrees(ref.hi - ref.lo), abs=2e-6)
    # the table prints the JSON's numbers
    assert main(["modes", "m1-pivot-then-lean", "--angle-deg", "60"]) == 0
    table = capsys.readouterr().out
    for label, (lo, hi) in cones:
        row = next(line for line in table.splitlines() if line.startswith(label + " "))
        assert f"[{lo:8.3f}, {hi:8.3f}]" in row


def test_cone_json_and_table_agree(capsys):
    assert main(["cone", "s1-single-pivot", "--angle-deg", "70", "--json"]) == 0
    q = json.loads(capsys.readouterr().out)
    # paper Fig. 4 / MECHANICS 9: about -100.33 to -11.62 deg at 70 deg
    lo, hi = q["nominal"]["cone_deg"]
    assert lo == pytest.approx(-100.33, abs=0.01) and hi == pytest.approx(-11.62, abs=0.01)
    assert main(["cone", "s1-single-pivot", "--angle-deg", "70"]) == 0
    row = next(r for r in capsys.readouterr().out.splitlines() if r.startswith("nominal"))
    assert [float(x) for x in re.findall(NUM, row)][:2] == [round(lo, 3), round(hi, 3)]


def test_show_prints_directions_inside_their_cones(tmp_path, s2, capsys):
    from rrt_inhand import GreedyPlanner, PlanningProblem

    plan = GreedyPlanner().solve(PlanningProblem(s2))
    path = tmp_path / "p.json"
    plan.save(path)
    assert main(["show", str(path), "--steps"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()
            if re.match(r"^\s*\d+\s", line)]
    assert len(rows) == len(plan.steps)
    for (_, _, _, _, d, lo, hi, margin), st in zip(rows, plan.steps, strict=True):
        d, lo, hi = float(d), float(lo), float(hi)
        assert -180.0 < lo <= 180.0 and lo - 1e-3 <= d <= hi + 1e-3
        assert min(d - lo, hi - d) == pytest.approx(float(margin), abs=2e-3)
        assert hi - lo == pytest.approx(math.degrees(st.cone[1] - st.cone[0]), abs=2e-3)


@pytest.fixture(scope="module")
def plan_path(tmp_path_factory, s2):
    from rrt_inhand import GreedyPlanner, PlanningProblem

    path = tmp_path_factory.mktemp("png") / "s2.json"
    GreedyPlanner().solve(PlanningProblem(s2)).save(path)
    return path


@pytest.mark.chromium
@pytest.mark.skipif(not os.path.exists("/usr/bin/chromium"), reason="no headless Chromium")
def test_view_png_renders_the_page(plan_path, tmp_path, capsys):
    from PIL import Image

    png = tmp_path / "v.png"
    assert main(["view", str(plan_path), "--png", str(png), "--at-time", "2", "--size",
                 "640", "400"]) == 0
    assert capsys.readouterr().err.strip() == f"wrote {png}"
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape == (400, 640, 3)
    # the object's default colour (Style.object_color 0x3B6FB6) is in the drawing
    assert (np.abs(img - [0x3B, 0x6F, 0xB6]).max(axis=2) < 20).sum() > 300


def test_view_png_without_chromium_is_one_line(plan_path, tmp_path, capsys, monkeypatch):
    import viz.html

    monkeypatch.setattr(viz.html, "chromium_path", lambda: None)
    assert main(["view", str(plan_path), "--png", str(tmp_path / "v.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("rrt-inhand: error: headless Chromium not found (install the Debian "
                   "package 'chromium')")
    assert not (tmp_path / "v.png").exists()
