"""State codec and OMPL spaces.

OMPL sees scaled states ``z = (x - lower) / scale`` (the unit cube when ``scale`` is
``upper - lower``), so its Euclidean metric and the KPIECE1/EST projection cells weigh angle and
grasp by ``scale``; the mechanics callables always see physical ``x``. The control space is
``u`` in ``[0, 1]`` (one dimension) with a duration counted in increments (propagation step 1).
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import contextmanager

import numpy as np
from ompl import base as ob
from ompl import control as oc
from ompl import util as ou

from rrt_inhand.planning.ompl.problem import KinoProblem, PlannerOptions


class StateCodec:
    """Physical state ``x`` (n,) <-> OMPL coordinates ``z`` (tuples, hashable keys)."""

    def __init__(self, problem: KinoProblem) -> None:
        self.n = problem.dim
        self.lower = problem.lower
        self.scale = problem.scale
        self.z_high: list[float] = ((problem.upper - problem.lower) / problem.scale).tolist()

    def key(self, x: np.ndarray) -> tuple[float, ...]:
        """OMPL (scaled) coordinates of ``x`` as a hashable key."""
        return tuple(self.z(x))

    def z(self, x: np.ndarray) -> list[float]:
        """OMPL (scaled) coordinates of ``x``."""
        return ((x - self.lower) / self.scale).tolist()

    def x(self, key: tuple[float, ...]) -> np.ndarray:
        """Physical state (read-only) of OMPL coordinates ``key``: rounding may differ from the
        exact state that was encoded (the session keeps exact states in its log)."""
        x = self.lower + np.array(key) * self.scale
        x.setflags(write=False)
        return x

    def z_component(self, i: int, value: float) -> float:
        """Scaled coordinate ``i`` of a physical ``value``, clamped into the bounds."""
        return min(max((value - self.lower[i]) / self.scale[i], 0.0), self.z_high[i])


class _Projection(ob.ProjectionEvaluator):
    """Projection onto the scaled (phi, gx, gy) coordinates for KPIECE1/EST, cells of
    ``1 / cells`` (scaled units).

    Cell sizes must be user-configured, or ``StateSpace.setup`` replaces a registered default
    projection by its own; ``setCellSizes(dim, size)`` needs the cell-size vector sized first,
    which ``inferCellSizes`` does from the bounds.
    """

    def __init__(self, space: ob.StateSpace, z_high: list[float], cells: int) -> None:
        super().__init__(space)
        bounds = ob.RealVectorBounds(3)
        bounds.setLow(0.0)
        for i in range(3):
            bounds.setHigh(i, z_high[i])
        self.setBounds(bounds)
        self.inferCellSizes()
        for i in range(3):
            self.setCellSizes(i, 1.0 / cells)

    def getDimension(self) -> int:  # noqa: N802 (OMPL API)
        return 3

    def project(self, state, projection) -> None:
        projection[0] = state[0]
        projection[1] = state[1]
        projection[2] = state[2]


class Spaces:
    """The OMPL state space (scaled box), control space (``u`` in [0, 1]) and space information
    with the session's propagator and validity checker; ``projection`` is kept referenced here
    for KPIECE1/EST (``None`` for RRT)."""

    def __init__(self, codec: StateCodec, options: PlannerOptions,
                 propagate: Callable, is_valid: Callable) -> None:
        n = codec.n
        self.space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        bounds.setLow(0.0)
        for i, high in enumerate(codec.z_high):
            bounds.setHigh(i, high)
        self.space.setBounds(bounds)
        self.projection = None
        if options.planner != "rrt":
            self.projection = _Projection(self.space, codec.z_high, options.projection_cells)
            self.space.registerDefaultProjection(self.projection)
        self.cspace = oc.RealVectorControlSpace(self.space, 1)
        cbounds = ob.RealVectorBounds(1)
        cbounds.setLow(0.0)
        cbounds.setHigh(1.0)
        self.cspace.setBounds(cbounds)
        si = oc.SpaceInformation(self.space, self.cspace)
        si.setStatePropagator(propagate)
        si.setStateValidityChecker(is_valid)
        si.setPropagationStepSize(1.0)
        si.setMinMaxControlDuration(options.min_increments, options.max_increments)
        si.setup()
        self.si = si

    def state(self, key: tuple[float, ...]):
        """A new OMPL state with coordinates ``key``."""
        s = self.space.allocState()
        s[0 : len(key)] = list(key)
        return s


@contextmanager
def ompl_log_level(level: ou.LogLevel):
    """OMPL's log level set to ``level`` for the block."""
    previous = ou.getLogLevel()
    ou.setLogLevel(level)
    try:
        yield
    finally:
        ou.setLogLevel(previous)
