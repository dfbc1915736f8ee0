"""The executor's default motion limits, the one place they are set (import-light: no numpy,
so command-line parsers can show them). The timing law that uses them is
:mod:`rrt_inhand.formats.trajectory`; the executor, the CSV waypoint table and the plan
animation all take these defaults."""

DEFAULT_RATE_HZ = 250.0
"""Setpoint rate of the executor (Hz)."""
DEFAULT_MAX_SPEED = 0.01
"""Gripper speed limit of the executor (m/s): 10 mm/s."""
DEFAULT_MAX_ACCEL = 0.1
"""Gripper acceleration limit of the executor (m/s^2)."""
DEFAULT_CORNER_SHARE = 0.25
"""Share of the per-sample velocity change reserved for the turns at waypoints."""
