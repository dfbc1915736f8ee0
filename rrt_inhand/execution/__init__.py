"""Execute plans on robots: time parameterisation, drivers (MuJoCo, TCP), the reference
server and the executor loop with its report (``ARCHITECTURE.md``, Executor)."""

from __future__ import annotations

from collections.abc import Callable

from rrt_inhand.execution.driver import (
    Driver,
    KinematicDriver,
    Limits,
    LimitViolation,
    ObjectObservation,
    RobotState,
    Setpoint,
    StartPose,
)
from rrt_inhand.execution.execute import (
    ContactReport,
    ExecutionProgress,
    ExecutionReport,
    execute,
)
from rrt_inhand.execution.trajectory import (
    Trajectory,
    plan_waypoints,
    time_parameterise,
    trajectory_from_plan,
)

__all__ = [
    "DRIVERS",
    "SCHEMES",
    "ContactReport",
    "Driver",
    "ExecutionProgress",
    "ExecutionReport",
    "KinematicDriver",
    "LimitViolation",
    "Limits",
    "ObjectObservation",
    "RobotState",
    "Setpoint",
    "StartPose",
    "Trajectory",
    "execute",
    "open_driver",
    "plan_waypoints",
    "time_parameterise",
    "trajectory_from_plan",
]


def _sim(spec: str, **options) -> Driver:
    from rrt_inhand.execution.sim import SimDriver, SimOptions

    return SimDriver(SimOptions(**options))


def _kinematic(spec: str, **options) -> Driver:
    return KinematicDriver(**options)


def _tcp(spec: str, **options) -> Driver:
    from rrt_inhand.execution.tcp import TcpDriver

    return TcpDriver(spec, **options)


# Robots by name, then by URL scheme (``scheme://...``): (factory(spec, **options), usage).
# Another robot is one more entry (e.g. "franka": (_franka, "franka://HOST")); factories
# import their dependencies lazily.
DRIVERS: dict[str, tuple[Callable[..., Driver], str]] = {
    "sim": (_sim, "sim"),
    "kinematic": (_kinematic, "kinematic"),
}
def _franka(spec: str, **options) -> Driver:
    from rrt_inhand.execution.franka import FrankaDriver, parse_franka_url

    host, url_options = parse_franka_url(spec)
    return FrankaDriver(host, **(url_options | options))


SCHEMES: dict[str, tuple[Callable[..., Driver], str]] = {
    "tcp": (_tcp, "tcp://HOST:PORT"),
    "franka": (_franka, "franka://HOST"),
}


def open_driver(spec: str, **options) -> Driver:
    """A driver from a short spec: ``"sim"`` (MuJoCo; ``options`` are
    :class:`~rrt_inhand.execution.sim.SimOptions` fields), ``"kinematic"`` (in-process ideal
    robot), ``"tcp://HOST:PORT"`` (``options`` go to
    :class:`~rrt_inhand.execution.tcp.TcpDriver`) or ``"franka://HOST[?realtime=enforce]"`` (a
    Franka FR3 through franky, :class:`~rrt_inhand.execution.franka.FrankaDriver`); see
    :data:`DRIVERS` and :data:`SCHEMES`.
    :class:`ValueError` for anything else."""
    if spec in DRIVERS:
        return DRIVERS[spec][0](spec, **options)
    scheme, sep, _ = spec.partition("://")
    if sep and scheme in SCHEMES:
        return SCHEMES[scheme][0](spec, **options)
    usages = [u for _, u in DRIVERS.values()] + [u for _, u in SCHEMES.values()]
    listed = ", ".join(f"'{u}'" for u in usages[:-1]) + f" or '{usages[-1]}'"
    raise ValueError(f"robot must be {listed}, got {spec!r}")
