"""Errors of the mechanics layer (root :class:`ContactModesError`).

The application (:mod:`rrt_inhand`) has its own hierarchy; its scenario validator turns a
:class:`ModelError` into its ``ScenarioError`` naming the same key.
"""

from __future__ import annotations


class ContactModesError(Exception):
    """Base of every error :mod:`contact_modes` raises on purpose."""


class ModelError(ContactModesError, ValueError):
    """A model value (object, grasp, environment, mode, task, uncertainty) is invalid.

    ``key`` names the offending value (dotted, as in a scenario file), ``value`` is what was
    found and ``expected`` says what was expected; ``str(err)`` is one line naming all three.
    """

    def __init__(self, key: str, value: object, expected: str) -> None:
        self.key = key
        self.value = value
        self.expected = expected
        super().__init__(f"{key}: got {value!r}, expected {expected}")


class ModeError(ContactModesError):
    """A contact mode is not supported by the mechanics or contradicts the geometry."""


class BackendError(ContactModesError, ValueError):
    """``CONTACT_MODES_JIT`` names no kernel backend (see :mod:`contact_modes._jit`)."""
