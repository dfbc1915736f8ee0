"""franky-sim's MuJoCo FR3 with a scenario's object and environment: ``rrt-inhand franka-sim``.

The server speaks the libfranka protocol on a loopback address (the same client code runs on a
real FR3) and adds, placed in the robot base frame by the task frame (:mod:`.taskframe`):

- the environment: each surface a plane, each corner a box, as in our ``sim`` robot;
- the object: the scenario polygon extruded by the task frame's ``depth`` on a free joint, at
  the plan's start pose, held by a weld until the hand has grasped it (a person placing it);
- finger contacts that realise the model's limit surface: one sphere pad per finger (radius
  5 mm, at the TCP), condim 4, friction ``mu_g`` and torsional ``kappa mu_g``, elliptic cones,
  impratio 100, solref 0.004 (the stock FR3 pad boxes do not touch the object);
- a hand that squeezes the commanded grasp FORCE, as a real Franka Hand does: the stock
  simulated hand servoes a width (``grasp(0.03, force=20)`` squeezes 0 N), so a grasp here
  closes towards zero width with a stiff gain and the force clipped at the command;
- an object-state side channel: UDP on ``(host, OBS_PORT)``; any datagram is answered with one
  JSON object (sim time, object angle/origin/in-hand grasp in the plan's 2-D world, environment
  normal force, pad forces, whether the weld still holds).

The loop steps at 1 kHz against deadlines (franky-sim's own loop sleeps 1 ms after each tick and
runs at 0.74-0.89 real time here). The timestep (1 ms) and gravity are franky-sim's. During a
motion each tick first waits up to ``lockstep`` s (default 10 ms, 0 = never) for the client's
command: a simulator slower than real time (0.25 real time on a loaded 2-core host) otherwise
steps before the answer arrives, the client sees gaps in the robot clock, and franky's
extrapolation and re-timing make its waypoint motion reverse and stall.
"""

from __future__ import annotations

import json
import math
import select
import signal
import socket
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rrt_inhand.errors import RobotError, ScenarioError, UsageError
from rrt_inhand.execution.driver import StartPose
from rrt_inhand.execution.franka import OBS_PORT, TaskFrame
from rrt_inhand.execution.inputs import as_scenario, rot
from rrt_inhand.execution.sim import _nearest_face, _polygon_inertia, object_contacts

__all__ = ["FR3Kinematics", "FrankaSimOptions", "FrankaSimServer", "serve", "start_pose_from_scenario"]

LOCKSTEP = 1e-2  # s (wall) the loop waits for the client's command during a motion
_UDP_SOCKET = "_FrankaServer__udp_socket"  # franky-sim 1.0.4 keeps the client socket private
_TCP_IN_HAND = 0.1034  # m, TCP along the hand z axis (franky-sim / Franka Hand)
_PAD_FACE_Y = 0.0015  # m, finger-frame y of the stock pad's inner face
_PAD_Z = 0.045  # m, finger-frame z of the TCP (finger body at 0.0584 in the hand)


@dataclass(frozen=True)
class FrankaSimOptions:
    pad_radius: float = 0.005
    solref: tuple[float, float] = (0.004, 1.0)
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    impratio: float = 100.0
    hand_kp: float = 1e4  # N/m per finger: stiff enough to saturate at the commanded force
    corner_size: float = 0.05
    release_force_share: float = 0.9  # weld released once both pads carry this share of N_g
    release_steps: int = 50
    slab_half: tuple[float, float, float] = (0.15, 0.15, 0.01)  # m, the arm's table slab


def _fmt(*xs: float) -> str:
    return " ".join(f"{float(x):.12g}" for x in xs)


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, dtype=float).reshape(9))
    return q


