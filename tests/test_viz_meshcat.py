"""meshcat drawing: geometry, plan animation, tree, static HTML (headless Chromium), viewer."""

from __future__ import annotations

import _thread
import base64
import json
import math
import os
import re
import socket
import subprocess
import threading
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import umsgpack

from rrt_inhand.errors import PlanFormatError, ScenarioError
from rrt_inhand.formats.tree import SearchTree, tree_from_dict
from viz.build import build_scene
from viz.html import (
    PAGE_NODE,
    _viewer_js,
    live_page_html,
    page_data,
    static_html,
    write_plan_html,
    write_static_html,
)
from viz.plan import plan_frames
from viz.scene import (
    ScenarioGeometry,
    SceneView,
    Style,
    extrude_polygon,
    fit_view,
    ribbon_mesh,
    rot2,
    slab_for_surface,
    triangulate_polygon,
    wedge_mesh,
)
from viz.tree import faint, mode_colors, synthetic_pivot_tree
from viz.viewer import MeshcatViewer, serve

CHROMIUM = "/usr/bin/chromium"
needs_chromium = pytest.mark.skipif(
    not os.path.exists(CHROMIUM),
    reason="headless Chromium not installed (/usr/bin/chromium; "
           "apt-get update && apt-get install -y chromium)")

S1 = {
    "name": "paper-single-pivot",
    "object": {"vertices": [[0.0, 0.0], [0.2, 0.0], [0.2, 0.082], [0.0, 0.082]],
               "mass": 0.085, "com": [0.1, 0.041]},
    "grasp": {"position": [0.06, 0.01], "friction": 0.4, "force": 20.0,
              "patch_radius": 0.01, "fingers": 2},
    "surfaces": [{"name": "table", "point": [0.0, 0.0], "normal": [0.0, 1.0],
                  "friction": 0.25}],
    "mode": {"rotation": "cw", "contacts": [{"vertex": 0, "surface": "table", "slide": 0}]},
    "task": {"start_angle_deg": 90.0, "goal_angle_deg": 60.0},
}

# pure colours for pixel classification
PURE = Style(object_color=0x0000FF, environment_color=0x00FF00, mode_palette=(0xFF00FF,),
             solution_color=0xFF0000, corner_color=0x00FF00)


def s1_plan(start_deg: float = 89.0, goal_deg: float = 60.0, with_world: bool = True) -> dict:
    """S1 pivoting about vertex 0 at the origin, grasp fixed: gripper_world = R(angle) @ g."""
    g = np.array([0.06, 0.01])
    angles = np.radians(np.arange(start_deg, goal_deg - 0.5, -1.0))
    steps = []
    for a0, a1 in zip(angles[:-1], angles[1:], strict=True):
        delta = rot2(a1) @ g - rot2(a0) @ g
        st = {"angle": float(a0), "grasp": g.tolist(), "gripper_delta": delta.tolist(),
              "cone": [math.radians(-100.0), math.radians(-12.0)]}
        if with_world:
            st["gripper_world"] = (rot2(a0) @ g).tolist()
        steps.append(st)
    final = {"angle": float(angles[-1]), "grasp": g.tolist()}
    if with_world:
        final["gripper_world"] = (rot2(angles[-1]) @ g).tolist()
    return {"format": "rrt-inhand-plan", "version": 1, "scenario": S1, "robust": True,
            "start": {"angle": float(angles[0]), "grasp": g.tolist(),
                      "gripper_world": (rot2(angles[0]) @ g).tolist()},
            "segments": [{"mode": S1["mode"], "steps": steps}], "final": final}


def decode(scene):
    return [umsgpack.unpackb(d) for _, _, d in scene.commands]


# ---------------------------------------------------------------------------------------------
# geometry


def _area(tris, v):
    a, b, c = v[tris[:, 0]], v[tris[:, 1]], v[tris[:, 2]]
    ab, ac = b - a, c - a
    return 0.5 * (ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])


def test_triangulation_covers_a_nonconvex_polygon_with_ccw_triangles():
    ell = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)  # area 3
    tris = triangulate_polygon(ell)
    assert tris.shape == (4, 3)
    areas = _area(tris, ell)
    assert np.all(areas > 0)
    assert areas.sum() == pytest.approx(3.0)
    with pytest.raises(ValueError, match="at least 3"):
        triangulate_polygon(ell[:2])


