"""The project's one error hierarchy (root lives in the mechanics layer so every layer can use it)."""

from __future__ import annotations


class RrtInhandError(Exception):
    """Base of every error rrt-inhand raises on purpose."""


class ScenarioError(RrtInhandError):
    """A scenario value or file is malformed.

    ``key`` names the offending key (dotted, as in the TOML file), ``value`` is what was found
    and ``expected`` says what was expected; ``str(err)`` is one line naming all three.
    """

    def __init__(self, key: str, value: object, expected: str) -> None:
        self.key = key
        self.value = value
        self.expected = expected
        super().__init__(f"{key}: got {value!r}, expected {expected}")


class ModeError(RrtInhandError):
    """A contact mode is not supported by the mechanics or contradicts the geometry."""