class FR3Kinematics:
    def __init__(self) -> None:
        import franky_sim
        import pinocchio as pin

        self.pin = pin
        urdf = Path(franky_sim.__file__).parent / "assets" / "fr3_clean.urdf"
        self.model = pin.buildModelFromUrdf(str(urdf))
        fid = self.model.getFrameId("link8")
        fr = self.model.frames[fid]
        tcp = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, -np.pi / 4), np.array([0.0, 0.0, 0.1034]))
        self.model.addFrame(pin.Frame("tcp_ik", fr.parentJoint, fid, fr.placement * tcp,
                                      pin.FrameType.OP_FRAME))
        self.fid = self.model.getFrameId("tcp_ik")
        self.data = self.model.createData()
        self.lo = np.array(self.model.lowerPositionLimit)
        self.hi = np.array(self.model.upperPositionLimit)

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        T = self.data.oMf[self.fid]
        return np.array(T.translation), np.array(T.rotation)

    def ik(self, p, R, q0, iters: int = 300, margin: float = 0.05) -> tuple[np.ndarray, float]:
        """Damped least squares with a joint-centre null-space term; returns (q, error)."""
        pin = self.pin
        target = pin.SE3(np.asarray(R, float), np.asarray(p, float))
        q = np.clip(np.asarray(q0, float), self.lo + margin, self.hi - margin)
        mid = 0.5 * (self.lo + self.hi)
        err = np.inf
        for _ in range(iters):
            pin.framesForwardKinematics(self.model, self.data, q)
            cur = self.data.oMf[self.fid]
            e = pin.log6(cur.inverse() * target).vector
            err = float(np.linalg.norm(e))
            if err < 1e-9:
                break
            J = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.ReferenceFrame.LOCAL)
            Jp = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(6))
            dq = Jp @ e + 0.1 * (np.eye(7) - Jp @ J) @ ((mid - q) / (self.hi - self.lo) ** 2)
            q = np.clip(q + dq, self.lo + 1e-4, self.hi - 1e-4)
        return q, err

    def margins(self, q) -> np.ndarray:
        q = np.asarray(q, float)
        return np.minimum(q - self.lo, self.hi - q)


def _initial_joints(tf: TaskFrame, p_base: np.ndarray) -> np.ndarray:
    k = FR3Kinematics()
    seeds = [tf.ready_joints] if tf.ready_joints is not None else []
    seeds += [np.array(s) for s in ([0.6, 0.6, -0.3, -1.8, -1.0, 1.6, 0.0],
                                    [-0.6, 0.6, 0.3, -1.8, 1.0, 1.6, 1.6],
                                    [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])]
    best = None
    for s in seeds:
        q, err = k.ik(p_base, tf.R_base_hand, s)
        if err < 1e-6:
            m = float(k.margins(q).min())
            if best is None or m > best[0]:
                best = (m, q)
    if best is None:
        raise RobotError(f"the FR3 cannot reach the start pose {p_base.tolist()} m with the task "
                         "frame's hand orientation (no IK solution)")
    return best[1]


def _robot_contacts(d, obj_geom: int, env_geoms: set[int], hand_geoms: set[int]) -> int:
    n = 0
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if obj_geom in (g1, g2):
            n += int(g1 in hand_geoms or g2 in hand_geoms)
        elif g1 in env_geoms or g2 in env_geoms:
            n += 1
    return n


