"""What a solve returns: the replayed trajectory, the tree with every edge's control, the stats."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


def _ro(a: Any, dtype: type = float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The increments of a plan, replayed exactly through ``step``.

    ``states`` (K+1, n): state at the start of each increment, then the final state.
    ``theta`` (K,) rad: gripper direction of each increment (world frame).
    ``gripper_delta`` (K, 2) m: gripper translation of each increment (world frame).
    ``cone`` (K, 2) rad: ``[lo, hi]`` of the cone at each increment's start state.
    ``rotation`` (K,) rad: object rotation of each increment (``max_step``, shorter when
    landing on the goal angle).
    ``controls_u`` (M,), ``controls_increments`` (M,): the OMPL controls (``u`` in [0, 1],
    number of increments) that generate the increments, in order.
    """

    states: np.ndarray
    theta: np.ndarray
    gripper_delta: np.ndarray
    cone: np.ndarray
    rotation: np.ndarray
    controls_u: np.ndarray
    controls_increments: np.ndarray

    @property
    def steps(self) -> int:
        """Number of increments ``K``."""
        return int(self.theta.shape[0])

    @property
    def final(self) -> np.ndarray:
        """Final state (n,)."""
        return self.states[-1]

    @property
    def margin(self) -> np.ndarray:
        """(K,) rad: distance of each direction to the nearer edge of its cone."""
        return np.minimum(self.theta - self.cone[:, 0], self.cone[:, 1] - self.theta)

    @property
    def least_margin(self) -> float:
        """Smallest margin over the increments (rad); ``inf`` for an empty trajectory."""
        return float(self.margin.min()) if self.steps else math.inf

    @property
    def slip(self) -> np.ndarray:
        """(K,) m: in-hand slip of each increment, ``|change of (gx, gy)|``."""
        return np.linalg.norm(np.diff(self.states[:, 1:3], axis=0), axis=1)

    @property
    def total_slip(self) -> float:
        """Sum of the per-increment slips (m)."""
        return float(self.slip.sum())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (SI units, radians): one entry per increment plus the final state."""
        steps = [
            {
                "state": self.states[k].tolist(),
                "theta": float(self.theta[k]),
                "gripper_delta": self.gripper_delta[k].tolist(),
                "cone": self.cone[k].tolist(),
                "rotation": float(self.rotation[k]),
            }
            for k in range(self.steps)
        ]
        controls = [
            {"u": float(u), "increments": int(c)}
            for u, c in zip(self.controls_u, self.controls_increments, strict=True)
        ]
        return {"steps": steps, "final": self.final.tolist(), "controls": controls}


@dataclass(frozen=True, eq=False)
class Tree:
    """The planner's tree (search graph) with the control of every edge.

    ``vertices`` (N, n) exact states; ``edges`` (E, 2) int ``(parent, child)`` vertex indices;
    ``edge_u`` (E,) control ``u``; ``edge_increments`` (E,) number of increments ``k_e``.
    Increments of all edges are stored flat, edge ``e`` owning rows
    ``edge_offsets[e]:edge_offsets[e + 1]``: ``increment_theta`` (S,) rad directions and
    ``increment_states`` (S, n) the state after each increment (its last row is the child).
    ``start_index`` is the start vertex, ``goal_indices`` the vertices in the goal region.
    """

    vertices: np.ndarray
    edges: np.ndarray
    edge_u: np.ndarray
    edge_increments: np.ndarray
    increment_theta: np.ndarray
    increment_states: np.ndarray
    start_index: int
    goal_indices: np.ndarray

    @property
    def edge_offsets(self) -> np.ndarray:
        """(E+1,) start row of each edge's increments in the flat arrays."""
        return np.concatenate(([0], np.cumsum(self.edge_increments))).astype(np.int64)

    def edge_states(self, e: int) -> np.ndarray:
        """(k_e + 1, n) states along edge ``e``, parent vertex first, child vertex last."""
        off = self.edge_offsets
        parent = self.vertices[self.edges[e, 0]][None, :]
        return np.vstack((parent, self.increment_states[off[e] : off[e + 1]]))

    def edge_thetas(self, e: int) -> np.ndarray:
        """(k_e,) directions (rad) of the increments of edge ``e``."""
        off = self.edge_offsets
        return self.increment_theta[off[e] : off[e + 1]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of all arrays (nested lists)."""
        return {
            "vertices": self.vertices.tolist(),
            "edges": self.edges.tolist(),
            "edge_u": self.edge_u.tolist(),
            "edge_increments": self.edge_increments.tolist(),
            "increment_theta": self.increment_theta.tolist(),
            "increment_states": self.increment_states.tolist(),
            "start_index": self.start_index,
            "goal_indices": self.goal_indices.tolist(),
        }


@dataclass(frozen=True)
class PlanStats:
    """Per-plan numbers: ``planning_time`` (s, OMPL solving), ``iterations`` (planner loop
    iterations), ``propagations`` (increments computed), ``tree_vertices``,
    ``solutions_found`` and the least margin (rad) of each, and of the returned plan:
    ``steps``, ``total_slip`` (m), ``least_margin`` (rad)."""

    planner: str
    seed: int
    planning_time: float
    iterations: int
    propagations: int
    tree_vertices: int
    solutions_found: int
    candidate_least_margins: tuple[float, ...]
    steps: int
    total_slip: float
    least_margin: float

    @property
    def propagations_per_second(self) -> float:
        """Increments per second of planning time."""
        return self.propagations / self.planning_time if self.planning_time > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``least_margin`` of an empty plan is ``None``)."""

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "planner": self.planner,
            "seed": self.seed,
            "planning_time": self.planning_time,
            "iterations": self.iterations,
            "propagations": self.propagations,
            "propagations_per_second": self.propagations_per_second,
            "tree_vertices": self.tree_vertices,
            "solutions_found": self.solutions_found,
            "candidate_least_margins": [num(m) for m in self.candidate_least_margins],
            "steps": self.steps,
            "total_slip": self.total_slip,
            "least_margin": num(self.least_margin),
        }


@dataclass(frozen=True, eq=False)
class PlanResult:
    """What :func:`plan` returns: the chosen trajectory, the whole tree and the numbers."""

    trajectory: Trajectory
    tree: Tree
    stats: PlanStats

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict with keys ``trajectory``, ``tree``, ``stats``."""
        return {
            "trajectory": self.trajectory.to_dict(),
            "tree": self.tree.to_dict(),
            "stats": self.stats.to_dict(),
        }

