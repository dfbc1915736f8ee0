"""The C kernels (contact_modes.native, the default backend) against the numba kernels: the same
bits for every cone, per box point and robust, nominal / vertex rule / sound, over random states
of every built-in scenario and mode (six mode kinds among them). The numba kernels are in turn
the same bits as the pure-Python source (tests/test_cold_start.py)."""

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
from contact_modes.cones import nominal_oracle, sound_oracle, vertex_oracle
from contact_modes.enumerate import candidate_modes
from rrt_inhand import load_scenario

names, n_states, n_sound = json.loads(sys.argv[1])
rng = np.random.default_rng(7)
out = {"backend": _jit.backend(), "rows": []}
for name in names:
    scn = load_scenario(name)
    modes = candidate_modes(scn, list(scn.mode.contacts))
    if scn.task.goal_contacts is not None:
        modes += candidate_modes(scn, list(scn.task.goal_contacts.contacts))
    for mode in modes:
        try:
            orcs = [nominal_oracle(scn, mode), vertex_oracle(scn, mode)]
        except Exception as exc:  # a mode kind the mechanics reject: the same for both
            out["rows"].append([name, mode.label(), type(exc).__name__])
            continue
        snd = sound_oracle(scn, mode)
        for i in range(n_states):
            phi = float(rng.uniform(-math.pi, math.pi))
            g = (scn.grasp.position[0] + float(rng.uniform(-0.01, 0.01)),
                 scn.grasp.position[1] + float(rng.uniform(-0.01, 0.01)))
            row = [name, mode.label(), phi]
            for o in orcs:
                lo, hi, st = o.cones(phi, g)
                r = o.intersection(phi, g)
                row += [[x.hex() for x in lo], [x.hex() for x in hi], st.tolist(), r.reason,
                        None if r.cone is None else [r.cone.lo.hex(), r.cone.hi.hex()]]
            if i < n_sound:
                r = snd.intersection(phi, g)
                row += [r.reason, None if r.cone is None else [r.cone.lo.hex(), r.cone.hi.hex()]]
            out["rows"].append(row)
json.dump(out, sys.stdout)
"""

NAMES = ["s1-single-pivot", "s1-heavy", "s1-low-friction", "s2-two-point", "s2-goal-grasp",
         "s3-edge-pivot", "s3-edge-pivot-uncertain", "m1-pivot-then-lean",
         "m2-edge-pivot-onto-table"]


def _run(backend: str, n_states: int, n_sound: int) -> dict:
    r = subprocess.run([sys.executable, "-c", SCRIPT, json.dumps([NAMES, n_states, n_sound])],
                       cwd=ROOT, env={**os.environ, "CONTACT_MODES_JIT": backend},
                       capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def test_native_cones_are_the_numba_cones_bit_for_bit():
    a = _run("native", 30, 10)
    b = _run("numba", 30, 10)
    assert (a["backend"], b["backend"]) == ("native", "numba")
    assert len(a["rows"]) == len(b["rows"]) >= 30 * 6 * len(NAMES)
    # every mode kind: one sticking, one sliding, two sliding contacts; vertex and corner
    kinds = {("," in r[1], ":stick" in r[1], "@f" in r[1]) for r in a["rows"]}
    assert len(kinds) >= 5
    sound_rows = [r for r in a["rows"] if len(r) > 13]
    assert len(sound_rows) >= 10 * 6 * len(NAMES)
    # some sound cones are non-empty and some box-point cones are empty: both paths are compared
    assert sum(r[-1] is not None for r in sound_rows) > 50
    assert any(r[-1] is None for r in sound_rows)
    diff = [(x[:3], y[:3]) for x, y in zip(a["rows"], b["rows"], strict=True) if x != y]
    assert diff == []
