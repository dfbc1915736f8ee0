"""The ``figure`` and ``view`` commands: files written, exit codes, and the viewer's life cycle."""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import matplotlib.image as mpimg
import numpy as np
import pytest

from rrt_inhand import GreedyPlanner, PlanningProblem
from rrt_inhand.cli import main

try:
    import psutil
except ImportError:  # optional: fall back to /proc
    psutil = None


def run(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "rrt_inhand", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory, s2):
    plan = GreedyPlanner().solve(PlanningProblem(s2))
    path = tmp_path_factory.mktemp("plan") / "s2.json"
    plan.save(path)
    return path, plan


@pytest.fixture(scope="module")
def tree_file(plan_file):
    """A small tree along the plan: its step states as a chain, solution = the whole chain."""
    path, plan = plan_file
    states = [[s.angle, *s.grasp] for s in plan.steps]
    world = [list(s.gripper_world) for s in plan.steps]
    d = {"vertices": states, "edges": [[i, i + 1] for i in range(len(states) - 1)],
         "edge_paths": [[world[i], world[i + 1]] for i in range(len(states) - 1)],
         "solution": list(range(len(states)))}
    out = path.with_name("tree.json")
    out.write_text(json.dumps(d))
    return out


def test_rrt_inhand_and_its_parser_never_import_viz():
    code = ("import sys, rrt_inhand, rrt_inhand.cli as c\n"
            "p = c.build_parser()\n"
            "assert {'figure', 'view'} <= set(p._subparsers._group_actions[0].choices)\n"
            "bad = [m for m in sys.modules if m == 'viz' or m.startswith(('viz.', 'matplotlib', "
            "'meshcat', 'numpy', 'ompl', 'numba'))]\n"
            "assert not bad, bad\n"
            "import viz.figures\n"
            "assert 'matplotlib.pyplot' not in sys.modules  # figures use no pyplot state\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr


# ------------------------------------------------------------------------------------------
# figure
# ------------------------------------------------------------------------------------------

def test_figure_command_writes_a_png(tmp_path):
    out_png = tmp_path / "heavy.png"
    r = run("figure", "motion", "s1-heavy", "--angle-deg", "70", "--out", str(out_png),
            "--dpi", "50")
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip() == f"wrote {out_png}"
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(out_png)[..., :3]
    assert img.shape[0] > 100 and img.shape[1] > 200
    assert np.mean(np.any(img < 0.97, axis=-1)) > 0.04 and img.std() > 0.06


def test_figure_bad_scenario_exits_2_without_traceback(tmp_path):
    out_png = tmp_path / "x.png"
    r = run("figure", "wrench", "no-such-scenario", "--out", str(out_png))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stderr.splitlines()[-1].startswith("rrt-inhand: error: (scenario)")
    assert not out_png.exists()


@pytest.mark.parametrize("kind, argv, message", [
    ("plan", ["figure", "plan", "{missing}", "--out", "{png}"], "no such plan file"),
    ("plan", ["figure", "plan", "{plan}", "--out", "{png}", "--angle-deg", "70"], "do not apply"),
    ("scenario", ["figure", "robust", "s1-single-pivot", "--out", "{dir}/x.jpg"], ".png or .pdf"),
    ("scenario", ["figure", "motion", "s1-single-pivot", "--out", "{png}", "--grasp", "1", "1"],
     "on the object"),
    ("scenario", ["figure", "wrench", "s1-single-pivot", "--out", "{png}", "--angle-deg", "inf"],
     "not a finite number"),
    ("scenario", ["figure", "wrench", "s1-single-pivot", "--out", "{png}", "--dpi", "5"],
     "outside [10, 1200]"),
    ("plan", ["figure", "plan", "{scenario_as_plan}", "--out", "{png}"], "not valid JSON"),
])
def test_figure_bad_input_exits_2(kind, argv, message, tmp_path, plan_file, capsys):
    toml = tmp_path / "s.toml"
    toml.write_text("name = 'x'\n")
    fill = {"missing": str(tmp_path / "missing.json"), "png": str(tmp_path / "x.png"),
            "plan": str(plan_file[0]), "dir": str(tmp_path), "scenario_as_plan": str(toml)}
    code = main([a.format(**fill) for a in argv])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("rrt-inhand: error: ") and message in err
    assert len(err.strip().splitlines()) <= 2 and "Traceback" not in err
    assert not (tmp_path / "x.png").exists()


def test_figure_unknown_kind_is_an_argparse_error(capsys):
    assert main(["figure", "torque", "s1-single-pivot", "--out", "x.png"]) == 2
    err = capsys.readouterr().err
    assert "invalid choice" in err and len(err.strip().splitlines()) == 1


def test_figure_plan_in_process(tmp_path, plan_file, capsys):
    png = tmp_path / "plan.png"
    assert main(["figure", "plan", str(plan_file[0]), "--out", str(png), "--dpi", "40"]) == 0
    assert png.stat().st_size > 5000


# ------------------------------------------------------------------------------------------
# view
# ------------------------------------------------------------------------------------------

def test_view_html_writes_a_self_contained_page(tmp_path, plan_file, tree_file, capsys):
    page = tmp_path / "plan.html"
    assert main(["view", str(plan_file[0]), "--tree", str(tree_file), "--html", str(page)]) == 0
    text = page.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and "new MeshCat.Viewer" in text
    assert "http://" not in text.split("<script>")[0]  # nothing fetched from a server
    assert len(re.findall(r'^"[A-Za-z0-9+/=]+",?$', text, flags=re.M)) > 10  # the commands
    assert "s2-two-point" in text
    assert capsys.readouterr().err.strip() == f"wrote {page}"


def test_view_bad_tree_exits_2(tmp_path, plan_file, capsys):
    bad = tmp_path / "tree.json"
    bad.write_text(json.dumps({"vertices": "nope", "edges": []}))
    assert main(["view", str(plan_file[0]), "--tree", str(bad), "--html",
                 str(tmp_path / "p.html")]) == 2
    assert "vertices" in capsys.readouterr().err
    assert main(["view", str(tmp_path / "missing.json"), "--html", str(tmp_path / "p.html")]) == 2
    assert not (tmp_path / "p.html").exists()


def children_of(pid: int) -> list[int]:
    if psutil is not None:
        return [c.pid for c in psutil.Process(pid).children(recursive=True)]
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat", encoding="utf-8") as fh:
                stat = fh.read()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(d))
    return out


