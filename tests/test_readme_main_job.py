"""The README's first command (the main job) works as written, and its outputs are real."""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path

from rrt_inhand import load_plan

README = Path(__file__).resolve().parents[1] / "README.md"


def _main_job() -> list[str]:
    lines = README.read_text().split("```bash", 1)[1].split("```", 1)[0].strip().splitlines()
    first = lines[0]
    assert first.startswith('pip install -e ".[all]" && rrt-inhand plan ')
    return shlex.split(first.split("&&", 1)[1])


def test_readme_main_job(tmp_path):
    cmd = _main_job()
    assert cmd[:2] == ["rrt-inhand", "plan"]
    r = subprocess.run([sys.executable, "-m", "rrt_inhand", *cmd[1:]], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    plan = load_plan(out / "plan.json")
    assert plan.scenario.name == "s2-two-point" and plan.robust and len(plan.steps) == 45
    rows = (out / "waypoints.csv").read_text().splitlines()
    assert len(rows) == len(plan.steps) + 2  # header, steps, final
    tree = json.loads((out / "tree.json").read_text())
    assert len(tree["edges"]) >= len(tree["solution"]) - 1 >= 1
    page = (out / "plan.html").read_text()
    # self-contained: the viewer JS is inlined, nothing is fetched from the network
    assert len(page) > 500_000 and "<script" in page
    for attr in ('src="http', "src='http", 'href="http', "href='http"):
        assert attr not in page