def test_extruded_prism_is_closed_and_has_the_right_volume():
    v = np.array(S1["object"]["vertices"])
    pts, faces = extrude_polygon(v, 0.03)
    assert pts.shape == (8, 3) and faces.shape == (12, 3)
    assert set(np.round(pts[:, 2], 6)) == {-0.015, 0.015}
    # every edge is shared by exactly two faces, in opposite directions: a closed surface
    directed = [(int(f[i]), int(f[(i + 1) % 3])) for f in faces for i in range(3)]
    assert len(set(directed)) == len(directed)
    assert all((b, a) in set(directed) for a, b in directed)
    # divergence theorem: outward faces give the positive volume area * depth
    a, b, c = pts[faces[:, 0]], pts[faces[:, 1]], pts[faces[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    assert vol == pytest.approx(0.2 * 0.082 * 0.03, rel=1e-9)


def test_wedge_spans_the_cone_and_ribbon_has_its_width():
    pts, faces = wedge_mesh(math.radians(-100), math.radians(-12), 0.05)
    ang = np.degrees(np.arctan2(pts[1:, 1], pts[1:, 0]))
    assert ang.min() == pytest.approx(-100) and ang.max() == pytest.approx(-12)
    assert np.allclose(np.hypot(pts[1:, 0], pts[1:, 1]), 0.05)
    assert np.all(faces[:, 0] == 0) and len(faces) == math.ceil(88 / 4)
    rpts, rfaces = ribbon_mesh(np.array([[0, 0], [1, 0], [1, 1]]), 0.1, z=0.2)
    assert rfaces.shape == (4, 3) and np.allclose(rpts[:, 2], 0.2)
    assert np.allclose(np.sort(np.unique(rpts[:4, 1])), [-0.05, 0.05])


def test_slab_of_a_half_plane_is_clipped_to_the_box_on_the_solid_side():
    lo, hi = np.array([-0.1, -0.05]), np.array([0.3, 0.2])
    length, angle, centre = slab_for_surface(np.zeros(2), np.array([0.0, 1.0]), lo, hi, 0.01)
    assert length == pytest.approx(0.4) and centre == pytest.approx([0.1, -0.005])
    assert abs(math.sin(angle)) < 1e-12
    # a wall at x = 0.1 with normal -x: solid to the right, spanning the box's height
    length, angle, centre = slab_for_surface(np.array([0.1, 0.0]), np.array([-1.0, 0.0]), lo, hi,
                                             0.01)
    assert length == pytest.approx(0.25) and centre == pytest.approx([0.105, 0.075])
    assert slab_for_surface(np.array([0.0, 1.0]), np.array([0.0, 1.0]), lo, hi, 0.01) is None


def test_view_projection_puts_the_centre_mid_page_and_y_up():
    view = fit_view(np.array([-0.1, 0.0]), np.array([0.1, 0.15]), Style())
    uv = view.project(np.array([view.center, [view.center[0], view.center[1] + 0.05],
                                [view.center[0] + 0.05, view.center[1]]]), 800, 600)
    assert uv[0] == pytest.approx([400, 300])
    assert uv[1, 1] < 300 and uv[1, 0] == pytest.approx(400)
    assert uv[2, 0] > 400 and uv[2, 1] == pytest.approx(300)
    # the whole box fits in the page with the margin
    corners = view.project(np.array([[-0.1, 0.0], [0.1, 0.15]]), 800, 600)
    assert np.all(corners >= 0) and np.all(corners[:, 0] <= 800) and np.all(corners[:, 1] <= 600)
    assert view.height_m > 0.15


# ---------------------------------------------------------------------------------------------
# scenario poses


def test_start_poses_put_the_starting_contacts_on_the_environment(s1, s2, s3):
    g1 = ScenarioGeometry.from_dict(s1)  # a Scenario value (to_dict)
    phi, p = g1.start_pose()
    assert phi == pytest.approx(s1.task.start_angle) and p == pytest.approx([0, 0])
    g2 = ScenarioGeometry.from_dict(s2)
    phi, p = g2.start_pose()
    w = g2.polygon_world(phi, p)
    assert w[0, 1] == pytest.approx(0.0, abs=1e-12)  # vertex 0 on the floor
    wall_p, wall_n = g2.surface("wall", "t")
    assert float(wall_n @ (w[1] - wall_p)) == pytest.approx(0.0, abs=1e-12)  # vertex 1 on wall
    g3 = ScenarioGeometry.from_dict(s3)
    phi, p = g3.start_pose()
    c = g3.contacts[0]
    q = g3.face_point(c["face"], c["along"])
    assert p + rot2(phi) @ q == pytest.approx(g3.corner(c["corner"], "t"), abs=1e-12)


def test_scenario_errors_name_the_key():
    bad = dict(S1, object=dict(S1["object"], vertices=[[0, 0], [0, 1], [1, 0]]))  # clockwise
    with pytest.raises(ScenarioError, match="object.vertices"):
        ScenarioGeometry.from_dict(bad)
    bad = dict(S1, mode={"rotation": "cw",
                         "contacts": [{"vertex": 0, "surface": "floor", "slide": 0}]})
    with pytest.raises(ScenarioError, match=r"mode.contacts\[0\].surface"):
        ScenarioGeometry.from_dict(bad)
    with pytest.raises(ScenarioError, match="grasp.position"):
        ScenarioGeometry.from_dict(dict(S1, grasp=dict(S1["grasp"], position=[0.1])))


# ---------------------------------------------------------------------------------------------
# plans


def test_plan_frames_keep_the_pivot_vertex_at_the_origin():
    frames = plan_frames(s1_plan())
    assert frames.n_steps == 29 and frames.angles.shape == (30,)
    assert np.abs(frames.object_origin_world()).max() < 1e-12  # p = gripper - R(angle) g
    # the same plan without per-step world positions: integrated from start + deltas
    again = plan_frames(s1_plan(with_world=False))
    assert np.abs(again.gripper_world - frames.gripper_world).max() < 1e-12


def test_plan_errors_name_the_key():
    plan = s1_plan()
    del plan["segments"][0]["steps"][3]["angle"]
    with pytest.raises(PlanFormatError, match=r"segments\[0\]\.steps\[3\]\.angle"):
        plan_frames(plan)
    with pytest.raises(PlanFormatError, match="format"):
        plan_frames(dict(s1_plan(), format="other"))
    plan = s1_plan(with_world=False)
    del plan["start"]
    with pytest.raises(PlanFormatError, match="start.gripper_world"):
        plan_frames(plan)


def test_plan_animation_tracks_object_gripper_cones_and_contacts():
    from rrt_inhand.formats.trajectory import time_parameterise

    plan = s1_plan()
    scene = build_scene(plan=plan)
    cmds = decode(scene)
    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1 and anims[0]["options"]["play"] is False
    clips = {a["path"]: a["clip"] for a in anims[0]["animations"]}
    obj = clips["/meshcat/rrt_inhand/object"]
    tracks = {t["name"]: t for t in obj["tracks"]}
    # the executor's clock (250 Hz, 10 mm/s, 0.1 m/s^2): key i at waypoint i's time
    wp = np.array([st["gripper_world"] for st in plan["segments"][0]["steps"]]
                  + [plan["final"]["gripper_world"]])
    times = time_parameterise(wp).waypoint_times
    keys = tracks[".position"]["keys"]
    assert len(keys) == 30 and obj["fps"] == 1
    assert [k["time"] for k in keys] == pytest.approx(list(times), abs=1e-12)
    assert scene.info["duration_s"] == pytest.approx(times[-1])
    # final object pose: vertex 0 at the origin, rotation 60 deg about z (x, y, z, w)
    assert np.allclose(keys[-1]["value"], 0.0, atol=1e-12)
    q = tracks[".quaternion"]["keys"][-1]["value"]
    assert q == pytest.approx([0, 0, math.sin(math.radians(30)), math.cos(math.radians(30))])
    grip = {t["name"]: t for t in clips["/meshcat/rrt_inhand/gripper"]["tracks"]}
    g_end = rot2(math.radians(60)) @ np.array([0.06, 0.01])
    assert grip[".position"]["keys"][-1]["value"][:2] == pytest.approx(g_end)
    # the two cones: CONE_PARTS triangles each, rotated and scaled per step on the same clock;
    # at step 5's key the robust triangles cover exactly the step's stored cone
    from viz.plan import CONE_PARTS

    objs = {c["path"] for c in cmds if c["type"] == "set_object"}
    base = "/meshcat/rrt_inhand/gripper/cone"
    parts = [clips[f"{base}/robust/part{j}"] for j in range(CONE_PARTS)]
    assert {f"{base}/nominal/part0", f"{base}/direction"} <= objs

    def key(clip, name, i):
        return next(t for t in clip["tracks"] if t["name"] == name)["keys"][i]

    assert [k["time"] for k in next(t for t in parts[0]["tracks"]
                                    if t["name"] == ".scale")["keys"]] == pytest.approx(
        list(times), abs=1e-12)
    edges = []
    for j in (0, CONE_PARTS - 1):
        q = key(parts[j], ".quaternion", 5)["value"]
        sx, sy, _ = key(parts[j], ".scale", 5)["value"]
        mid, half = 2 * math.atan2(q[2], q[3]), math.atan2(sy, sx)
        edges.append(mid - half if j == 0 else mid + half)
        assert math.hypot(sx, sy) == pytest.approx(0.35 * 0.2)  # radius: 0.35 x object size
    assert edges == pytest.approx(plan["segments"][0]["steps"][5]["cone"], abs=1e-12)
    q = key(clips[f"{base}/direction"], ".quaternion", 5)["value"]
    d = plan["segments"][0]["steps"][5]["gripper_delta"]
    assert 2 * math.atan2(q[2], q[3]) == pytest.approx(math.atan2(d[1], d[0]), abs=1e-12)
    # the sticking vertex 0 is marked, always active (a static property, no track)
    assert "/meshcat/rrt_inhand/object/contacts/v0-table" in objs


def test_a_greedy_plan_value_animates_with_the_pivot_on_the_table(s1, tmp_path):
    from rrt_inhand import GreedyPlanner, PlanningProblem

    plan = GreedyPlanner().solve(PlanningProblem(s1))  # a Plan value (to_dict)
    scene = build_scene(plan=plan)
    anim = next(c for c in decode(scene) if c["type"] == "set_animation")
    clip = next(a["clip"] for a in anim["animations"]
                if a["path"] == "/meshcat/rrt_inhand/object")
    pos = np.array([k["value"] for k in clip["tracks"][0]["keys"]])
    assert len(pos) == len(plan.steps) + 1
    assert np.abs(pos).max() < 1e-3  # vertex 0 (the object origin) stays at the anchor
    out = write_plan_html(tmp_path / "greedy.html", plan)
    assert out.stat().st_size > 800_000


def test_scene_has_environment_object_pads_and_camera_and_hides_helpers():
    cmds = decode(build_scene(S1))
    objs = {c["path"] for c in cmds if c["type"] == "set_object"}
    for p in ("environment/surfaces/table", "object/body", "gripper/pad_front",
              "gripper/pad_back"):
        assert f"/meshcat/rrt_inhand/{p}" in objs
    props = {(c["path"], c["property"]): c["value"] for c in cmds if c["type"] == "set_property"}
    assert props[("/Grid", "visible")] is False and props[("/Axes", "visible")] is False
    pos = props[("/Cameras/default/rotated/<object>", "position")]
    assert pos[1] > 0 and abs(pos[0]) < 1e-12 and abs(pos[2]) < 1e-4 * pos[1]  # on +z, down
    body = next(c for c in cmds if c["path"].endswith("object/body"))
    assert body["object"]["geometries"][0]["type"] == "BufferGeometry"


# ---------------------------------------------------------------------------------------------
# trees


def test_tree_from_json_round_trip_and_labels():
    t = synthetic_pivot_tree(50, seed=1)
    d = {"vertices": t.vertices.tolist(), "edges": t.edges.tolist(),
         "edge_paths": [p.tolist() for p in t.edge_paths], "edge_modes": list(t.edge_modes),
         "solution": list(t.solution)}
    back = tree_from_dict(d)
    assert np.array_equal(back.vertices, t.vertices) and np.array_equal(back.edges, t.edges)
    assert back.edge_modes == t.edge_modes and back.solution == t.solution
    assert len(back.solution_edges()) == len(t.solution) - 1
    d["edge_modes"] = [{"rotation": "cw", "contacts": [{"vertex": 0}]}] * 50
    labels = set(tree_from_dict(d).edge_modes)
    assert labels == {'{"contacts":[{"vertex":0}],"rotation":"cw"}'}
    assert mode_colors(["a", "b", "a", "c"], (1, 2)) == {"a": 1, "b": 2, "c": 1}


def test_tree_from_planner_states_keeps_three_columns_and_draws_without_world_paths():
    d = {"vertices": [[1.55, 0.06, 0.01, 0.0], [1.50, 0.061, 0.011, 1.0]], "edges": [[0, 1]]}
    t = tree_from_dict(d)  # planner states, no world paths, no modes
    with pytest.raises(PlanFormatError, match="edge_u: unknown key"):
        tree_from_dict(dict(d, edge_u=[0.3]))
    assert t.vertices.shape == (2, 3) and t.edge_modes == ("tree",)
    assert t.edge_paths[0].shape == (0, 2)
    paths = {c["path"] for c in decode(build_scene(S1, tree=t)) if c["type"] == "set_object"}
    assert "/meshcat/rrt_inhand/tree/state_space/gx/edges/m0" in paths
    assert not any(p.startswith("/meshcat/rrt_inhand/tree/world/edges") for p in paths)


def test_tree_errors():
    base = {"vertices": [[1.5, 0.06, 0.01], [1.4, 0.06, 0.01]], "edges": [[0, 1]],
            "edge_paths": [[[0, 0], [0, 1]]], "edge_modes": ["m"]}
    with pytest.raises(PlanFormatError, match="edges"):
        tree_from_dict(dict(base, edges=[[0, 2]]))
    with pytest.raises(PlanFormatError, match="one per edge"):
        tree_from_dict(dict(base, edge_modes=[]))
    with pytest.raises(PlanFormatError, match="no edge joins"):
        tree_from_dict(dict(base, vertices=base["vertices"] * 2, solution=[0, 2]))
    with pytest.raises(PlanFormatError, match="vertices"):
        SearchTree(np.zeros((2, 2)), np.zeros((0, 2), dtype=int), (), ())


def test_tree_segments_and_state_space_panels():
    tree = synthetic_pivot_tree(40, seed=2, points_per_edge=4)
    scene = build_scene(S1, tree=tree)
    cmds = {c["path"]: c for c in decode(scene) if c["type"] == "set_object"}
    # one single-colour object per mode (no colour attribute), all edges' segments together
    world = [cmds[p]["object"] for p in cmds if p.startswith("/meshcat/rrt_inhand/tree/world/"
                                                             "edges/m")]
    assert len(world) == len(set(tree.edge_modes))
    attrs = [w["geometries"][0]["data"]["attributes"] for w in world]
    assert all(set(a) == {"position"} for a in attrs)
    # 3 segments per edge, 2 points each, xyz float32
    assert sum(len(a["position"]["array"].data) for a in attrs) == 40 * 3 * 2 * 3 * 4
    for comp in ("gx", "gy"):
        assert f"/meshcat/rrt_inhand/tree/state_space/{comp}/edges/m0" in cmds
        assert f"/meshcat/rrt_inhand/tree/state_space/{comp}/solution" in cmds
    top, bottom = scene.info["panels"]
    assert top.x0 > scene.info["world_box"][1][0]  # beside the world drawing
    assert bottom.y1 < top.y0
    xy = top.map(tree.vertices)
    assert np.all((xy >= [top.x0, top.y0]) & (xy <= [top.x1, top.y1]))  # inside the panel
    # the angle axis spans the tree and the task's goal angle (60 deg), padded 5 % each side
    span = math.radians(89.0) - min(tree.vertices[:, 0].min(), math.radians(60.0))
    assert top.a1 == pytest.approx(math.radians(89.0) + 0.05 * span, abs=1e-9)
    labels = [label for label, _ in scene.legend]
    assert labels[:4] == ["tree: stick", "tree: slide-", "tree: slide+", "solution"][:len(
        labels) - 3] or "solution" in labels
    assert {"solution", "start", "goal angle"} <= set(labels)


# ---------------------------------------------------------------------------------------------
# static HTML


def test_static_html_is_self_contained(tmp_path):
    scene = build_scene(plan=s1_plan(), tree=synthetic_pivot_tree(100, seed=0))
    page = static_html(scene)
    assert page.startswith("<!DOCTYPE html>") and "MeshCat.Viewer" in page
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)  # nothing fetched
    blobs = re.findall(r'^"([A-Za-z0-9+/=]+)",?$', page, flags=re.M)
    assert len(blobs) == len(scene.commands)
    assert umsgpack.unpackb(__import__("base64").b64decode(blobs[0]))["type"] == "set_property"
    data = json.loads(re.search(r"^var RRT_DATA = (.*);$", page, flags=re.M).group(1))
    assert data["legend"] == [[scene.title, 0]] + [[t, c] for t, c in scene.legend]  # legend
    assert {"tree: stick", "plan"} <= set(dict(scene.legend))
    assert page.rstrip().endswith("rrt.start(RRT_DATA, null);\n</script>\n</body>\n</html>")
    out = write_static_html(scene, tmp_path / "p.html", at_time=1.0)
    assert "rrt.start(RRT_DATA, 1.0);" in out.read_text()
    with pytest.raises(ValueError, match="at_time"):
        static_html(scene, at_time=-1.0)


# ---------------------------------------------------------------------------------------------
# headless Chromium pictures


def screenshot(html: Path, tmp_path: Path) -> np.ndarray:
    from PIL import Image

    png = tmp_path / (html.stem + ".png")
    profile = tmp_path / "chromium-profile"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-gpu",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={profile}", "--window-size=800,600",
           "--virtual-time-budget=5000", f"--screenshot={png}", html.as_uri()]
    res = subprocess.run(cmd, capture_output=True, timeout=180, check=False)
    assert png.exists(), res.stderr.decode(errors="replace")[-2000:]
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape == (600, 800, 3)
    return img