def alive(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie."""
    if psutil is not None:
        try:
            return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return False
    try:
        with open(f"/proc/{pid}/stat", encoding="utf-8") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_view_serves_on_localhost_and_stops_cleanly_on_ctrl_c(plan_file):
    proc = subprocess.Popen([sys.executable, "-m", "rrt_inhand", "view", str(plan_file[0])],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()

    def pump():
        for line in proc.stdout:
            lines.put(line)

    threading.Thread(target=pump, daemon=True).start()
    kids: list[int] = []
    try:
        url = None
        deadline = time.monotonic() + 40.0
        while url is None and time.monotonic() < deadline:
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                assert proc.poll() is None, proc.stderr.read()
                continue
            m = re.search(r"http://127\.0\.0\.1:\d+/\S*", line)
            url = m.group(0) if m else None
        assert url is not None, "no URL printed within 40 s"
        assert url.endswith("/rrt-inhand/"), url  # the project's page, not meshcat's /static/
        with urllib.request.urlopen(url, timeout=10) as resp:
            assert resp.status == 200
            page = resp.read()
            assert b"<html" in page.lower() and b'id="rrt-side"' in page
        kids = children_of(proc.pid)
        assert kids and all(alive(k) for k in kids)  # the meshcat server
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        assert "stopping the meshcat viewer" in "".join(_drain(lines))
        assert "Traceback" not in proc.stderr.read()
        gone = time.monotonic() + 5.0
        while any(alive(k) for k in kids) and time.monotonic() < gone:
            time.sleep(0.1)
        assert not any(alive(k) for k in kids), "meshcat server left behind"
        with pytest.raises(urllib.error.URLError):
            urllib.request.urlopen(url, timeout=2)
    finally:  # never leave what this test started
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        for k in kids:
            if alive(k):
                os.kill(k, signal.SIGKILL)
        for f in (proc.stdout, proc.stderr):
            f.close()


def _drain(q: queue.Queue) -> list[str]:
    out, end = [], time.monotonic() + 2.0
    while time.monotonic() < end:
        try:
            out.append(q.get(timeout=0.2))
        except queue.Empty:
            if out:
                break
    return out