class FrankaSimServer:
    """Build with a scenario dict, a plan start pose and a task frame; ``start()`` binds and
    starts the physics; ``run()`` loops until ``stop()`` (or SIGINT/SIGTERM via ``main``)."""

    def __init__(self, scenario: Mapping, start: StartPose, tf: TaskFrame, *,
                 host: str | None = None, render: bool = False,
                 options: FrankaSimOptions | None = None, lockstep: float = LOCKSTEP) -> None:
        from franky_sim.mujoco_simulator import MujocoSimulator

        self.opt = options or FrankaSimOptions()
        self.spec = as_scenario(scenario)
        self.scenario = scenario
        self.start_pose = start
        self.tf = tf
        self.host_request = host
        sc = self.spec
        if sc.grasp.fingers != 2:
            raise ScenarioError("grasp.fingers", sc.grasp.fingers, "2 (a parallel-jaw Franka Hand)")
        R = rot(start.angle)
        self.p_obj0 = np.asarray(start.gripper_world) - R @ np.asarray(start.grasp)
        self.q0 = _initial_joints(tf, tf.to_base(start.gripper_world))
        self.sim = MujocoSimulator(enable_visualization=render)
        self.robot = self.sim.add_robot(initial_q=tuple(self.q0),
                                        initial_hand_width=min(0.08, tf.depth + 0.012))
        self.robot._kp_hand = np.array([self.opt.hand_kp, self.opt.hand_kp])
        self._build_scene()
        self.server = None
        self.hostname: str | None = None
        self.running = False
        self.obs_sock: socket.socket | None = None
        self._obs: dict = {}
        self._held = True
        self._release_count = 0
        self.overruns = 0
        self.lockstep = lockstep
        self.lockstep_timeouts = 0
        self.ticks = 0
        self.wall = 0.0

    # -- scene -------------------------------------------------------------------------------
    def _build_scene(self) -> None:
        sc, tf, o = self.spec, self.tf, self.opt
        wb = self.sim.worldbody
        scene = self.sim.scene
        solref = _fmt(*o.solref)
        solimp = _fmt(*o.solimp)
        contact = scene.find("contact")
        equality = scene.find("equality")
        verts = sc.object.vertices_array
        R0 = rot(self.start_pose.angle)
        # environment
        self._env_names = []
        self._robot_env_names = []
        self._hand_coll_names: list[str] = []
        for s in sc.surfaces:
            name = f"surface:{s.name}"
            ET.SubElement(wb, "geom", name=name, type="plane",
                          pos=_fmt(*tf.to_base(s.point)),
                          zaxis=_fmt(*tf.vec_to_base(s.normal)), size="0.3 0.3 0.01",
                          contype="0", conaffinity="0", rgba="0.5 0.5 0.5 1")
            self._env_names.append(name)
            ET.SubElement(contact, "pair", geom1="rrt_object", geom2=name, condim="3",
                          friction=_fmt(s.friction, s.friction, 0, 0, 0), solref=solref,
                          solimp=solimp)
            # A finite slab under the surface that the ARM collides with (the object touches
            # the exact plane through the pair above only).
            n2 = np.asarray(s.normal, dtype=float)
            t2 = np.array([n2[1], -n2[0]])
            Rs = np.column_stack([tf.vec_to_base(t2), tf.z_axis, tf.vec_to_base(n2)])
            ET.SubElement(wb, "geom", name=f"slab:{s.name}", type="box",
                          pos=_fmt(*tf.to_base(np.asarray(s.point) - o.slab_half[2] * n2)),
                          quat=_fmt(*_quat_wxyz(Rs)), size=_fmt(*o.slab_half),
                          rgba="0.55 0.5 0.45 1")
            self._robot_env_names.append(f"slab:{s.name}")
        sigma = 1.0 if sc.mode.rotation == "cw" else -1.0
        for c in sc.corners:
            name = f"corner:{c.name}"
            pc = np.asarray(c.point)
            n_obj, e_obj, _ = _nearest_face(verts, R0.T @ (pc - self.p_obj0))
            n, e = R0 @ n_obj, R0 @ e_obj
            h = o.corner_size
            centre = pc - h * n - h * sigma * e
            Rw = np.eye(3)
            Rw[:2, :2] = rot(math.atan2(e[1], e[0]))
            ET.SubElement(wb, "geom", name=name, type="box", pos=_fmt(*tf.to_base(centre)),
                          quat=_fmt(*_quat_wxyz(tf.R_base_world @ Rw)),
                          size=_fmt(h, h, 2 * tf.depth), rgba="0.5 0.5 0.5 1")
            self._env_names.append(name)
            self._robot_env_names.append(name)  # the arm collides with corner boxes too
            ET.SubElement(contact, "pair", geom1="rrt_object", geom2=name, condim="3",
                          friction=_fmt(c.friction, c.friction, 0, 0, 0), solref=solref,
                          solimp=solimp)
        # object: polygon frame = world frame rotated by angle about world z
        Rw = np.eye(3)
        Rw[:2, :2] = R0
        body = ET.SubElement(wb, "body", name="rrt_object", pos=_fmt(*tf.to_base(self.p_obj0)),
                             quat=_fmt(*_quat_wxyz(tf.R_base_world @ Rw)))
        ET.SubElement(body, "freejoint", name="rrt_object_free")
        com = np.asarray(sc.object.com)
        izz = _polygon_inertia(verts, sc.object.mass, com)
        ixy = 0.5 * izz + sc.object.mass * tf.depth ** 2 / 12.0
        ET.SubElement(body, "inertial", pos=_fmt(com[0], com[1], 0), mass=_fmt(sc.object.mass),
                      diaginertia=_fmt(ixy, ixy, izz))
        half_d = 0.5 * tf.depth
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        rect = verts.shape[0] == 4 and np.allclose(np.sort(np.unique(np.round(verts[:, 0], 12))),
                                                   [lo[0], hi[0]]) \
            and np.allclose(np.sort(np.unique(np.round(verts[:, 1], 12))), [lo[1], hi[1]])
        if rect:
            c = 0.5 * (lo + hi)
            hh = 0.5 * (hi - lo)
            ET.SubElement(body, "geom", name="rrt_object", type="box", pos=_fmt(c[0], c[1], 0),
                          size=_fmt(hh[0], hh[1], half_d), contype="0", conaffinity="0",
                          rgba="0.8 0.6 0.3 1")
        else:
            asset = scene.find("asset")
            pts = [(x, y, z) for x, y in verts for z in (-half_d, half_d)]
            ET.SubElement(asset, "mesh", name="rrt_object_mesh",
                          vertex=" ".join(_fmt(*p) for p in pts))
            ET.SubElement(body, "geom", name="rrt_object", type="mesh", mesh="rrt_object_mesh",
                          contype="0", conaffinity="0", rgba="0.8 0.6 0.3 1")
        ET.SubElement(equality, "weld", name="rrt_hold", body1="rrt_object", solref="0.002 1",
                      solimp="0.99 0.999 0.0001")
        # pads on the fingers, TCP site on the hand
        byname = {e.get("name"): e for e in wb.iter("body")}
        torsion = sc.grasp.kappa * sc.grasp.friction
        mu = sc.grasp.friction
        r = o.pad_radius
        for i, fname in enumerate(("robot0_left_finger", "robot0_right_finger")):
            fb = byname[fname]
            ET.SubElement(fb, "geom", name=f"rrt_pad{i}", type="sphere", size=_fmt(r),
                          pos=_fmt(0, _PAD_FACE_Y + r, _PAD_Z), contype="0", conaffinity="0",
                          mass="0", rgba="0.2 0.2 0.8 1")
            ET.SubElement(contact, "pair", geom1=f"rrt_pad{i}", geom2="rrt_object", condim="4",
                          friction=_fmt(mu, mu, torsion, 0, 0), solref=solref, solimp=solimp)
        hand = byname["robot0_hand"]
        ET.SubElement(hand, "site", name="rrt_tcp", pos=_fmt(0, 0, _TCP_IN_HAND), size="0.002")
        # The palm (and the finger bodies, not their pads) against the object: counted as a
        # collision (a wrong approach or task frame), frictionless so it does not grip.
        hand_geoms = [g for g in hand.iter("geom") if g.get("class") == "collision"]
        for k, g in enumerate(hand_geoms):
            if g.get("mesh") in ("hand_coll", "finger_0"):
                g.set("name", f"rrt_hand_coll{k}")
                ET.SubElement(contact, "pair", geom1=f"rrt_hand_coll{k}", geom2="rrt_object",
                              condim="1", solref=solref, solimp=solimp)
                self._hand_coll_names.append(f"rrt_hand_coll{k}")

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> str:
        """Bind the robot, gripper and side-channel sockets and start the physics; returns
        the host to connect to."""
        import mujoco
        from franky_sim import SimulationServer

        kw = {} if self.host_request is None else {"hostname_candidates": [self.host_request]}
        self.sim.init()
        self.server = SimulationServer(self.sim, **kw)
        self.server.init()
        m = self.sim.model
        m.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        m.opt.impratio = self.opt.impratio
        m.opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
        m.opt.iterations = 100
        m.opt.tolerance = 1e-10
        self.hostname = self.robot.hostname
        gs = self.server.robot_servers[0].gripper_server
        orig = gs.start_grasp

        def start_grasp(width, speed, force, epsilon_inner, epsilon_outer, command_id,
                        tcp_socket):
            orig(width, speed, force, epsilon_inner, epsilon_outer, command_id, tcp_socket)
            self.robot.set_hand_goal(0.0, speed, force)  # squeeze the force, like a real hand

        gs.start_grasp = start_grasp
        self._grip_force = 0.0
        orig_set = self.robot.set_hand_goal

        def set_hand_goal(width, max_velocity, max_force):
            self._grip_force = float(max_force)
            orig_set(width, max_velocity, max_force)

        self.robot.set_hand_goal = set_hand_goal
        self._ids()
        self.sim.register_post_step_callback(lambda _sim: self._post_step())
        self.obs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.obs_sock.bind((self.hostname, OBS_PORT))
        self.obs_sock.setblocking(False)
        self._post_step()
        return self.hostname

    def _ids(self) -> None:
        m = self.sim.model
        self._obj_body = m.body("rrt_object").id
        self._obj_geom = m.geom("rrt_object").id
        self._env_geoms = {m.geom(n).id for n in self._env_names}
        self._robot_env_geoms = {m.geom(n).id for n in self._robot_env_names}
        self._hand_coll_geoms = {m.geom(n).id for n in self._hand_coll_names}
        self.robot_env_contacts_max = 0
        self._pad_geoms = [m.geom("rrt_pad0").id, m.geom("rrt_pad1").id]
        self._tcp_site = m.site("rrt_tcp").id
        self._weld = m.equality("rrt_hold").id

    def _forces(self) -> tuple[float, list[float]]:
        import mujoco

        m, d = self.sim.model, self.sim.data
        env, pads = 0.0, [0.0, 0.0]
        f6 = np.zeros(6)
        for i, other, _ in object_contacts(d, self._obj_geom):
            if other in self._env_geoms:
                mujoco.mj_contactForce(m, d, i, f6)
                env += float(f6[0])
            elif other in self._pad_geoms:
                mujoco.mj_contactForce(m, d, i, f6)
                pads[self._pad_geoms.index(other)] += float(f6[0])
        return env, pads

    def robot_env_contacts(self) -> int:
        """Collisions a real FR3 would stop on (or that a real object would block): contacts
        of the arm/hand with the environment, and of the palm or finger bodies (not the pads)
        with the object."""
        return _robot_contacts(self.sim.data, self._obj_geom, self._robot_env_geoms,
                               self._hand_coll_geoms)

    def observation(self) -> dict:
        d, tf = self.sim.data, self.tf
        xpos = np.array(d.xpos[self._obj_body])
        xmat = np.array(d.xmat[self._obj_body]).reshape(3, 3)
        p = tf.to_world(xpos)
        ex = xmat[:, 0]
        a = math.atan2(float(ex @ tf.y_axis), float(ex @ tf.x_axis))
        a0 = self.start_pose.angle
        a = a0 + math.remainder(a - a0, 2 * math.pi)
        tcp = np.array(d.site_xpos[self._tcp_site])
        g = rot(a).T @ (tf.to_world(tcp) - p)
        env, pads = self._forces()
        ez = xmat[:, 2]
        return {"t": float(d.time), "angle": a, "p_world_obj": [float(p[0]), float(p[1])],
                "grasp": [float(g[0]), float(g[1])], "env_normal_force": env,
                "pad_forces": pads, "held": self._held,
                "robot_env_contacts": self.robot_env_contacts(),
                "off_plane": float(tf.off_plane(xpos)),
                "tilt": float(math.acos(min(1.0, abs(float(ez @ tf.z_axis))))),
                "tcp_world": [float(v) for v in tf.to_world(tcp)]}

    def _post_step(self) -> None:
        if self._held:
            _, pads = self._forces()
            need = self.opt.release_force_share * self.spec.grasp.force
            if min(pads) >= need:
                self._release_count += 1
                if self._release_count >= self.opt.release_steps:
                    self.sim.data.eq_active[self._weld] = 0
                    self._held = False
            else:
                self._release_count = 0

    def _serve_obs(self) -> None:
        s = self.obs_sock
        while True:
            try:
                req, addr = s.recvfrom(64)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            o = self.observation()
            o["req"] = req.decode("ascii", "replace")  # echoed: the client drops late answers
            try:
                s.sendto(json.dumps(o).encode(), addr)
            except OSError:
                pass

    def _await_command(self, rs) -> None:
        """During a motion, wait up to ``lockstep`` s (wall) for the client's answer to the
        last state before stepping: a simulator that runs slower than real time would
        otherwise step before the answer arrives, and the client, seeing gaps in the robot
        clock, extrapolates (franky re-times its current waypoint each time; measured here,
        that makes the commanded motion reverse and stall). A real FR3 does not wait, but it
        keeps 1 kHz."""
        sock = getattr(rs, _UDP_SOCKET)
        if sock is not None:
            r, _, _ = select.select([sock], [], [], self.lockstep)
            if not r:
                self.lockstep_timeouts += 1

    def run(self, duration: float | None = None) -> None:
        """Step at 1 kHz against wall-clock deadlines until ``stop()`` (or ``duration`` s)."""
        period = 1e-3
        self.running = True
        t0 = time.perf_counter()
        t_next = t0
        end = None if duration is None else t0 + duration
        srv = self.server
        rs = srv.robot_servers[0]
        if self.lockstep > 0 and not hasattr(rs, _UDP_SOCKET):
            # never lose lockstep silently: without it a slow host stalls franky's motions
            raise UsageError("franka-sim: this franky-sim version keeps its UDP socket "
                             f"elsewhere than {_UDP_SOCKET}, so lockstep cannot work; run "
                             "with --lockstep-ms 0 (and expect stalls when slower than real "
                             "time)")
        while self.running:
            if self.lockstep > 0 and rs.current_motion_id:
                self._await_command(rs)
            srv.run_once(realtime=False)
            self._serve_obs()
            self.ticks += 1
            t_next += period
            now = time.perf_counter()
            if now - t_next > 0.05:  # far behind: re-anchor rather than sprint
                self.overruns += 1
                t_next = now
            while True:
                rest = t_next - time.perf_counter()
                if rest <= 0:
                    break
                if rest > 3e-4:
                    time.sleep(rest - 2e-4)
            if end is not None and now >= end:
                break
        self.wall = time.perf_counter() - t0

    def stop(self) -> None:
        self.running = False

    def close(self) -> None:
        self.running = False
        if self.obs_sock is not None:
            self.obs_sock.close()
            self.obs_sock = None
        if self.server is not None:
            self.server.cleanup()
            self.server = None
        if self.sim.is_initialized and not self.sim.is_cleaned_up:
            self.sim.cleanup()