def mask(img: np.ndarray, color: int, tol: int = 40) -> np.ndarray:
    rgb = np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255])
    return np.all(np.abs(img - rgb) <= tol, axis=2)


def bbox(m: np.ndarray) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(m)
    return xs.min(), ys.min(), xs.max(), ys.max()


def inside(m: np.ndarray, box: np.ndarray, pad: float = 4.0) -> np.ndarray:
    ys, xs = np.nonzero(m)
    return ((xs >= box[0] - pad) & (xs <= box[2] + pad) & (ys >= box[1] - pad)
            & (ys <= box[3] + pad))


def page_view(scene) -> tuple[SceneView, int, int]:
    """The view the page shows in an 800 x 600 window: the pane left of the side column (and
    above the playback bar of an animated plan), the camera refitted to its shape."""
    from viz.html import BAR_PX, SIDE_PX

    w = 800 - SIDE_PX
    h = 600 - (BAR_PX if len(scene.info.get("times", ())) > 1 else 0)
    return scene.view.for_aspect(w / h), w, h


def projected_box(view: SceneView, pts2: np.ndarray, zs: tuple[float, ...],
                  size: tuple[int, int] = (800, 600)) -> np.ndarray:
    uv = np.vstack([view.project(np.column_stack([pts2, np.full(len(pts2), z)]), *size)
                    for z in zs])
    return np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])


