"""The sound cone's C port (contact_modes/_native/sound.c) against the numba kernel it ports
(contact_modes.sound.sound_batch compiled by numba): the raw result of every query - lo, hi, the
kernel status, the result code - and the search statistics (boxes, interval evaluations, pruned
boxes, budget hits) are the same bits. The numba kernel is the reference: an independent
compilation of the Python source, itself the same bits as plain Python (test_cold_start.py).

tests/test_native.py compares the public cones over the whole circle of angles; here the states
are those the planners query (the task's angle range, the grasp within +-2 cm), where the branch
and bound does most of its work, and the boxes make every base parameter uncertain (grasp, CoM,
mass, grasp friction and force, polygon vertices, surface and corner frictions), in every
candidate mode (one sticking, one sliding, two sliding contacts; vertex and corner contacts),
with the default budget and with a small one (the give-up paths).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from contact_modes import native

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(not native.available(sound=True),
                                reason="the C kernels are not built in this install")

# evaluated in a fresh process per backend (the backend is chosen once per process)
SCRIPT = r"""
import json, math, sys
import numpy as np
from contact_modes import _jit
from contact_modes.cones import SoundOracle
from contact_modes.enumerate import candidate_modes
from rrt_inhand.formats.scenario import load_scenario_dict, scenario_from_dict

n_states, budgets = json.loads(sys.argv[1])


def scenarios():
    for name in ("s1-single-pivot", "s1-heavy", "s2-two-point", "s3-edge-pivot-uncertain",
                 "m1-pivot-then-lean"):
        yield load_scenario_dict(name)
    d = load_scenario_dict("s3-edge-pivot-uncertain")  # corner contact, 9 dimensions
    d["uncertainty"].update({"object.vertices.1": [0.001, 0.0005], "object.mass": 0.01,
                             "grasp.friction": 0.02, "grasp.force": 1.0})
    yield d
    d = load_scenario_dict("s2-two-point")  # two surfaces, 10 dimensions
    d["uncertainty"].update({"surfaces.floor.friction": 0.02, "surfaces.wall.friction": 0.02,
                             "object.mass": 0.01, "grasp.force": 1.0})
    d["uncertainty"]["object.vertices.1"] = [0.002, 0.001]
    yield d
    d = load_scenario_dict("s1-single-pivot")  # one dimension
    d["uncertainty"] = {"object.mass": 0.01}
    yield d


rng = np.random.default_rng(11)
out = {"backend": _jit.backend(), "rows": []}
for d in scenarios():
    scn = scenario_from_dict(d)
    modes = candidate_modes(scn, list(scn.mode.contacts))
    if scn.task.goal_contacts is not None:
        modes += candidate_modes(scn, list(scn.task.goal_contacts.contacts))
    a0, a1 = sorted([scn.task.start_angle, scn.task.goal_angle])
    for mode in modes:
        for budget in budgets:
            try:
                so = SoundOracle(scn, mode, budget=budget)
            except Exception as exc:  # a mode kind the mechanics reject: the same for both
                out["rows"].append([d["name"], mode.label(), type(exc).__name__])
                continue
            for i in range(n_states):
                phi = float(rng.uniform(a0 - 0.2, a1 + 0.2))
                g = (scn.grasp.position[0] + float(rng.uniform(-0.02, 0.02)),
                     scn.grasp.position[1] + float(rng.uniform(-0.02, 0.02)))
                so.stats[:] = 0
                lo, hi, st, code = so._run(phi, g)
                out["rows"].append([d["name"], mode.label(), budget, phi, float(lo).hex(),
                                    float(hi).hex(), int(st), int(code), so.stats.tolist()])
json.dump(out, sys.stdout)
"""


def _run(backend: str, n_states: int, budgets: list[int]) -> dict:
    r = subprocess.run([sys.executable, "-c", SCRIPT, json.dumps([n_states, budgets])],
                       cwd=ROOT, env={**os.environ, "CONTACT_MODES_JIT": backend},
                       capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def test_native_sound_batch_is_the_numba_sound_batch_bit_for_bit():
    a = _run("native", 14, [6000, 40])
    b = _run("numba", 14, [6000, 40])
    assert (a["backend"], b["backend"]) == ("native", "numba")
    rows = [r for r in a["rows"] if len(r) > 3]
    assert len(a["rows"]) == len(b["rows"]) and len(rows) >= 1500
    # the paths compared: certified cones, empty vertex / interior cones, budget give-ups
    codes = {(r[7], r[6] == 0) for r in rows}
    assert {(0, True), (0, False), (1, False), (2, True)} <= codes
    assert sum(r[7] == 0 and r[6] == 0 for r in rows) > 300
    assert sum(r[8][0] for r in rows) > 50_000  # boxes searched
    assert sum(r[8][3] for r in rows) > 30  # budget hits
    diff = [(x[:4], x[4:], y[4:]) for x, y in zip(a["rows"], b["rows"], strict=True) if x != y]
    assert diff == []