def start_pose_from_scenario(scenario: Mapping) -> StartPose:
    """The task's start (``task.start_angle_deg``, ``grasp.position``, the mode's contacts
    touching), as the planner starts: the plan's ``start`` for a plan of this scenario."""
    from contact_modes.kinematics import initial_state

    st = initial_state(as_scenario(scenario))
    g = np.asarray(st.origin) + rot(st.angle) @ np.asarray(st.grasp)
    return StartPose(angle=float(st.angle), grasp=(float(st.grasp[0]), float(st.grasp[1])),
                     gripper_world=(float(g[0]), float(g[1])))


def serve(scenario: Mapping, start: StartPose, tf: TaskFrame, *, host: str | None = None,
          render: bool = False, out=None, lockstep: float = LOCKSTEP) -> FrankaSimServer:
    """Build, start and run until SIGINT/SIGTERM (handled: a clean stop, sockets closed);
    prints the host to connect to, then a summary line."""
    import sys

    out = out or sys.stdout
    srv = FrankaSimServer(scenario, start, tf, host=host, render=render, lockstep=lockstep)
    stop = threading.Event()

    def on_signal(signum, frame):
        srv.stop()
        stop.set()

    old = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, on_signal)
    try:
        try:
            hostname = srv.start()
        except OSError as exc:
            srv.close()
            raise RobotError(f"franka-sim: cannot bind {host or 'a loopback address'}: {exc}") \
                from None
        print(f"franka-sim: {srv.spec.name}: connect to {hostname} "
              f"(execute --robot franka://{hostname}; object state on udp {hostname}:{OBS_PORT})",
              file=out, flush=True)
        if not stop.is_set():
            srv.run()
    finally:
        rtf = srv.ticks * 1e-3 / srv.wall if srv.wall > 0 else float("nan")
        print(f"franka-sim: stopped after {srv.ticks * 1e-3:.2f} s simulated, real-time factor "
              f"{rtf:.3f}, {srv.overruns} overruns, {srv.lockstep_timeouts} lockstep timeouts",
              file=out, flush=True)
        srv.close()
        for sig, h in old.items():
            signal.signal(sig, h)
    return srv