@pytest.mark.chromium
@needs_chromium
def test_screenshot_shows_tree_object_and_environment_where_they_are(tmp_path):
    tree = synthetic_pivot_tree(300, seed=3, grasp_sigma=0.008, modes=("m",))
    scene = build_scene(S1, tree=tree, style=PURE)
    img = screenshot(write_static_html(scene, tmp_path / "tree.html", legend=False), tmp_path)
    view, w, h = page_view(scene)
    img = img[:h, :w]  # the drawing's pane
    d = PURE.object_depth

    # tree edges are drawn faint: half way to white
    tree_px, obj_px, env_px = mask(img, faint(0xFF00FF)), mask(img, 0x0000FF), mask(img, 0x00FF00)
    sol_px = mask(img, 0xFF0000)
    # the object: most of its projected area, and nothing outside its projected box
    geom = ScenarioGeometry.from_dict(S1)
    poly = geom.polygon_world(*geom.start_pose())
    obox = projected_box(view, poly, (d / 2, -d / 2), (w, h))
    area = (obox[2] - obox[0]) * (obox[3] - obox[1])
    assert obj_px.sum() > 0.6 * area
    assert inside(obj_px, obox).all()
    assert np.allclose(bbox(obj_px), obox, atol=4)
    # the environment: the table slab below the object, over the world box's width
    lo, hi = (np.array(b) for b in scene.info["world_box"])
    assert env_px.sum() > 0.5 * (obox[2] - obox[0]) * 5
    ebox = bbox(env_px)
    assert ebox[1] >= obox[3] - 6  # below the object's bottom (the table top is y = 0)
    assert ebox[0] == pytest.approx(view.project(lo[None], w, h)[0, 0], abs=4)
    # the tree: in the world near the grasp and in the two state-space panels, nowhere else
    wbox = projected_box(view, tree.world_points(), (PURE.z_tree,), (w, h))
    panel_boxes = [projected_box(view, np.array([[p.x0, p.y0], [p.x1, p.y1]]), (PURE.z_tree,),
                                 (w, h)) for p in scene.info["panels"]]
    in_world = inside(tree_px, wbox)
    in_panels = [inside(tree_px, b) for b in panel_boxes]
    assert tree_px.sum() > 1500
    assert (in_world | in_panels[0] | in_panels[1]).all()
    assert in_world.sum() > 100 and all(p.sum() > 500 for p in in_panels)
    assert wbox[2] < panel_boxes[0][0]  # the world tree is left of the panels
    # the solution ribbon: present in the world and in both panels
    sol_in = [inside(sol_px, b).sum() for b in (wbox, *panel_boxes)]
    assert all(n > 20 for n in sol_in), sol_in


