"""``rrt-inhand campaign``: draws, true parameters, both engines row for row, the robust and
naive S1 plans in MuJoCo over the box, outputs, option checks and Ctrl-C.

Draw count of the claim: N_CLAIM = 59 is the smallest n for which n successes out of n give an
exact (Clopper-Pearson) one-sided 95 % lower confidence bound of at least 0.95 on the success
probability: the bound is 0.05 ** (1 / n) (0.9505 at 59, 0.9496 at 58). The first 16 draws are
the vertices of S1's 4-D box (grasp and CoM +-3 mm), the rest uniform.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading

import numpy as np
import pytest

pytest.importorskip("mujoco")
distributed = pytest.importorskip("dask.distributed")
pytest.importorskip("pyarrow")

from contact_modes.cones import box_vertices  # noqa: E402
from rrt_inhand.cli import main  # noqa: E402
from rrt_inhand.experiments.campaign import (  # noqa: E402
    CampaignConfig,
    draw_spec,
    draw_specs,
    read_rows,
    run_campaign,
    sim_parameters,
)
from rrt_inhand.experiments.campaign_figure import success_grid  # noqa: E402
from rrt_inhand.formats.scenario import load_scenario, scenario_to_dict  # noqa: E402

pytestmark = [pytest.mark.campaign, pytest.mark.mujoco]

N_CLAIM = 59
N_LOCAL = 17  # 16 vertices + 1 uniform draw, compared row for row across engines
TIMEOUT = 300  # s, any subprocess or wait


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "rrt_inhand", *args], capture_output=True,
                          text=True, timeout=TIMEOUT)


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    """The robust S1 plan as ``rrt-inhand plan s1-single-pivot`` makes it (RRT, seed 0: in its
    own process, as OMPL's seeding needs) and the naive one of ``--naive --planner greedy``
    (the greedy planner on nominal cones, deterministic: made here)."""
    from rrt_inhand import GreedyPlanner, PlanningProblem

    d = tmp_path_factory.mktemp("plans")
    out = {"robust": d / "robust.json", "naive": d / "naive.json"}
    r = _cli("plan", "s1-single-pivot", "--out", str(out["robust"]))
    assert r.returncode == 0, r.stderr
    s1 = load_scenario("s1-single-pivot")
    GreedyPlanner().solve(PlanningProblem(s1, robust=False)).save(out["naive"])
    return out


@pytest.fixture(scope="module")
def plan_dicts(plans):
    return {k: json.loads(p.read_text()) for k, p in plans.items()}


@pytest.fixture(scope="module")
def scheduler():
    """A 2-worker LocalCluster on loopback, reached through its scheduler address (the
    ``--scheduler`` path)."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        yield cluster.scheduler_address


@pytest.fixture(scope="module")
def campaigns(plan_dicts, scheduler, tmp_path_factory):
    import rrt_inhand.experiments.campaign as campaign

    """N_CLAIM draws of each plan on dask (2 workers), and the first N_LOCAL naive ones
    locally (naive draws end at the break: cheap; draw 16, the first uniform one, ran the
    whole plan when this was written, the vertices all broke the mode)."""
    root = tmp_path_factory.mktemp("campaigns")
    out = {}
    for name, window in (("robust", 64), ("naive", 1)):
        # naive: 2 draws per worker in flight, so the submission window refills 55 times
        cfg = CampaignConfig(draws=N_CLAIM, engine="dask", scheduler=scheduler, seed=7)
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(campaign, "DASK_WINDOW_MIN", window)
            mp.setattr(campaign, "DASK_WINDOW_PER_WORKER", 2)
            s = run_campaign(plan_dicts[name], root / f"{name}-dask", cfg)
        out[f"{name}-dask"] = (s, read_rows(root / f"{name}-dask"), root / f"{name}-dask")
    s = run_campaign(plan_dicts["naive"], root / "naive-local",
                     CampaignConfig(draws=N_LOCAL, engine="local", seed=7))
    out["naive-local"] = (s, read_rows(root / "naive-local"), root / "naive-local")
    return out


# ------------------------------------------------------------------------------------------
# draws and parameters (no simulation)
# ------------------------------------------------------------------------------------------

def test_draws_vertices_first_then_uniform_from_spawned_seeds():
    specs = draw_specs(4, 20, seed=7)
    assert [s.kind for s in specs] == ["vertex"] * 16 + ["uniform"] * 4
    np.testing.assert_array_equal(np.array([s.z for s in specs[:16]]), box_vertices(4))
    assert len({s.z for s in specs[:16]}) == 16
    children = np.random.SeedSequence(7).spawn(20)  # independent recomputation
    for i in range(16, 20):
        z = np.random.default_rng(children[i]).uniform(-1, 1, 4)
        assert specs[i].z == tuple(z)
        assert specs[i].seed == int(children[i].generate_state(1)[0])
    # draw i depends on (seed, i) only, not on the number of draws
    assert draw_specs(4, 17, seed=7) == specs[:17]
    assert draw_specs(4, 20, seed=8)[16].z != specs[16].z
    assert draw_specs(0, 3, seed=0)[0].z == ()
    far = np.random.SeedSequence(7).spawn(301)[300]
    assert draw_spec(4, 300, seed=7).z == tuple(np.random.default_rng(far).uniform(-1, 1, 4))


def _start(scenario: dict) -> dict:
    """A plan's ``start`` for the scenario's task start."""
    from contact_modes.geometry import rot
    from contact_modes.kinematics import initial_state

    st = initial_state(load_scenario(scenario["name"]))
    g = np.asarray(st.origin) + rot(st.angle) @ np.asarray(st.grasp)
    return {"angle": st.angle, "grasp": list(st.grasp), "gripper_world": g.tolist()}


def test_true_parameters_from_box_coordinates(plan_dicts):
    plan = plan_dicts["robust"]
    g0 = plan["start"]["grasp"]
    opts, true_scn, values = sim_parameters(plan["scenario"], plan["start"], (1.0, -1.0, 0.5, 0.0))
    # S1: grasp +-3 mm, CoM (0.1, 0.041) +-3 mm (s1-single-pivot.toml)
    assert opts["true_grasp"] == pytest.approx((g0[0] + 0.003, g0[1] - 0.003), abs=1e-12)
    assert opts["true_com"] == pytest.approx((0.1015, 0.041), abs=1e-12)
    assert opts["true_mass"] == pytest.approx(0.085)
    assert opts["true_friction"] == {"table": pytest.approx(0.25)}
    assert values == pytest.approx({"grasp.position[0]": g0[0] + 0.003,
                                    "grasp.position[1]": g0[1] - 0.003,
                                    "object.com[0]": 0.1015, "object.com[1]": 0.041})
    assert true_scn == plan["scenario"]
    assert "object_shift" not in opts  # the polygon is the plan's
    # S3: corner friction +- 0.05; S2: vertex 1 x +- 2 mm, the object re-seated on its contacts
    s3 = scenario_to_dict(load_scenario("s3-edge-pivot-uncertain"))
    o3, _, v3 = sim_parameters(s3, _start(s3), (0.0, 0.0, 0.0, -1.0))
    assert o3["true_friction"]["box-edge"] == pytest.approx(
        load_scenario("s3-edge-pivot-uncertain").corners[0].friction - 0.05)
    assert v3["corners.box-edge.friction[0]"] == o3["true_friction"]["box-edge"]
    s2 = scenario_to_dict(load_scenario("s2-two-point"))
    o2, t2, v2 = sim_parameters(s2, _start(s2), (0.0, 0.0, 1.0, 0.0, 0.0))
    assert v2["object.vertices.1[0]"] == t2["object"]["vertices"][1][0] == pytest.approx(0.029)
    assert t2["object"]["vertices"][0] == s2["object"]["vertices"][0]
    # v0 stays on the floor, v1 (moved +2 mm along the object's x, at 40 deg) on the vertical
    # wall: the origin moves by -2 mm cos(40 deg) along world x
    assert o2["object_shift"] == pytest.approx((-0.002 * math.cos(math.radians(40.0)), 0.0),
                                               abs=1e-12)


def test_success_grid_counts_cells():
    zi = np.array([-0.9, -0.8, 0.9, 0.1])
    zj = np.array([-0.9, -0.7, 0.9, -0.1])
    ok = np.array([True, False, True, True])
    g = success_grid(zi, zj, ok, bins=2)  # cells [-1, 0) and [0, 1]; rows zj, columns zi
    assert g[0, 0] == 0.5 and g[1, 1] == 1.0 and g[0, 1] == 1.0 and math.isnan(g[1, 0])


# ------------------------------------------------------------------------------------------
# campaigns in MuJoCo
# ------------------------------------------------------------------------------------------

def test_engines_agree_row_for_row(campaigns):
    _, naive_dask, _ = campaigns["naive-dask"]
    _, naive_local, _ = campaigns["naive-local"]
    assert [r["draw"] for r in naive_dask] == list(range(N_CLAIM))
    assert naive_local == naive_dask[:N_LOCAL]  # every value, bit for bit
    assert [r["kind"] for r in naive_local] == ["vertex"] * 16 + ["uniform"] * (N_LOCAL - 16)
    # rows that ran the whole plan and rows that stopped at the break are both compared
    assert {r["mode_kept"] for r in naive_local} == {True, False}
    # (the robust rows of a 1-worker LocalCluster: test_ctrl_c_cancels_and_keeps_finished_rows)


def test_robust_plan_keeps_its_mode_and_naive_does_not(campaigns):
    from scipy.stats import fisher_exact

    assert 0.05 ** (1 / N_CLAIM) >= 0.95 > 0.05 ** (1 / (N_CLAIM - 1))
    rs, robust, _ = campaigns["robust-dask"]
    ns, naive, _ = campaigns["naive-dask"]
    # "keeps its mode": mode_kept (the executor may also judge the task: success or not)
    k_r = sum(r["mode_kept"] is True for r in robust)
    k_n = sum(r["mode_kept"] is True for r in naive)
    assert k_r / N_CLAIM >= 0.95, rs["counts"]
    assert k_n < k_r, ns["counts"]
    assert rs["mode_kept_rate"] == k_r / N_CLAIM and ns["mode_kept_rate"] == k_n / N_CLAIM
    # and not by chance: one-sided Fisher exact test on the 2 x 2 table
    p = fisher_exact([[k_r, N_CLAIM - k_r], [k_n, N_CLAIM - k_n]], alternative="greater")[1]
    assert p < 1e-3
    # kept mode: contact slip within the executor's 1 mm tolerance, no separation over 0.5 mm
    for r in robust + naive:
        if r["mode_kept"]:
            assert r["contact_slip_m"] <= 1e-3 and r["separation_m"] <= 5e-4
            assert r["setpoints_sent"] == r["setpoints_total"] > 500
        else:
            assert r["outcome"] == "mode_broken"
            assert r["contact_slip_m"] > 1e-3 or r["separation_m"] > 5e-4


def test_outputs(campaigns):
    s, rows, d = campaigns["robust-dask"]
    on_disk = json.loads((d / "summary.json").read_text())
    assert on_disk == s
    assert s["engine"] == "dask" and s["draws"] == N_CLAIM and s["workers"] == 2
    assert sum(s["counts"].values()) == N_CLAIM and s["vertex_draws"] == 16
    assert s["success_rate"] == pytest.approx(s["counts"].get("success", 0) / N_CLAIM)
    assert s["draws_per_s"] == pytest.approx(N_CLAIM / s["wall_time_s"])
    assert s["interrupted"] is False and s["versions"]["dask"] and s["versions"]["mujoco"]
    assert s["box"] == {"grasp.position[0]": 0.003, "grasp.position[1]": 0.003,
                        "object.com[0]": 0.003, "object.com[1]": 0.003}
    assert not (d / "draws.partial.jsonl").exists()
    cols = set(rows[0])
    assert {"draw", "kind", "seed", "outcome", "contact_slip_m", "separation_m",
            "angle_error_deg", "in_hand_slip_error_m", "z.object.com[1]",
            "true.grasp.position[0]"} <= cols
    for r in rows:  # the true values are the box coordinates scaled by the half-widths
        assert r["true.object.com[0]"] == pytest.approx(0.1 + 0.003 * r["z.object.com[0]"])
    png = (d / "success_box.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    w, h = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    assert (w, h) == (1080, 740)  # 3 x 2 panels for the 6 pairs of 4 dimensions at 100 dpi


def test_figure_shows_the_success_fraction_per_cell(campaigns):
    from rrt_inhand.experiments.campaign_figure import success_figure

    _, rows, _ = campaigns["naive-dask"]
    names = ["grasp.position[0]", "grasp.position[1]", "object.com[0]", "object.com[1]"]
    fig = success_figure(rows, names, half_widths=[0.003] * 4)
    images = {im.get_gid(): im for ax in fig.axes for im in ax.get_images()}
    assert len(images) == 6
    ok = np.array([r["outcome"] == "success" for r in rows])
    assert 0 < ok.sum() < len(rows)
    for i, j in [(0, 1), (2, 3)]:
        zi = np.array([r[f"z.{names[i]}"] for r in rows])
        zj = np.array([r[f"z.{names[j]}"] for r in rows])
        shown = np.ma.filled(images[f"grid:{names[i]}|{names[j]}"].get_array(), np.nan)
        np.testing.assert_array_equal(shown, success_grid(zi, zj, ok, 4))
        # the vertices fall in the corner cells, where the naive plan fails
        assert shown[0, 0] < 0.5 and shown[-1, -1] < 0.5
    assert "z, 1 = 3 mm" in fig.axes[0].get_xlabel()


# ------------------------------------------------------------------------------------------
# command line
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("args, message", [
    (["--draws", "0"], "--draws: 0 is outside [1, 100000]"),
    (["--draws", "100001"], "is outside [1, 100000]"),
    (["--draws", "3", "--engine", "dask", "--workers", "65"], "65 is outside [1, 64]"),
    (["--draws", "3", "--workers", "2"], "--workers sets the LocalCluster size"),
    (["--draws", "3", "--scheduler", "not an address"], "is not a scheduler address"),
    (["--draws", "3", "--engine", "ray"], "invalid choice: 'ray'"),
    (["--draws", "3", "--robot", "tcp://127.0.0.1:1"], "invalid choice"),
    (["--draws", "3", "--seed", "-1"], "is outside [0, 4294967295]"),
])
def test_bad_options_one_line_exit_2(plans, tmp_path, capsys, args, message):
    out = tmp_path / "c"
    assert main(["campaign", str(plans["robust"]), *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_cli_bounds_are_the_library_bounds():
    import rrt_inhand.cli.campaign as cli
    import rrt_inhand.experiments.campaign as lib

    assert (cli.MAX_DRAWS, cli.MAX_WORKERS) == (lib.MAX_DRAWS, lib.MAX_WORKERS) == (100_000, 64)


def test_bad_output_dir_or_plan_exit_2(plans, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["campaign", str(plans["robust"]), "--draws", "1", "--out", str(f)]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err
    used = tmp_path / "used"
    used.mkdir()
    (used / "summary.json").write_text("{}")
    assert main(["campaign", str(plans["robust"]), "--draws", "1", "--out", str(used)]) == 2
    assert "already holds a campaign" in capsys.readouterr().err
    assert main(["campaign", str(tmp_path / "none.json"), "--draws", "1",
                 "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rrt-inhand: error:") and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "c").exists()


def test_ctrl_c_cancels_and_keeps_finished_rows(plans, campaigns, tmp_path):
    """SIGINT to the campaign process (dask engine with its own LocalCluster of 1 worker: the
    harder case; the local engine stops the same way, at the draw in progress) once the
    progress line shows finished draws: exit 130 within the timeout, worker processes
    gone, the finished rows written and equal to the uninterrupted 2-worker run's rows."""
    import psutil

    out = tmp_path / "c"
    p = subprocess.Popen([sys.executable, "-m", "rrt_inhand", "campaign", str(plans["robust"]),
                          "--draws", "30", "--engine", "dask", "--workers", "1", "--seed", "7",
                          "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    err: list[str] = []

    def pump():
        for line in p.stderr:
            err.append(line)
            lines.put(line)
        lines.put(None)

    threading.Thread(target=pump, daemon=True).start()
    try:
        while True:
            line = lines.get(timeout=TIMEOUT)
            assert line is not None, "".join(err)
            m = re.match(r"campaign: (\d+)/", line)
            if m and int(m.group(1)) >= 3:  # lines at 0, 3, 6, ... of 30 (not a tty)
                finished = int(m.group(1))
                break
        workers = psutil.Process(p.pid).children(recursive=True)
        assert len(workers) >= 1
        os.kill(p.pid, signal.SIGINT)
        p.wait(timeout=TIMEOUT)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=30)
    assert p.returncode == 130, "".join(err)
    _, alive = psutil.wait_procs(workers, timeout=30)
    assert not alive
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and finished <= summary["draws"] < 30
    rows = read_rows(out)
    assert len(rows) == summary["draws"]
    reference = {r["draw"]: r for r in campaigns["robust-dask"][1]}
    assert all(r == reference[r["draw"]] for r in rows)
    assert not (out / "draws.partial.jsonl").exists()
    assert "Traceback" not in "".join(err) and "kept" in err[-1]


def test_csv_without_pyarrow_same_values(plan_dicts, campaigns, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow -> ImportError
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    s = run_campaign(plan_dicts["naive"], tmp_path / "c",
                     CampaignConfig(draws=3, engine="local", seed=7))
    assert s["rows_file"] == "draws.csv" and not (tmp_path / "c" / "draws.parquet").exists()
    rows = read_rows(tmp_path / "c")
    ref = campaigns["naive-local"][1][:3]
    assert [list(r) for r in rows] == [list(r) for r in ref]  # same columns, same order
    for got, want in zip(rows, ref, strict=True):
        for k, v in want.items():
            if v is None:
                assert got[k] == ""
            elif isinstance(v, float):
                assert float(got[k]) == v  # repr round-trips exactly
            else:
                assert got[k] == str(v)


def test_plan_without_uncertainty_refused(plan_dicts, tmp_path):
    from rrt_inhand.errors import UsageError

    plan = json.loads(json.dumps(plan_dicts["naive"]))
    plan["scenario"]["uncertainty"] = {}
    with pytest.raises(UsageError, match="no uncertainty box"):
        run_campaign(plan, tmp_path / "c", CampaignConfig(draws=2))
    assert not (tmp_path / "c").exists()


def test_unreachable_scheduler_one_line_nothing_written(plan_dicts, tmp_path, monkeypatch):
    import rrt_inhand.experiments.campaign as campaign
    from rrt_inhand.errors import UsageError

    monkeypatch.setattr(campaign, "SCHEDULER_TIMEOUT", "1s")
    with socket_closed_port() as port:
        cfg = CampaignConfig(draws=2, engine="dask", scheduler=f"tcp://127.0.0.1:{port}")
        with pytest.raises(UsageError, match="cannot connect"):
            run_campaign(plan_dicts["naive"], tmp_path / "c", cfg)
    assert not (tmp_path / "c").exists()


@contextlib.contextmanager
def socket_closed_port():
    """A loopback port nothing listens on (bound, never listening, for the test's duration)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        yield s.getsockname()[1]
