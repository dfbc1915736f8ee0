"""Contact modes as hashable values (paper Sec. III: p_i, n_i, CC_i, SL_i).

A mode is a rotation sense plus a tuple of contacts; each contact sticks (``slide = 0``) or
slides along its tangent ``t = (n_y, -n_x)`` (``slide = -1 / +1``). Modes are frozen and hashable
so they can be nodes of the mode graph.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import ModelError

ROTATIONS = {"cw": -1, "ccw": +1}


def _slide(key: str, value: object) -> int:
    if isinstance(value, bool) or value not in (-1, 0, 1):
        raise ModelError(key, value, "-1, 0 or +1")
    return int(value)  # type: ignore[arg-type]


@dataclass(frozen=True)
class VertexContact:
    """Object vertex ``vertex`` on environment surface ``surface``."""

    vertex: int
    surface: str
    slide: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.vertex, bool) or not isinstance(self.vertex, int) or self.vertex < 0:
            raise ModelError("mode.contacts.vertex", self.vertex, "a vertex index >= 0")
        if not isinstance(self.surface, str):
            raise ModelError("mode.contacts.surface", self.surface, "a surface name")
        object.__setattr__(self, "slide", _slide("mode.contacts.slide", self.slide))

    @property
    def key(self) -> tuple:
        """Identity of the contact pair, without the slide state."""
        return ("vertex", self.vertex, self.surface)

    def to_dict(self) -> dict:
        return {"vertex": self.vertex, "surface": self.surface, "slide": self.slide}

    def label(self) -> str:
        return f"v{self.vertex}@{self.surface}:{_SLIDE_LABEL[self.slide]}"


@dataclass(frozen=True)
class CornerContact:
    """Environment corner ``corner`` on object face ``face`` at ``along`` (m from vertex ``face``).

    ``along`` is a continuous coordinate that changes while the corner slides; it is part of the
    value (the mode graph uses :attr:`ContactMode.key`, which leaves it out).
    """

    corner: str
    face: int
    along: float
    slide: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.corner, str):
            raise ModelError("mode.contacts.corner", self.corner, "a corner name")
        if isinstance(self.face, bool) or not isinstance(self.face, int) or self.face < 0:
            raise ModelError("mode.contacts.face", self.face, "a face index >= 0")
        try:
            object.__setattr__(self, "along", float(self.along))
        except (TypeError, ValueError):
            raise ModelError("mode.contacts.along", self.along, "a distance in m") from None
        object.__setattr__(self, "slide", _slide("mode.contacts.slide", self.slide))

    @property
    def key(self) -> tuple:
        return ("corner", self.corner, self.face)

    def to_dict(self) -> dict:
        return {"corner": self.corner, "face": self.face, "along": self.along, "slide": self.slide}

    def label(self) -> str:
        return f"{self.corner}@f{self.face}:{_SLIDE_LABEL[self.slide]}"


Contact = VertexContact | CornerContact
_SLIDE_LABEL = {0: "stick", -1: "slide-", 1: "slide+"}


@dataclass(frozen=True)
class ContactMode:
    """A contact mode: rotation sense (``"cw"``/``"ccw"``) and the active contacts."""

    rotation: str
    contacts: tuple[Contact, ...]

    def __post_init__(self) -> None:
        if self.rotation not in ROTATIONS:
            raise ModelError("mode.rotation", self.rotation, '"cw" or "ccw"')
        contacts = tuple(self.contacts)
        for c in contacts:
            if not isinstance(c, (VertexContact, CornerContact)):
                raise ModelError("mode.contacts", c, "vertex or corner contacts")
        if len({c.key for c in contacts}) != len(contacts):
            raise ModelError("mode.contacts", self.contacts, "each contact listed once")
        object.__setattr__(self, "contacts", contacts)

    @property
    def omega(self) -> int:
        """Sign of the object's angular rate: -1 cw, +1 ccw."""
        return ROTATIONS[self.rotation]

    @property
    def key(self) -> tuple:
        """Hashable identity without continuous coordinates (graph node key)."""
        return (self.rotation, tuple((c.key, c.slide) for c in self.contacts))

    def label(self) -> str:
        inner = ", ".join(c.label() for c in self.contacts) or "free"
        return f"{self.rotation}[{inner}]"

    def to_dict(self) -> dict:
        return {"rotation": self.rotation, "contacts": [c.to_dict() for c in self.contacts]}

    @staticmethod
    def from_dict(d: dict, key: str = "mode") -> ContactMode:
        """Build a mode from its TOML/JSON form (``{"rotation": ..., "contacts": [...]}``)."""
        if not isinstance(d, dict):
            raise ModelError(key, d, "a table with rotation and contacts")
        if "rotation" not in d:
            raise ModelError(f"{key}.rotation", None, '"cw" or "ccw" (missing key)')
        raw = d.get("contacts", [])
        if not isinstance(raw, list):
            raise ModelError(f"{key}.contacts", raw, "a list of contacts")
        contacts: list[Contact] = []
        for i, c in enumerate(raw):
            ck = f"{key}.contacts.{i}"
            if not isinstance(c, dict):
                raise ModelError(ck, c, "a table")
            if "vertex" in c:
                unknown = set(c) - {"vertex", "surface", "slide"}
                if unknown or "surface" not in c:
                    raise ModelError(ck, c, "{vertex, surface, slide}")
                contacts.append(VertexContact(c["vertex"], c["surface"], c.get("slide", 0)))
            elif "corner" in c:
                unknown = set(c) - {"corner", "face", "along", "slide"}
                if unknown or "face" not in c or "along" not in c:
                    raise ModelError(ck, c, "{corner, face, along, slide}")
                contacts.append(CornerContact(c["corner"], c["face"], c["along"], c.get("slide", 0)))
            else:
                raise ModelError(ck, c, "a vertex contact {vertex, surface, slide} or "
                                    "a corner contact {corner, face, along, slide}")
        return ContactMode(d["rotation"], tuple(contacts))
