"""Execute plans on robots: time parameterisation, drivers (MuJoCo, TCP), the reference
server and the executor loop with its report (``ARCHITECTURE.md``, Executor)."""

from __future__ import annotations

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


def open_driver(spec: str, **options) -> Driver:
    """A driver from a short spec: ``"sim"`` (MuJoCo; ``options`` are
    :class:`~rrt_inhand.execution.sim.SimOptions` fields), ``"kinematic"`` (in-process ideal
    robot), ``"tcp://HOST:PORT"`` (``options`` go to
    :class:`~rrt_inhand.execution.tcp.TcpDriver`) or ``"franka://HOST[?realtime=enforce]"`` (a
    Franka FR3 through franky; the URL's and ``options`` go to
    :class:`~rrt_inhand.execution.franka.FrankaDriver`).
    :class:`ValueError` for anything else."""
    if spec == "sim":
        from rrt_inhand.execution.sim import SimDriver, SimOptions

        return SimDriver(SimOptions(**options))
    if spec == "kinematic":
        return KinematicDriver(**options)
    if spec.startswith("tcp://"):
        from rrt_inhand.execution.tcp import TcpDriver

        return TcpDriver(spec, **options)
    if spec.startswith("franka://"):
        from rrt_inhand.execution.franka import FrankaDriver, parse_franka_url

        host, url_options = parse_franka_url(spec)
        return FrankaDriver(host, **(url_options | options))
    raise ValueError(f"robot must be 'sim', 'kinematic', 'tcp://HOST:PORT' or 'franka://HOST', "
                     f"got {spec!r}")