@pytest.mark.chromium
@needs_chromium
def test_screenshot_of_the_plan_at_its_end_shows_the_final_pose(tmp_path):
    plan = s1_plan()
    scene = build_scene(plan=plan, style=PURE)
    html = write_plan_html(tmp_path / "plan.html", plan, style=PURE, legend=False, at_time=100.0)
    view, w, h = page_view(scene)
    img = screenshot(html, tmp_path)[:h, :w]
    geom = ScenarioGeometry.from_dict(S1)
    d = PURE.object_depth
    end = projected_box(view, geom.polygon_world(math.radians(60), np.zeros(2)),
                        (d / 2, -d / 2), (w, h))
    start = projected_box(view, geom.polygon_world(math.radians(89), np.zeros(2)),
                          (d / 2, -d / 2), (w, h))
    obj = mask(img, 0x0000FF)
    # at 60 deg the lowest vertex is a 90 deg tip whose last pixels are the dark outline
    assert np.allclose(bbox(obj), end, atol=7)
    assert not np.allclose(bbox(obj), start, atol=20)
    # the last step's robust wedge (translucent, over the translucent nominal wedge, over white)
    # lies around the final gripper
    a, an = PURE.cone_opacity, PURE.nominal_cone_opacity
    under = an * np.array([0x8C, 0x8C, 0x8C]) + (1 - an) * 255
    blend = np.round(a * np.array([0x2C, 0xA0, 0x2C]) + (1 - a) * under).astype(int)
    cone = mask(img, int(blend[0]) << 16 | int(blend[1]) << 8 | int(blend[2]), tol=12)
    gripper = view.project(np.array([[*rot2(math.radians(60)) @ [0.06, 0.01],
                                      PURE.z_front]]), w, h)[0]
    radius_px = 0.35 * 0.2 / view.height_m * h  # Style.cone_radius None: 0.35 x size
    ys, xs = np.nonzero(cone)
    # a part of the wedge's area over white (the object covers the rest)
    assert len(xs) > 0.04 * 0.5 * radius_px ** 2 * math.radians(88), (len(xs), radius_px)
    assert np.hypot(xs - gripper[0], ys - gripper[1]).max() < radius_px + 4


