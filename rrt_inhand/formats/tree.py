"""Search tree files (JSON, format ``rrt-inhand-tree``, version 1): the one model and reader.

A tree has ``vertices`` (N, >= 3: phi rad, grasp x, y m, ...), ``edges`` (E, 2) parent/child
indices, per edge the world grasp-centre path (``edge_paths``, m), the mode label
(``edge_modes``) and optionally the control (``edge_controls``: u and increments), and the
solution's vertex indices (``solution``, start first).
"""

from __future__ import annotations

import json
from collections.abc import Hashable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rrt_inhand.errors import PlanFormatError
from rrt_inhand.formats.files import atomic_write, read_json_file

TREE_FORMAT = "rrt-inhand-tree"
TREE_VERSION = 1
_TREE_KEYS = {"format", "version", "vertices", "edges", "edge_paths", "edge_controls",
              "edge_modes", "solution"}


def _mode_label(value: object) -> Hashable:
    """A hashable label: strings and ints as they are, anything else as canonical JSON."""
    if isinstance(value, (str, int)) and not isinstance(value, bool):
        return value
    try:
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    except TypeError:
        raise PlanFormatError(f"edge_modes: got {value!r}, expected a JSON value") from None


@dataclass(frozen=True, eq=False)
class SearchTree:
    """A planner's search tree (file format ``rrt-inhand-tree``, version 1).

    ``vertices`` (N, 3): ``[phi rad, gx m, gy m]``; ``edges`` (E, 2) int vertex indices;
    ``edge_paths`` E arrays (k_e, 2) of world grasp-centre points along each edge (m; k_e may
    be 0 when unknown: the edge is then drawn in state space only); ``edge_modes`` E hashable
    labels; ``solution`` vertex indices of the solution path (consecutive vertices must be
    joined by an edge), empty if none.
    """

    vertices: np.ndarray
    edges: np.ndarray
    edge_paths: tuple[np.ndarray, ...]
    edge_modes: tuple[Hashable, ...]
    solution: tuple[int, ...] = ()
    edge_controls: np.ndarray | None = None

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise PlanFormatError(f"vertices: shape {v.shape}, expected (N, 3) finite "
                                  "[phi, gx, gy]")
        e = np.asarray(self.edges)
        if e.size == 0:
            e = np.zeros((0, 2), dtype=np.int64)
        if e.ndim != 2 or e.shape[1] != 2 or not np.issubdtype(e.dtype, np.integer):
            raise PlanFormatError(f"edges: shape {e.shape} dtype {e.dtype}, expected (E, 2) ints")
        if len(e) and (e.min() < 0 or e.max() >= len(v)):
            raise PlanFormatError(f"edges: indices in [{e.min()}, {e.max()}], expected "
                                  f"[0, {len(v) - 1}]")
        if len(self.edge_paths) != len(e) or len(self.edge_modes) != len(e):
            raise PlanFormatError(f"edge_paths/edge_modes: {len(self.edge_paths)}/"
                                  f"{len(self.edge_modes)} entries, expected one per edge "
                                  f"({len(e)})")
        paths = []
        for i, p in enumerate(self.edge_paths):
            a = np.asarray(p, dtype=float)
            if a.size == 0:
                a = np.zeros((0, 2))
            if a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
                raise PlanFormatError(f"edge_paths.{i}: shape {a.shape}, expected (k, 2) finite")
            a.flags.writeable = False
            paths.append(a)
        modes = tuple(self.edge_modes)
        for i, m in enumerate(modes):
            if not isinstance(m, Hashable):
                raise PlanFormatError(f"edge_modes.{i}: got {m!r}, expected a hashable label")
        sol = tuple(int(s) for s in self.solution)
        if any(not 0 <= s < len(v) for s in sol):
            raise PlanFormatError(f"solution: got {list(sol)}, expected indices in "
                                  f"[0, {len(v) - 1}]")
        v = v.copy()
        v.flags.writeable = False
        e = e.astype(np.int64)
        e.flags.writeable = False
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "edge_paths", tuple(paths))
        object.__setattr__(self, "edge_modes", modes)
        object.__setattr__(self, "solution", sol)
        if self.edge_controls is not None:
            c = np.asarray(self.edge_controls, dtype=float).reshape(len(e), -1)
            if not np.all(np.isfinite(c)):
                raise PlanFormatError("edge_controls: expected finite numbers")
            c.flags.writeable = False
            object.__setattr__(self, "edge_controls", c)
        self.solution_edges()  # raises if the solution is not a path of the tree

    def solution_edges(self) -> list[tuple[int, bool]]:
        """Edge index and direction (True = parent to child) of each solution step."""
        lookup: dict[tuple[int, int], int] = {}
        for i, (a, b) in enumerate(self.edges.tolist()):
            lookup.setdefault((a, b), i)
        out = []
        for a, b in zip(self.solution[:-1], self.solution[1:], strict=True):
            if (a, b) in lookup:
                out.append((lookup[(a, b)], True))
            elif (b, a) in lookup:
                out.append((lookup[(b, a)], False))
            else:
                raise PlanFormatError(f"solution: vertices {a} and {b} are consecutive but no "
                                      "edge joins them")
        return out

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "format": TREE_FORMAT, "version": TREE_VERSION,
            "vertices": self.vertices.tolist(), "edges": self.edges.tolist(),
            "edge_paths": [p.tolist() for p in self.edge_paths],
            "edge_modes": list(self.edge_modes), "solution": list(self.solution),
        }
        if self.edge_controls is not None:
            d["edge_controls"] = self.edge_controls.tolist()
        return d

    def save(self, path: str | Path) -> None:
        """Write the tree JSON atomically."""
        atomic_write(path, json.dumps(self.to_dict()) + "\n")

    def world_points(self) -> np.ndarray:
        """All world grasp-centre points of all edges, (n, 2) m."""
        if not self.edge_paths:
            return np.zeros((0, 2))
        return np.concatenate(self.edge_paths, axis=0)