def check_clearance(scenario: Mapping, poses: list[StartPose], tf: TaskFrame) -> list[str]:
    """Kinematic check of a task frame, no physics and no sockets: at each pose (object angle,
    grasp, gripper), the FR3 by IK at the hand pose with the object in place; returns one line
    per pose that is unreachable or where the arm touches the environment or the palm/finger
    bodies the object (empty: clear)."""
    import mujoco

    srv = FrankaSimServer(scenario, poses[0], tf)
    xml = ET.tostring(srv.sim.scene, encoding="unicode")
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    ids = lambda names: {m.geom(n).id for n in names}  # noqa: E731
    obj_geom = m.geom("rrt_object").id
    env, hand = ids(srv._robot_env_names), ids(srv._hand_coll_names)
    jq = [m.joint(f"robot0_fr3_joint{i}").qposadr[0] for i in range(1, 8)]
    fq = [m.joint(f"robot0_finger_joint{i}").qposadr[0] for i in (1, 2)]
    oq = m.joint("rrt_object_free").qposadr[0]
    k = FR3Kinematics()
    q = srv.q0
    out = []
    for i, pose in enumerate(poses):
        p_hand = tf.to_base(pose.gripper_world)
        q, err = k.ik(p_hand, tf.R_base_hand, q)
        if err > 1e-6:
            out.append(f"pose {i}: the FR3 cannot reach {np.round(p_hand, 4).tolist()} m")
            continue
        d.qpos[jq] = q
        d.qpos[fq] = 0.5 * tf.depth - _PAD_FACE_Y
        p_obj = np.asarray(pose.gripper_world) - rot(pose.angle) @ np.asarray(pose.grasp)
        Rw = np.eye(3)
        Rw[:2, :2] = rot(pose.angle)
        d.qpos[oq:oq + 3] = tf.to_base(p_obj)
        d.qpos[oq + 3:oq + 7] = _quat_wxyz(tf.R_base_world @ Rw)
        mujoco.mj_forward(m, d)
        n = _robot_contacts(d, obj_geom, env, hand)
        if n:
            out.append(f"pose {i} (angle {math.degrees(pose.angle):.1f} deg): {n} contacts of the "
                       "arm with the environment or of the hand body with the object")
        margin = float(k.margins(q).min())
        if margin < 0.05:
            out.append(f"pose {i}: a joint within {margin:.3f} rad of its limit")
    srv.sim = None
    return out