# ---------------------------------------------------------------------------------------------
# live viewer


def _port_open(url: str) -> bool:
    host, port = re.match(r"https?://([^:/]+):(\d+)", url).groups()
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex((host, int(port))) == 0


def _children(pid: int) -> list[int]:
    """Child process ids of ``pid`` according to ps (without the ps process itself)."""
    out = subprocess.run(["ps", "-o", "pid=,comm=", "--ppid", str(pid)], capture_output=True,
                         text=True, check=False).stdout
    rows = [line.split(None, 1) for line in out.splitlines() if line.strip()]
    return [int(p) for p, comm in rows if comm.strip() != "ps"]


def test_viewer_starts_serves_and_stops_without_leftovers():
    before = set(_children(os.getpid()))
    scene = build_scene(plan=s1_plan(), tree=synthetic_pivot_tree(30, seed=0))
    with MeshcatViewer() as v:
        assert v.web_url.startswith("http://127.0.0.1:") and v.zmq_url.startswith("tcp://127.0.0.1:")
        pid = v.pid
        assert pid in _children(os.getpid())
        v.show(scene)
        # the project's page, its script from the same server
        assert v.web_url == v.meshcat_url.replace("/static/", "/rrt-inhand/")
        page = urllib.request.urlopen(v.web_url, timeout=10).read().decode()
        assert page == live_page_html()
        assert '<script src="/static/main.min.js">' in page and "viewer.connect()" in page
        js = urllib.request.urlopen(v.meshcat_url + "main.min.js", timeout=10).read()
        assert js.decode() == _viewer_js()
        # the server keeps the scene for browsers that connect later: per node the object,
        # the properties set after it, the last transform; the animation at the root; then
        # the page's data command
        blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)',
                           v.scene_html())
        held = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
        kinds = [(t, p) for t, p, _ in scene.commands]
        expected = (sum(t in ("set_object", "set_property") for t, _ in kinds)
                    + len({p for t, p in kinds if t == "set_transform"})
                    + sum(t == "set_animation" for t, _ in kinds))
        assert len(held) == expected + 1
        assert held[-1] == {"type": "set_property", "path": PAGE_NODE, "property": "data",
                            "value": page_data(scene)}
        url = v.web_url
    assert not v.running and v.pid is None
    assert not os.path.exists(f"/proc/{pid}")
    assert set(_children(os.getpid())) == before
    assert not _port_open(url)
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(url, timeout=2)
    v.stop()  # idempotent


