"""The generic OMPL layer on a toy problem whose cone and step are closed forms."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from rrt_inhand.errors import NoPlanFound
from rrt_inhand.planning.ompl import (
    PLANNERS,
    GoalSpec,
    KinoProblem,
    PlannerOptions,
    plan,
    replay,
)

DEG = math.pi / 180.0
PHI0, PHI1 = 90.0 * DEG, 60.0 * DEG
HALF_BAND = 0.0044  # m
DRIFT = 0.006  # m


@dataclass(frozen=True)
class Toy:
    """Cone = wedge around ``center(phi)`` whose half-width shrinks as the grasp ``gx`` leaves
    a target that drifts with ``phi`` (``drift`` m over the 30 deg); every increment turns the
    object cw by ``h`` and slips the grasp by ``h (0.06 sin(theta - c), 0.004 cos(theta - c))``;
    the gripper moves 0.1 m per rad along ``theta``. Least slip is the wedge's centre; the grasp
    must stay within ``HALF_BAND`` of the target, so a drift of 6 mm needs steering."""

    drift: float = 0.0
    barrier: float | None = None  # rad: cone empty below this angle

    def center(self, phi: float) -> float:
        return -math.pi / 2 + 0.5 * (phi - PHI1)

    def target(self, phi: float) -> float:
        return 0.06 + self.drift * (PHI0 - phi) / (PHI0 - PHI1)

    def cone(self, x: np.ndarray) -> tuple[float, float] | None:
        if self.barrier is not None and x[0] < self.barrier:
            return None
        w = 0.35 * (1.0 - abs(x[1] - self.target(x[0])) / HALF_BAND)
        if w <= 0.0:
            return None
        c = self.center(x[0])
        return (c - w, c + w)

    def step(self, x: np.ndarray, theta: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        c = self.center(x[0])
        x_next = x.copy()
        x_next[0] -= h
        x_next[1] += 0.06 * h * math.sin(theta - c)
        x_next[2] += 0.004 * h * math.cos(theta - c)
        return x_next, 0.1 * h * np.array([math.cos(theta), math.sin(theta)])

    def valid(self, x: np.ndarray) -> bool:
        return 0.0 <= x[2] <= 0.02

    def preferred(self, x: np.ndarray) -> float:
        return self.center(x[0])

    def problem(self, goal: GoalSpec | None = None, extra_dims: int = 0) -> KinoProblem:
        return KinoProblem(
            start=[PHI0, 0.06, 0.01] + [0.5] * extra_dims,
            lower=[55.0 * DEG, 0.0, 0.0] + [0.0] * extra_dims,
            upper=[95.0 * DEG, 0.2, 0.08] + [1.0] * extra_dims,
            cone=self.cone,
            step=self.step,
            goal=goal or GoalSpec(angle=PHI1),
            valid=self.valid,
            preferred=self.preferred,
        )


def fingerprint(seed: int, planner: str = "rrt") -> str:
    """sha256 of every array of a plan (used in-process and in a fresh process)."""
    r = plan(
        Toy(drift=DRIFT).problem(),
        PlannerOptions(planner=planner, seed=seed, max_iterations=1500, solutions=3),
    )
    h = hashlib.sha256()
    for a in (
        r.tree.vertices,
        r.tree.edges,
        r.tree.edge_u,
        r.tree.increment_theta,
        r.trajectory.states,
        r.trajectory.theta,
        r.trajectory.gripper_delta,
    ):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def test_rrt_reaches_goal_with_every_direction_inside_its_cone():
    toy = Toy(drift=DRIFT)
    r = plan(toy.problem(), PlannerOptions(seed=1, max_iterations=20000))
    t = r.trajectory
    assert t.final[0] == PHI1  # the last increment lands exactly on the goal angle
    assert t.steps == 30 and np.all(t.rotation <= 1.0 * DEG + 1e-15)
    assert math.isclose(t.rotation.sum(), 30.0 * DEG, rel_tol=1e-12)
    for k in range(t.steps):
        x = t.states[k]
        lo, hi = toy.cone(x)
        assert (t.cone[k] == (lo, hi)).all()
        assert lo <= t.theta[k] <= hi
        x_next, delta = toy.step(x, t.theta[k], t.rotation[k])
        np.testing.assert_allclose(t.states[k + 1], x_next, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(t.gripper_delta[k], delta)
    # the drifting target forces the grasp to follow it: gx ends within the band around 0.066
    assert abs(t.final[1] - toy.target(PHI1)) < HALF_BAND and t.final[1] > 0.06 + DRIFT - HALF_BAND
    assert r.stats.steps == 30 and r.stats.least_margin == pytest.approx(t.margin.min())
    assert r.stats.total_slip == pytest.approx(
        sum(np.linalg.norm(t.states[k + 1, 1:3] - t.states[k, 1:3]) for k in range(30))
    )
    assert r.stats.least_margin > 0.0 and r.stats.planning_time > 0.0
    assert r.stats.propagations >= 30 and r.tree.vertices.shape[1] == 3


def test_same_seed_gives_identical_arrays_and_other_seeds_differ():
    a = fingerprint(5)
    b = fingerprint(6)
    c = fingerprint(5)
    assert a == c and a != b
    ra = plan(Toy().problem(), PlannerOptions(seed=9, max_iterations=300, solutions=2))
    rb = plan(Toy().problem(), PlannerOptions(seed=9, max_iterations=300, solutions=2))
    for x, y in (
        (ra.tree.vertices, rb.tree.vertices),
        (ra.tree.edges, rb.tree.edges),
        (ra.tree.edge_u, rb.tree.edge_u),
        (ra.trajectory.theta, rb.trajectory.theta),
    ):
        np.testing.assert_array_equal(x, y)


def test_same_seed_in_a_fresh_process_matches():
    code = textwrap.dedent(f"""
        import runpy
        mod = runpy.run_path({str(Path(__file__))!r})
        print(mod["fingerprint"](5), mod["fingerprint"](5, "kpiece"))
    """)
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.split() == [fingerprint(5), fingerprint(5, "kpiece")]


@pytest.mark.parametrize("planner", PLANNERS)
def test_every_tree_edge_replays_to_its_child(planner):
    problem = Toy(drift=DRIFT).problem()
    options = PlannerOptions(planner=planner, seed=2, max_iterations=300, solutions=10**6)
    r = plan(problem, options)
    tree = r.tree
    assert tree.edges.shape == (tree.vertices.shape[0] - 1, 2)  # a tree
    assert tree.edge_offsets[-1] == tree.increment_states.shape[0]
    assert np.all((tree.edge_u >= 0) & (tree.edge_u <= 1))
    assert np.all((tree.edge_increments >= 1) & (tree.edge_increments <= 10))
    for e, (parent, child) in enumerate(tree.edges):
        rep = replay(
            problem, options, [tree.edge_u[e]], [tree.edge_increments[e]], start=tree.vertices[parent]
        )
        np.testing.assert_array_equal(rep.final, tree.vertices[child])
        np.testing.assert_array_equal(rep.states, tree.edge_states(e))
        np.testing.assert_array_equal(rep.theta, tree.edge_thetas(e))
    assert tree.start_index >= 0 and np.array_equal(tree.vertices[tree.start_index], problem.start)
    assert r.stats.solutions_found == len(tree.goal_indices) >= 1


@pytest.mark.parametrize("planner", ["kpiece", "est"])
@pytest.mark.parametrize("scale", [None, (30.0 * DEG, 0.01, 0.01)])
def test_kpiece_and_est_reach_the_goal(planner, scale):
    toy = Toy(drift=DRIFT)
    problem = dataclasses.replace(toy.problem(), scale=scale)
    r = plan(problem, PlannerOptions(planner=planner, seed=4, max_iterations=20000))
    t = r.trajectory
    assert t.final[0] == PHI1 and t.steps == 30
    assert all(toy.cone(t.states[k])[0] <= t.theta[k] <= toy.cone(t.states[k])[1] for k in range(t.steps))
    assert r.stats.planner == planner


def test_iteration_limit_is_respected():
    options = PlannerOptions(seed=3, max_iterations=40, solutions=None, time_limit=60.0)
    r = plan(Toy().problem(), options)
    assert r.stats.iterations == 40
    assert r.stats.tree_vertices <= 41  # RRT adds at most one motion per iteration
    assert r.stats.propagations <= 40 * 10
    with pytest.raises(NoPlanFound):  # 3 iterations x 10 increments cannot cover 30 deg
        plan(Toy().problem(), PlannerOptions(seed=3, max_iterations=2, max_increments=10))


def test_time_limit_is_respected():
    options = PlannerOptions(seed=3, time_limit=0.3, solutions=None)
    r = plan(Toy().problem(), options)
    assert 0.3 <= r.stats.planning_time < 1.0 and r.stats.solutions_found > 1


def test_infeasible_problem_raises_no_plan_found():
    with pytest.raises(NoPlanFound) as err:
        plan(Toy(barrier=70.0 * DEG).problem(), PlannerOptions(seed=1, max_iterations=2000))
    assert 70.0 * DEG <= err.value.blocking_angle < 71.0 * DEG
    toy = Toy(drift=0.03)  # the target runs away faster than the grasp can slip
    with pytest.raises(NoPlanFound):
        plan(toy.problem(), PlannerOptions(seed=1, max_iterations=2000))


def test_invalid_start_raises_no_plan_found():
    toy = Toy()
    problem = KinoProblem(
        start=[PHI0, 0.2, 0.01],
        lower=[0.9, 0.0, 0.0],
        upper=[1.6, 0.2, 0.1],
        cone=toy.cone,
        step=toy.step,
        goal=GoalSpec(angle=PHI1),
    )
    with pytest.raises(NoPlanFound, match="start state is invalid"):
        plan(problem)


def test_min_margin_is_kept():
    r = plan(Toy().problem(), PlannerOptions(seed=1, min_margin=0.1, max_iterations=5000))
    assert r.stats.least_margin >= 0.1 - 1e-12
    assert r.trajectory.final[0] == PHI1


def test_preferred_direction_reduces_slip():
    problem = Toy().problem()
    plain = plan(problem, PlannerOptions(seed=1, max_iterations=5000))
    biased = plan(problem, PlannerOptions(seed=1, max_iterations=5000, preferred_weight=0.9))
    # least slip per increment is 0.004 h (the centre); uniform u averages about 0.012 h
    assert biased.stats.total_slip < 0.7 * plain.stats.total_slip
    assert biased.stats.total_slip < 1.3 * 0.004 * 30 * DEG
    with pytest.raises(ValueError, match="preferred"):
        plan(
            KinoProblem(
                problem.start, problem.lower, problem.upper, problem.cone, problem.step, problem.goal
            ),
            PlannerOptions(preferred_weight=0.5),
        )


def test_more_solutions_pick_the_largest_least_margin():
    r = plan(Toy().problem(), PlannerOptions(seed=2, solutions=8, max_iterations=20000))
    margins = r.stats.candidate_least_margins
    assert len(margins) == r.stats.solutions_found == 8
    assert r.stats.least_margin == max(margins) == r.trajectory.least_margin
    assert len(set(margins)) > 1


def test_goal_grasp_and_non_multiple_angle_and_extra_dims():
    toy = Toy()
    goal = GoalSpec(angle=60.3 * DEG, grasp=(0.063, 0.012), grasp_tolerance=0.0015)
    r = plan(toy.problem(goal, extra_dims=1), PlannerOptions(seed=1, max_iterations=30000))
    t = r.trajectory
    assert t.states.shape == (t.steps + 1, 4)
    assert t.final[0] == 60.3 * DEG
    assert t.rotation[-1] == pytest.approx(0.7 * DEG, abs=1e-12)  # shortened last increment
    assert math.hypot(t.final[1] - 0.063, t.final[2] - 0.012) <= 0.0015
    assert goal.satisfied(t.final)


def test_plan_is_json_ready():
    r = plan(Toy().problem(), PlannerOptions(seed=1, max_iterations=300, solutions=2))
    d = json.loads(json.dumps(r.to_dict()))
    assert len(d["trajectory"]["steps"]) == r.trajectory.steps
    assert len(d["tree"]["vertices"]) == r.stats.tree_vertices
    assert np.array_equal(np.array(d["tree"]["edges"]), r.tree.edges)
    assert d["trajectory"]["final"] == r.trajectory.final.tolist()
    assert d["stats"]["least_margin"] == r.stats.least_margin
    assert sum(c["increments"] for c in d["trajectory"]["controls"]) == r.trajectory.steps


def test_start_already_in_goal_gives_empty_plan():
    r = plan(Toy().problem(GoalSpec(angle=PHI0 - 0.2 * DEG)))
    assert r.trajectory.steps == 0 and r.tree.vertices.shape == (1, 3)


def test_bad_inputs_raise_value_error():
    toy = Toy()
    with pytest.raises(ValueError, match="dimension"):
        KinoProblem([1.0, 0.0], [0.0, 0.0], [2.0, 1.0], toy.cone, toy.step, GoalSpec(1.0))
    with pytest.raises(ValueError, match="outside"):
        KinoProblem([3.0, 0.0, 0.0], [0.0] * 3, [2.0] * 3, toy.cone, toy.step, GoalSpec(1.0))
    with pytest.raises(ValueError, match="max_step"):
        PlannerOptions(max_step=2.0 * DEG)
    with pytest.raises(ValueError, match="planner"):
        PlannerOptions(planner="sst")
    with pytest.raises(ValueError, match="angle_tolerance"):
        GoalSpec(angle=1.0, angle_tolerance=0.0)


def test_plan_frees_ompl_objects_and_import_leaves_stderr_alone():
    """A plan leaves nothing for nanobind to report at exit, and importing the planning layer
    installs no process-wide hook: a library user's own exit message still reaches stderr."""
    code = textwrap.dedent(f"""
        import atexit, runpy, sys
        atexit.register(lambda: print("user exit message", file=sys.stderr))
        from rrt_inhand.planning import ompl
        mod = runpy.run_path({str(Path(__file__))!r})
        mod["fingerprint"](1)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "nanobind" not in out.stderr
    assert "user exit message" in out.stderr


def test_improve_lowers_slip_keeps_every_direction_in_its_cone_and_replays():
    """Improvement under the cone oracle on the drifting toy: pulling every direction to the
    wedge's centre (least slip) lets the grasp fall out of the band (empty cone), so the
    search must settle in between; the result is still a solution of the problem."""
    from rrt_inhand.planning.ompl.improve import improve, relative_positions

    toy = Toy(drift=DRIFT)
    problem = toy.problem()
    options = PlannerOptions(seed=1, max_iterations=20000, preferred_weight=0.5)
    raw = plan(problem, options).trajectory
    imp = improve(problem, options, raw, toy.preferred, deadline=math.inf)
    t = imp.trajectory
    assert imp.slip_before == pytest.approx(raw.total_slip)
    assert imp.slip_after == pytest.approx(t.total_slip) and t.total_slip < raw.total_slip
    # lower bound: every increment slips at least 0.004 h (the gy term at the wedge centre)
    assert t.total_slip >= 0.004 * 30.0 * DEG
    # the pure least-slip plan is no solution (the target drifts 6 mm, the band is 4.4 mm) ...
    assert abs(raw.final[1] - toy.target(PHI1)) < HALF_BAND
    assert imp.accepted >= 1 and imp.converged and imp.rollouts >= 2
    # ... and the improved one is: goal angle, directions inside the cone, exact replay
    assert t.final[0] == PHI1 and abs(t.final[1] - toy.target(PHI1)) < HALF_BAND
    for k in range(t.steps):
        lo, hi = toy.cone(t.states[k])
        assert lo <= t.theta[k] <= hi
    plain = dataclasses.replace(options, preferred_weight=0.0)
    again = replay(problem, plain, t.controls_u, t.controls_increments)
    # (to rounding: a piece kept from the search is re-expressed as positions in its cones)
    np.testing.assert_allclose(again.states, t.states, rtol=0, atol=1e-12)
    u = relative_positions(t, 0.0)
    assert u.shape == (t.steps,) and np.all((0.0 <= u) & (u <= 1.0))
    # deterministic: the same inputs give the same plan
    assert improve(problem, options, raw, toy.preferred, math.inf).trajectory.states.tobytes() \
        == t.states.tobytes()


def test_search_progress_reports_iterations_states_and_time_left():
    reports = []
    plan(Toy(drift=DRIFT).problem(), PlannerOptions(seed=1, max_iterations=20000), reports.append)
    assert reports and all(r.max_iterations == 20000 for r in reports)
    assert [r.iterations for r in reports] == sorted(r.iterations for r in reports)
    last = reports[-1]
    assert last.solutions == 1 and last.best_slip > 0 and last.states > 30
    assert 0.0 <= last.time_left <= 10.0
