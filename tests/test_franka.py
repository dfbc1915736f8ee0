"""Franka FR3 through franky, offline against franky-sim (marker ``franka``, extra ``[franka]``).

Every server is ``rrt-inhand franka-sim`` in a subprocess on loopback (it picks a free 127.x
address and prints it); every subprocess has a timeout, and waits are on events (lines read by
a thread), not sleeps. The whole file takes about a minute on a quiet 2-core machine.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rrt_inhand.execution.franka import (
    DEFAULT_TASK_FRAME,
    OBS_PORT,
    FrankaDriver,
    TaskFrame,
    TaskFrameError,
    load_task_frame,
    map_trajectory,
    parse_franka_url,
)

REPO = Path(__file__).resolve().parents[1]
HAVE_FRANKY = (importlib.util.find_spec("franky") is not None
               and importlib.util.find_spec("franky_sim") is not None)
needs_franky = pytest.mark.skipif(not HAVE_FRANKY, reason="needs the [franka] extra "
                                  "(franky-control, franky-sim)")
pytestmark = pytest.mark.franka


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "rrt_inhand", *args]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


class _Lines:
    """Reads a pipe in a thread; ``wait_for(pred, timeout)`` returns the first matching line."""

    def __init__(self, stream) -> None:
        self.q: queue.Queue = queue.Queue()
        self.all: list[str] = []
        self.ended = threading.Event()
        threading.Thread(target=self._pump, args=(stream,), daemon=True).start()

    def _pump(self, stream) -> None:
        for line in stream:
            self.all.append(line)
            self.q.put(line)
        self.q.put(None)
        self.ended.set()

    def rest(self, timeout: float) -> list[str]:
        """Every line, once the stream has ended (the process exited and its last lines are
        read: a process's exit does not mean this thread has read them yet)."""
        assert self.ended.wait(timeout), f"stream still open; output so far:\n{''.join(self.all)}"
        return self.all

    def wait_for(self, pred, timeout: float) -> str:
        end = time.monotonic() + timeout
        while True:
            rest = end - time.monotonic()
            if rest <= 0:
                raise AssertionError(f"timed out; output so far:\n{''.join(self.all)}")
            try:
                line = self.q.get(timeout=rest)
            except queue.Empty:
                continue
            if line is None:
                raise AssertionError(f"stream ended; output:\n{''.join(self.all)}")
            if pred(line):
                return line


class FrankaSim:
    """``rrt-inhand franka-sim SCENARIO`` in a subprocess; ``host`` once it listens."""

    def __init__(self, scenario: str = "s1-single-pivot", *extra: str) -> None:
        self.proc = subprocess.Popen(_cli("franka-sim", scenario, *extra), cwd=REPO, env=_env(),
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.out = _Lines(self.proc.stdout)
        line = self.out.wait_for(lambda s: "connect to " in s, timeout=60)
        self.host = line.split("connect to ", 1)[1].split()[0]

    def observe(self) -> dict:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(1.0)
            s.sendto(b"?", (self.host, OBS_PORT))
            return json.loads(s.recvfrom(65536)[0])

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)
            raise


@pytest.fixture
def franka_sim():
    servers: list[FrankaSim] = []

    def start(*args: str) -> FrankaSim:
        s = FrankaSim(*args)
        servers.append(s)
        return s

    yield start
    for s in servers:
        if s.proc.poll() is None:
            s.stop()


@pytest.fixture(scope="module")
def s1_plan(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("franka") / "s1.json"
    r = subprocess.run(_cli("plan", "s1-single-pivot", "--out", str(out)), cwd=REPO,
                       env=_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return out


# -- task frame (no robot) ---------------------------------------------------------------------
def test_task_frame_defaults_map_round_trip():
    tf = DEFAULT_TASK_FRAME
    R = tf.R_base_hand
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 1], tf.finger_axis * tf.z_axis)  # fingers close along z
    p = np.array([[0.01, 0.06], [-0.02, 0.1]])
    np.testing.assert_allclose(tf.to_world(tf.to_base(p)), p, atol=1e-15)
    np.testing.assert_allclose(tf.to_base([0.0, 1.0]) - tf.origin, [0, 0, 1])  # world y is up


@pytest.mark.parametrize("text, key", [
    ('x_axis = [0.0, 0.7, 0.7]', "x_axis must be horizontal"),
    ('finger_axis = 2', "finger_axis"),
    ('depth = 0.2', "depth"),
    ('origin = [2.0, 0.0, 0.2]', "outside the FR3's reach"),
    ('origin = [0.5, 0.0]', "origin"),
    ('approach = [0.0, 0.0]', "approach"),
    ('colour = "red"', "unknown key"),
    ('origin = [0.5, 0.0, ', "not valid TOML"),
])
def test_task_frame_file_validation(tmp_path, text, key):
    f = tmp_path / "frame.toml"
    f.write_text(text + "\n")
    with pytest.raises(TaskFrameError, match=key):
        load_task_frame(f)


def test_task_frame_table_and_missing_file(tmp_path):
    f = tmp_path / "frame.toml"
    f.write_text("[task_frame]\norigin = [0.5, 0.1, 0.25]\n")
    tf = load_task_frame(f)
    np.testing.assert_allclose(tf.origin, [0.5, 0.1, 0.25])
    with pytest.raises(TaskFrameError, match="No such file"):
        load_task_frame(tmp_path / "missing.toml")


def test_franka_url():
    assert parse_franka_url("franka://172.16.0.2") == ("172.16.0.2", {})
    assert parse_franka_url("franka://172.16.0.2/?realtime=enforce&observer=none") == (
        "172.16.0.2", {"realtime_kernel": True, "observer": "none"})
    assert parse_franka_url("franka://h?watchdog=0.5") == ("h", {"watchdog": 0.5})
    for bad in ("franka://", "tcp://x:1", "franka://a/b", "franka://a:1337", "franka://a?rt=1",
                "franka://a?realtime=yes", "franka://a?watchdog=0"):
        with pytest.raises(ValueError):
            parse_franka_url(bad)


def test_dry_run_prints_mapped_trajectory(s1_plan, tmp_path):
    r = subprocess.run(_cli("execute", str(s1_plan), "--robot", "franka://127.0.0.1",
                            "--dry-run"), cwd=REPO, env=_env(), capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["frame"] == "base" and len(d["waypoints"]) == 30
    p0 = np.array(d["waypoints"][0]["p"])
    plan = json.loads(s1_plan.read_text())
    np.testing.assert_allclose(p0, DEFAULT_TASK_FRAME.to_base(plan["start"]["gripper_world"]),
                               atol=1e-9)
    assert d["max_speed"] <= 0.01 + 1e-9


def test_bad_task_frame_is_exit_2(s1_plan, tmp_path):
    f = tmp_path / "frame.toml"
    f.write_text("x_axis = [0.0, 0.0, 1.0]\n")
    r = subprocess.run(_cli("execute", str(s1_plan), "--robot", "franka://127.0.0.1",
                            "--task-frame", str(f), "--dry-run"), cwd=REPO, env=_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "x_axis must be horizontal" in r.stderr


def test_bad_lockstep_is_exit_2():
    r = subprocess.run(_cli("franka-sim", "s1-single-pivot", "--lockstep-ms", "-1"), cwd=REPO,
                       env=_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "--lockstep-ms must be a number in [0, 100], got '-1'" in r.stderr


@needs_franky
def test_lockstep_is_never_lost_silently():
    """franky-sim keeps the client's UDP socket under a private name: if a version moves it,
    franka-sim refuses to run with lockstep instead of quietly running without it."""
    from types import SimpleNamespace

    from rrt_inhand.errors import UsageError
    from rrt_inhand.execution.franka_sim import _UDP_SOCKET, FrankaSimServer

    assert _UDP_SOCKET == "_FrankaServer__udp_socket"  # the franky-sim tests below use it
    stub = SimpleNamespace(lockstep=3e-3, running=False, server=SimpleNamespace(
        robot_servers=[SimpleNamespace()]))
    with pytest.raises(UsageError, match="--lockstep-ms 0"):
        FrankaSimServer.run(stub)


def test_out_of_limit_trajectory_refused_without_a_robot(s1_plan):
    """prepare() refuses before connect: no robot at that address is needed at all."""
    from rrt_inhand.errors import RobotError
    from rrt_inhand.execution import execute

    low = TaskFrame.from_dict({"origin": [0.6, 0.0, -0.1]})  # TCP below the workspace box
    drv = FrankaDriver("127.0.0.1", low, observer=None)
    with pytest.raises(RobotError, match="refused before motion.*workspace"):
        execute(json.loads(s1_plan.read_text()), None, drv)
    assert drv.robot is None  # never connected


# -- the end of a motion, supervised on the robot's clock (no robot: a scripted stand-in) ------
class _ScriptedRobot:
    """``join_motion`` advances the robot clock by its timeout (robot time = wall time here)
    and the TCP follows ``tcp(t)``; the motion reports its end at ``t_end`` (None: never)."""

    def __init__(self, tcp, t_end):
        self.tcp, self.t_end, self.t_ms = tcp, t_end, 0
        self.state = self
        self.time = self
        self.current_cartesian_state = self
        self.pose = self
        self.end_effector_pose = self

    def to_msec(self):
        return self.t_ms

    @property
    def translation(self):
        return self.tcp(self.t_ms * 1e-3)

    def join_motion(self, timeout):
        self.t_ms += round(timeout * 1e3)
        return self.t_end is not None and self.t_ms * 1e-3 >= self.t_end


def _supervised(tcp, t_end, planned=1.0):
    """A driver mid-motion along a 10 mm straight path planned to take ``planned`` s."""
    from rrt_inhand.execution.franka import MappedMotion

    drv = FrankaDriver("127.0.0.1", observer=None, watchdog=60.0)
    wp = np.array([[0.5, 0.0, 0.3], [0.5, 0.005, 0.3], [0.5, 0.01, 0.3]])
    z = np.zeros((3, 3))
    drv._mapped = MappedMotion(t=np.array([0.0, planned / 2, planned]), p=wp, v=z,
                               wp_t=np.array([0.0, planned / 2, planned]), wp_p=wp, wp_v=z,
                               quat=np.array([0.0, 0.0, 0.0, 1.0]), max_speed=0.0,
                               max_accel=0.0)
    drv.robot = _ScriptedRobot(tcp, t_end)
    drv._robot_t0, drv._robot_time = 0.0, -1
    return drv


def _along(speed):  # m/s along the path, stopping at its end (10 mm)
    return lambda t: np.array([0.5, min(0.01, speed * t), 0.3])


def test_path_progress_is_the_arc_length_of_the_nearest_point():
    drv = _supervised(_along(0.0), None)
    # 10 mm path along base y: a point 2 mm off the path at y = 7 mm projects to 7 mm
    assert drv._path_progress(np.array([0.502, 0.007, 0.3])) == pytest.approx(0.007, abs=1e-12)
    assert drv._path_progress(np.array([0.5, -0.003, 0.3])) == pytest.approx(0.0, abs=1e-12)
    assert drv._path_progress(np.array([0.5, 0.02, 0.3])) == pytest.approx(0.01, abs=1e-12)


def test_stretched_motion_that_keeps_moving_finishes():
    """3.5x slower than planned (a client missing cycles): past the old 'duration + 2 s'
    deadline, under the new cap of 3x + 2 s, progressing all along: no fault."""
    drv = _supervised(_along(0.01 / 3.5), t_end=3.5)
    drv._join_motion()
    assert drv.robot.t_ms == 3500 and not drv._faulted


def test_stalled_motion_faults_2s_after_its_last_progress():
    from rrt_inhand.errors import RobotError

    stuck = lambda t: np.array([0.5, min(0.003, 0.01 * t), 0.3])  # noqa: E731  3 mm, then stops
    drv = _supervised(stuck, t_end=None)
    with pytest.raises(RobotError, match="no progress along its path for 2.0 s"):
        drv._join_motion()
    # the last 0.05 mm of progress came at 0.30 s (3 mm at 10 mm/s): the fault 2 s later
    assert 2.30 < drv.robot.t_ms * 1e-3 <= 2.34 and drv._faulted


def test_creeping_motion_faults_at_3x_planned_plus_2s():
    from rrt_inhand.errors import RobotError

    drv = _supervised(_along(0.01 / 8.0), t_end=None)  # progress never stalls, never ends
    with pytest.raises(RobotError, match=r"did not finish 5.0 s .*3x its planned 1.0 s"):
        drv._join_motion()
    assert 5.0 < drv.robot.t_ms * 1e-3 <= 5.04


# -- against franky-sim ------------------------------------------------------------------------
@needs_franky
def test_s1_robust_plan_on_franky_sim(franka_sim, s1_plan, tmp_path):
    sim = franka_sim()
    report = tmp_path / "report.json"
    r = subprocess.run(_cli("execute", str(s1_plan), "--robot", f"franka://{sim.host}",
                            "--report", str(report)), cwd=REPO, env=_env(),
                       capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, (r.stdout, r.stderr)
    rep = json.loads(report.read_text())
    assert rep["outcome"] == "success", rep["reason"]
    assert abs(math.degrees(rep["angle_error"])) < 3.0
    (c,) = rep["contacts"]
    assert c["label"].startswith("vertex 0") and c["max_slip"] < 1e-3
    assert rep["max_gap"] < 5e-4
    # lockstep: (almost) no missed control cycles, so the motion keeps the plan's timing on the
    # robot clock. Measured with the 10 ms lockstep on a loaded host: 3.99-4.05 s for the
    # 3.94 s trajectory (franky settles 10 ms at the end); without lockstep it stalled.
    assert rep["trajectory_duration"] <= rep["robot_motion_time"] <= 1.1 * rep["trajectory_duration"]
    assert sim.stop() == 0
    assert any("stopped after" in s for s in sim.out.rest(timeout=10))


@needs_franky
@pytest.mark.parametrize("query, why", [("", "simulator has gone"),
                                        ("?observer=none", "connection to")])
def test_server_killed_mid_motion_exit_4_within_1s(franka_sim, s1_plan, query, why):
    """With franka-sim's object channel the dead server shows as a refused port; without it
    (as on a robot) the 0.25 s robot-clock watchdog catches it."""
    sim = franka_sim()
    ex = subprocess.Popen(_cli("execute", str(s1_plan), "--robot", f"franka://{sim.host}{query}"),
                          cwd=REPO, env=_env(), stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    try:
        err = _Lines(ex.stderr)

        def moving(line: str) -> bool:  # "executing: K/N ..." with K >= 200 (0.8 s in)
            if not line.startswith("executing: "):
                return False
            return int(line.split()[1].split("/")[0]) >= 200

        err.wait_for(moving, timeout=60)
        sim.proc.kill()
        t_kill = time.monotonic()
        code = ex.wait(timeout=10)
        dt = time.monotonic() - t_kill
    finally:
        if ex.poll() is None:
            ex.kill()
            ex.wait(timeout=5)
    sim.proc.wait(timeout=5)
    lines = err.rest(timeout=10)
    assert code == 4, "".join(lines)
    assert dt < 1.0, f"exit {dt:.3f} s after the kill"
    assert any("robot fault" in s and why in s for s in lines), "".join(lines)


@needs_franky
def test_out_of_limit_plan_refused_before_motion(franka_sim, s1_plan):
    sim = franka_sim()
    before = sim.observe()
    r = subprocess.run(_cli("execute", str(s1_plan), "--robot", f"franka://{sim.host}",
                            "--max-speed", "0.5", "--max-accel", "5"), cwd=REPO, env=_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 4, (r.stdout, r.stderr)
    assert "refused before motion" in r.stderr
    after = sim.observe()
    assert after["held"] and before["held"]  # never grasped: the weld still holds the object
    # the arm only settles under gravity (~0.04 mm); the pre-load alone would move ~1.7 mm
    np.testing.assert_allclose(after["tcp_world"], before["tcp_world"], atol=2e-4)


def test_franka_driver_imports_without_franky():
    """The module imports without franky (lazy import); only connect needs it."""
    code = ("import sys; sys.modules['franky'] = None; "
            "import rrt_inhand.execution.franka as f; print(f.DEFAULT_TASK_FRAME.depth)")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=_env(), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "0.03"


def test_map_trajectory_velocities_at_waypoints(s1_plan):
    from rrt_inhand.execution.trajectory import trajectory_from_plan

    traj = trajectory_from_plan(json.loads(s1_plan.read_text()))
    m = map_trajectory(traj, DEFAULT_TASK_FRAME)
    assert np.all(m.wp_v[0] == 0) and np.all(m.wp_v[-1] == 0)
    inner = np.linalg.norm(m.wp_v[1:-1], axis=1)
    assert np.all(inner > 0)  # streams through: no stop at inner waypoints


@needs_franky
@pytest.mark.parametrize("scenario, code", [("s1-single-pivot", 0), ("m2-edge-pivot-onto-table", 2)])
def test_franka_sim_check_task_frame(scenario, code):
    """The default frame fits S1; for m2 the 5 cm Franka fingers do not reach the grasp 5 cm
    inside the lying peg from the side: the palm meets the object (kinematic check, no server)."""
    r = subprocess.run(_cli("franka-sim", scenario, "--check"), cwd=REPO, env=_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == code, (r.stdout, r.stderr)
    if code:
        assert "hand body with the object" in r.stdout
    else:
        assert "1 poses clear" in r.stdout