def test_serve_stops_on_ctrl_c():
    lines: list[str] = []
    viewer = MeshcatViewer()
    serving = threading.Event()

    def out(line: str) -> None:
        lines.append(line)
        serving.set()

    def ctrl_c() -> None:  # Ctrl-C in the main thread once the URL is printed
        if serving.wait(60):
            _thread.interrupt_main()

    threading.Thread(target=ctrl_c, daemon=True).start()
    serve(build_scene(S1), out=out, poll_seconds=0.05, viewer=viewer)
    assert lines[0].startswith("meshcat viewer: http://127.0.0.1:") and "Ctrl-C" in lines[0]
    assert lines[-1] == "stopping the meshcat viewer"
    assert not viewer.running


@pytest.mark.chromium
@needs_chromium
def test_live_viewer_page_renders_the_scene(tmp_path):
    from PIL import Image

    scene = build_scene(S1, style=PURE)
    with MeshcatViewer() as v:
        v.show(scene)
        png = tmp_path / "live.png"
        subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--enable-unsafe-swiftshader",
                        "--disable-gpu", "--no-first-run", "--disable-background-networking",
                        "--disable-component-update", "--disable-sync",
                        f"--user-data-dir={tmp_path / 'profile'}", "--window-size=800,600",
                        "--virtual-time-budget=5000", f"--screenshot={png}", v.web_url],
                       capture_output=True, timeout=180, check=False)
    # the project's page: the drawing in the pane left of the side column, camera fitted to it
    view, w, h = page_view(scene)
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)[:h, :w]
    geom = ScenarioGeometry.from_dict(S1)
    obox = projected_box(view, geom.polygon_world(*geom.start_pose()),
                         (PURE.object_depth / 2, -PURE.object_depth / 2), (w, h))
    assert np.allclose(bbox(mask(img, 0x0000FF)), obox, atol=4)
    assert mask(img, 0x00FF00).sum() > 500

