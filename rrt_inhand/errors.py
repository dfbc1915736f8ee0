"""Errors of the planning, file and robot layers (all derive from :class:`RrtInhandError`)."""

from __future__ import annotations

from contact_modes.errors import ModeError, RrtInhandError, ScenarioError

__all__ = [
    "ModeError",
    "ModeBroken",
    "NoPlanFound",
    "PlanFormatError",
    "RobotError",
    "RrtInhandError",
    "ScenarioError",
]


class NoPlanFound(RrtInhandError):
    """No plan reaches the goal. ``blocking_angle`` (rad) is where progress stopped, if known."""

    def __init__(self, message: str, blocking_angle: float | None = None) -> None:
        self.blocking_angle = blocking_angle
        super().__init__(message)


class PlanFormatError(RrtInhandError):
    """A plan file is malformed, of another format or of another version."""


class RobotError(RrtInhandError):
    """The robot (simulated or remote) faulted: lost connection, rejected setpoint, watchdog."""


class ModeBroken(RrtInhandError):
    """Execution lost the planned contact mode (contact separated or slipped too far)."""