def tree_from_dict(d: dict[str, Any]) -> SearchTree:
    """A :class:`SearchTree` from ``{"vertices", "edges", "edge_paths", "edge_modes",
    "solution"}`` (lists; ``edge_paths``, ``edge_modes``, ``solution`` optional).

    Vertices may have more than three columns (planner states ``(phi, gx, gy, ...)``); the
    first three are drawn. Missing ``edge_paths`` leave every edge without a world path;
    missing ``edge_modes`` label every edge ``"tree"``; mode values that are not strings or
    ints (e.g. mode dicts) become canonical JSON strings. Raises :class:`PlanFormatError`
    on malformed input.
    """
    _check_header(d)
    for key in ("vertices", "edges"):
        if not isinstance(d.get(key), list):
            raise PlanFormatError(f"{key}: expected a list")
    try:
        vertices = np.array(d["vertices"], dtype=float)
        edges = np.array(d["edges"], dtype=np.int64)
    except (TypeError, ValueError) as err:
        raise PlanFormatError(f"vertices/edges: {err}") from None
    if vertices.size == 0:
        vertices = vertices.reshape(0, 3)
    if vertices.ndim == 2 and vertices.shape[1] > 3:
        vertices = vertices[:, :3]  # planner states (phi, gx, gy, ...): draw the first three
    if edges.size == 0:
        edges = edges.reshape(0, 2)
    paths = d.get("edge_paths")
    if paths is None:
        paths = [[] for _ in range(len(edges))]
    modes = d.get("edge_modes")
    if modes is None:
        modes = ["tree"] * len(edges)
    if not isinstance(paths, list) or not isinstance(modes, list):
        raise PlanFormatError("edge_paths/edge_modes: expected lists")
    try:
        arrays = [np.array(p, dtype=float).reshape(-1, 2) for p in paths]
    except (TypeError, ValueError) as err:
        raise PlanFormatError(f"edge_paths: {err}") from None
    solution = d.get("solution") or []
    if not isinstance(solution, list):
        raise PlanFormatError("solution: expected a list of vertex indices")
    controls = d.get("edge_controls")
    try:
        ctl = None if controls is None else np.array(controls, dtype=float)
        sol = tuple(_index(s) for s in solution)
    except (TypeError, ValueError) as err:
        raise PlanFormatError(f"edge_controls/solution: {err}") from None
    return SearchTree(vertices=vertices, edges=edges, edge_paths=tuple(arrays),
                      edge_modes=tuple(_mode_label(m) for m in modes), solution=sol,
                      edge_controls=ctl)


def _check_header(d: object) -> None:
    if not isinstance(d, dict):
        raise PlanFormatError(f"tree: got {type(d).__name__}, expected a JSON object")
    if d.get("format", TREE_FORMAT) != TREE_FORMAT:
        raise PlanFormatError(f"format: expected {TREE_FORMAT!r}, got {d.get('format')!r}")
    if d.get("version", TREE_VERSION) != TREE_VERSION:
        raise PlanFormatError(f"version: this rrt-inhand reads tree version {TREE_VERSION}, "
                              f"the file is version {d.get('version')!r}")
    unknown = set(d) - _TREE_KEYS
    if unknown:
        raise PlanFormatError(f"{sorted(unknown)[0]}: unknown key of a search tree")


def _index(v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"{v!r} is not a vertex index")
    return v


def load_tree(path: str | Path) -> SearchTree:
    """Read and validate a search tree JSON file (:class:`PlanFormatError` naming the fault)."""
    return tree_from_dict(read_json_file(path, "tree", PlanFormatError))


def load_tree_json(path: str | Path) -> dict:
    """A search tree file's JSON dict, validated (raises :class:`PlanFormatError`)."""
    d = read_json_file(path, "tree", PlanFormatError)
    tree_from_dict(d)
    return d
