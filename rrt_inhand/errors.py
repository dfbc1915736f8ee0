"""The application's one error hierarchy (root :class:`RrtInhandError`).

Import-light on purpose (no numpy, no mechanics): the command line imports it to build its
parser. Errors of the mechanics layer (:class:`contact_modes.errors.ContactModesError`) are
turned into these at the boundaries (the scenario validator, the command line).
"""

from __future__ import annotations

__all__ = [
    "ModeBroken",
    "NoPlanFound",
    "NotCertified",
    "PlanFormatError",
    "PlanRefused",
    "RobotError",
    "RrtInhandError",
    "ScenarioError",
    "TaskMissed",
    "UsageError",
]


class RrtInhandError(Exception):
    """Base of every error rrt-inhand raises on purpose."""


class UsageError(RrtInhandError):
    """A command-line option or combination of options is invalid (exit 2)."""


class ScenarioError(RrtInhandError):
    """A scenario value or file is malformed.

    ``key`` names the offending key (dotted path as in the TOML file, e.g.
    ``surfaces[0].normal``), ``value`` is what was found and ``expected`` what was expected;
    ``str(err)`` is one line naming all three.
    """

    def __init__(self, key: str, value: object, expected: str) -> None:
        self.key = key
        self.value = value
        self.expected = expected
        super().__init__(f"{key}: got {_short(value)}, expected {expected}")

    @classmethod
    def file(cls, path: str, problem: str) -> ScenarioError:
        """The scenario file itself is unusable (missing, not a regular file, too large, not
        UTF-8, not TOML): ``str(err)`` is ``"PATH: PROBLEM"``."""
        err = cls.__new__(cls)
        err.key, err.value, err.expected = "(file)", path, problem
        Exception.__init__(err, f"{path}: {problem}")
        return err


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class PlanFormatError(RrtInhandError):
    """A plan, tree or mode-graph file is malformed, of another format or of another version."""


class PlanRefused(PlanFormatError):
    """The executor's pre-flight check found a plan contradicting itself or its scenario
    (exit 2); nothing was sent to the robot."""


class NoPlanFound(RrtInhandError):
    """No plan reaches the goal. ``blocking_angle`` (rad) is where progress stopped, if known."""

    def __init__(self, message: str, blocking_angle: float | None = None) -> None:
        self.blocking_angle = blocking_angle
        super().__init__(message)


class NotCertified(RrtInhandError):
    """A plan failed certification (``rrt-inhand certify``, exit 3)."""


class RobotError(RrtInhandError):
    """The robot (simulated or remote) faulted: lost connection, rejected setpoint, watchdog."""


class ModeBroken(RrtInhandError):
    """Execution lost the planned contact mode (contact separated or slipped too far)."""


class TaskMissed(RrtInhandError):
    """Execution kept the mode but missed the task (final angle or grasp out of tolerance)."""
