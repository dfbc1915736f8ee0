"""The contact-mode graph: modes a planner visited and the transitions it took between them.

A :class:`ModeGraph` wraps a ``networkx.DiGraph`` whose nodes are :attr:`ContactMode.key`
values (hashable, without continuous coordinates) with attributes ``mode`` (the mode's dict,
INTERFACES.md form, as first seen) and ``label``; edges are transitions with ``kind``
(``"make"``, ``"break"`` or ``"switch"``), ``count`` and ``states``: the states where the planner
took them (``angle`` rad, ``grasp`` m object frame, ``origin`` m world, and the guard's
``reason`` when a guard caused it).

Files: JSON (``{"format": "rrt-inhand-modegraph", "version": 1, ...}``) or GraphML (by the
``.graphml`` suffix; GraphML holds only strings and numbers, so dicts and lists are stored as
JSON strings and node ids are the mode labels).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import networkx as nx

from contact_modes import ContactMode
from rrt_inhand.errors import PlanFormatError, ScenarioError
from rrt_inhand.formats.files import atomic_write, read_json_file, read_text_file
from rrt_inhand.formats.scenario import mode_from_dict

FORMAT = "rrt-inhand-modegraph"
VERSION = 1
KINDS = ("make", "break", "switch")


def transition_kind(src: ContactMode, dst: ContactMode) -> str:
    """``"make"`` when ``dst`` only adds contacts to ``src``, ``"break"`` when it only removes
    some, ``"switch"`` otherwise (same contacts with other slides or rotation, or both)."""
    a = {c.key for c in src.contacts}
    b = {c.key for c in dst.contacts}
    if a < b:
        return "make"
    if b < a:
        return "break"
    return "switch"


def _state_dict(state, reason: str | None = None) -> dict:
    d = {"angle": float(state.angle), "grasp": [float(state.grasp[0]), float(state.grasp[1])],
         "origin": [float(state.origin[0]), float(state.origin[1])]}
    if reason is not None:
        d["reason"] = reason
    return d


def _node_key(mode_dict: dict) -> tuple:
    return mode_from_dict(mode_dict).key


class ModeGraph:
    """Contact modes (nodes) and transitions (edges) of a multi-mode plan or search."""

    def __init__(self, graph: nx.DiGraph | None = None, name: str = "") -> None:
        self.graph = nx.DiGraph() if graph is None else graph
        if name:
            self.graph.graph["scenario"] = name

    # -- building ------------------------------------------------------------------------------
    def add_mode(self, mode: ContactMode, **attrs) -> tuple:
        """Add a mode (idempotent); returns its node key. Extra attributes must be JSON values."""
        k = mode.key
        if k not in self.graph:
            self.graph.add_node(k, mode=mode.to_dict(), label=mode.label(), **attrs)
        elif attrs:
            self.graph.nodes[k].update(attrs)
        return k

    def add_transition(self, src: ContactMode, dst: ContactMode, state=None, kind: str | None = None,
                       reason: str | None = None) -> tuple[tuple, tuple]:
        """Record a transition ``src -> dst`` taken at ``state`` (a kinematics State or None)."""
        kind = transition_kind(src, dst) if kind is None else kind
        if kind not in KINDS:
            raise ValueError(f"transition kind must be one of {KINDS}, not {kind!r}")
        u, v = self.add_mode(src), self.add_mode(dst)
        if not self.graph.has_edge(u, v):
            self.graph.add_edge(u, v, kind=kind, count=0, states=[])
        e = self.graph.edges[u, v]
        e["count"] += 1
        if state is not None:
            e["states"].append(_state_dict(state, reason))
        return u, v

    # -- reading -------------------------------------------------------------------------------
    def modes(self) -> list[ContactMode]:
        return [mode_from_dict(d["mode"]) for _, d in self.graph.nodes(data=True)]

    def transitions(self) -> list[tuple[ContactMode, ContactMode, dict]]:
        n = self.graph.nodes
        return [(mode_from_dict(n[u]["mode"]), mode_from_dict(n[v]["mode"]), d)
                for u, v, d in self.graph.edges(data=True)]

    def path_labels(self, source: ContactMode, target: ContactMode) -> list[str]:
        """Labels of a shortest mode sequence from ``source`` to ``target`` (``NetworkXNoPath``
        when there is none)."""
        p = nx.shortest_path(self.graph, source.key, target.key)
        return [self.graph.nodes[k]["label"] for k in p]

    def __len__(self) -> int:
        return self.graph.number_of_nodes()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ModeGraph):
            return NotImplemented
        return (dict(self.graph.nodes(data=True)) == dict(other.graph.nodes(data=True))
                and {(u, v): d for u, v, d in self.graph.edges(data=True)}
                == {(u, v): d for u, v, d in other.graph.edges(data=True)}
                and self.graph.graph == other.graph.graph)

    __hash__ = None  # mutable

    # -- JSON ----------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        g = self.graph
        return {
            "format": FORMAT,
            "version": VERSION,
            "graph": dict(g.graph),
            "nodes": [{"mode": d["mode"], **{k: v for k, v in d.items() if k != "mode"}}
                      for _, d in g.nodes(data=True)],
            "edges": [{"source": g.nodes[u]["mode"], "target": g.nodes[v]["mode"], **d}
                      for u, v, d in g.edges(data=True)],
        }

    @staticmethod
    def from_dict(d) -> ModeGraph:
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise PlanFormatError(f"format: expected {FORMAT!r} (not an rrt-inhand mode graph)")
        if d.get("version") != VERSION:
            raise PlanFormatError(f"version: this rrt-inhand reads mode graph version {VERSION}, "
                                  f"the file is version {d.get('version')!r}")
        g = nx.DiGraph()
        g.graph.update(d.get("graph", {}))
        try:
            for n in d["nodes"]:
                g.add_node(_node_key(n["mode"]), **n)
            for e in d["edges"]:
                attrs = {k: v for k, v in e.items() if k not in ("source", "target")}
                g.add_edge(_node_key(e["source"]), _node_key(e["target"]), **attrs)
        except (KeyError, TypeError, AttributeError) as exc:
            raise PlanFormatError(f"mode graph: malformed node or edge ({exc!r})") from None
        except ScenarioError as exc:
            raise PlanFormatError(f"mode graph: bad mode ({exc})") from None
        return ModeGraph(g)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, allow_nan=False)

    # -- GraphML -------------------------------------------------------------------------------
    def to_graphml_graph(self) -> nx.DiGraph:
        """A copy with string node ids (labels) and only string / number attributes."""
        out = nx.DiGraph()
        for k, v in self.graph.graph.items():
            out.graph[k] = _flat(v)
        ids = {}
        for k, d in self.graph.nodes(data=True):
            ident = d["label"]
            if ident in ids.values():
                raise ValueError(f"two modes share the label {ident!r}")
            ids[k] = ident
            out.add_node(ident, **{a: _flat(v) for a, v in d.items()})
        for u, v, d in self.graph.edges(data=True):
            out.add_edge(ids[u], ids[v], **{a: _flat(v) for a, v in d.items()})
        return out

    @staticmethod
    def from_graphml_graph(h: nx.DiGraph) -> ModeGraph:
        g = nx.DiGraph()
        g.graph.update({k: _unflat(v) for k, v in h.graph.items()
                        if k not in ("node_default", "edge_default")})
        keys = {}
        for ident, d in h.nodes(data=True):
            attrs = {a: _unflat(v) for a, v in d.items()}
            if "mode" not in attrs:
                raise PlanFormatError(f"mode graph node {ident!r}: no mode attribute")
            keys[ident] = _node_key(attrs["mode"])
            g.add_node(keys[ident], **attrs)
        for u, v, d in h.edges(data=True):
            g.add_edge(keys[u], keys[v], **{a: _unflat(x) for a, x in d.items()})
        return ModeGraph(g)

    # -- files ---------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write JSON, or GraphML when the name ends in ``.graphml`` (atomically)."""
        p = Path(path)
        if p.suffix.lower() == ".graphml":
            text = "\n".join(nx.generate_graphml(self.to_graphml_graph())) + "\n"
        else:
            text = self.to_json() + "\n"
        atomic_write(p, text)

    @staticmethod
    def load(path: str | Path) -> ModeGraph:
        """Read a mode graph file (JSON, or GraphML by its suffix) through the safe reader."""
        p = Path(path)
        if p.suffix.lower() != ".graphml":
            return ModeGraph.from_dict(read_json_file(p, "mode graph", PlanFormatError))
        text = read_text_file(p, "mode graph", PlanFormatError)
        try:
            return ModeGraph.from_graphml_graph(nx.parse_graphml(text))
        except (nx.NetworkXError, ValueError, SyntaxError) as exc:
            raise PlanFormatError(f"{p}: not a GraphML mode graph ({exc})") from None


_JSON_PREFIX = "json:"


def _flat(v):
    """A GraphML-safe attribute: strings, ints, floats and bools as they are, else JSON."""
    if isinstance(v, bool | int | str) or (isinstance(v, float) and math.isfinite(v)):
        if isinstance(v, str) and v.startswith(_JSON_PREFIX):
            return _JSON_PREFIX + json.dumps(v)
        return v
    return _JSON_PREFIX + json.dumps(v, allow_nan=False)


def _unflat(v):
    if isinstance(v, str) and v.startswith(_JSON_PREFIX):
        return json.loads(v[len(_JSON_PREFIX):])
    return v


__all__ = ["FORMAT", "KINDS", "VERSION", "ModeGraph", "transition_kind"]
