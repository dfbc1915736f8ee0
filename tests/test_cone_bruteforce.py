"""Exact motion cones (MECHANICS.md section 5, paper Sec. III-C) against an independent brute force.

The reference (tests/mechanics_reference.py) shares nothing with contact_modes but the written
contract: it samples the WS-LS arc densely by psi in [0, pi/2] (MECHANICS 3), solving the
quadratic for s, computes d(W) and the admissibility W_m e_omega > 0 (MECHANICS 5), and refines
the W_m = 0 roots (brentq) and every local extreme of the angle (bounded minimize_scalar).
Edges are compared on the circle (wrap at +-pi) within 0.01 deg.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
import pytest
from mechanics_reference import KINDS, cone_bruteforce, random_case, wrap

from contact_modes import ContactMode, VertexContact, motion_cone, motion_cone_result
from rrt_inhand.formats.scenario import load_scenario_dict, scenario_from_dict

TOL = math.radians(0.01)   # edge agreement (rad)
TINY = math.radians(0.01)  # emptiness may disagree only for admissible sets narrower than this
N_PER_KIND = 150           # 6 kinds -> 900 random scenarios


def edge_error(cone, ref: tuple[float, float]) -> float:
    """Largest edge difference (rad) between a kernel cone and a reference arc, on the circle."""
    return max(abs(float(wrap(cone.lo - ref[0]))), abs(float(wrap(cone.hi - ref[1]))),
               abs(cone.width - (ref[1] - ref[0])))


@dataclass
class Outcome:
    kind: str
    compared: bool
    error: float
    both_empty: bool
    disagree_allowed: bool
    disagree: bool
    split: bool
    straddles_pi: bool
    lo_in_range: bool
    edge_kinds: tuple[str, str]
    detail: str


def _run_kind(kind: str, seed: int) -> list[Outcome]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(N_PER_KIND):
        d, phi = random_case(rng, kind)
        scn = scenario_from_dict(d)
        ref = cone_bruteforce(d, phi)
        res = motion_cone_result(scn, phi)
        cone = res.cone
        kept = ref.kept()
        detail = (f"kind={kind} phi={math.degrees(phi):.6f} deg ref={ref.reason} "
                  f"pieces={[tuple(np.degrees(p)) for p in ref.pieces]} kernel="
                  f"{cone.degrees() if cone else None} ({res.reason}) scenario={d}")
        if cone is None and kept is None:
            out.append(Outcome(kind, False, 0.0, True, False, False, ref.split, False, True,
                               ("", ""), detail))
        elif cone is None or kept is None:
            width = ref.width if cone is None else cone.width
            allowed = width < TINY or ref.split
            out.append(Outcome(kind, False, 0.0, False, allowed, not allowed, ref.split, False,
                               True, ("", ""), detail))
        else:
            out.append(Outcome(kind, True, edge_error(cone, kept), False, False, False, ref.split,
                               cone.hi > math.pi, -math.pi < cone.lo <= math.pi, ref.kept_kinds(),
                               detail))
    return out


@pytest.fixture(scope="module")
def outcomes() -> dict[str, list[Outcome]]:
    return {k: _run_kind(k, seed=1000 + i) for i, k in enumerate(KINDS)}


@pytest.mark.parametrize("kind", KINDS)
def test_random_cones_match_bruteforce(outcomes, kind):
    res = outcomes[kind]
    cmp = [o for o in res if o.compared]
    bad = [o for o in cmp if o.error > TOL]
    assert not bad, f"{len(bad)} edge mismatches, worst {math.degrees(max(o.error for o in bad)):.4g} deg: " \
                    f"{max(bad, key=lambda o: o.error).detail}"
    # emptiness agrees, except where the admissible set is tiny or split (MECHANICS 5)
    # representation (MECHANICS 5): lo in (-pi, pi], hi >= lo
    assert all(o.lo_in_range for o in res)
    dis = [o for o in res if o.disagree]
    assert not dis, f"{len(dis)} emptiness disagreements, e.g. {dis[0].detail}"
    # the sample really exercises both outcomes
    assert len(cmp) >= 40, Counter(o.compared for o in res)
    assert sum(o.both_empty for o in res) >= 20


def test_random_sample_covers_every_edge_kind_and_the_wrap(outcomes):
    # MECHANICS 5: edges come from (a) arc ends, (b) W_m = 0 roots, (c) interior extremes; the
    # single-sliding-contact cone has the d(W*) and slide*t edges. All must be compared.
    cmp = [o for res in outcomes.values() for o in res if o.compared]
    assert len(cmp) >= 200
    kinds = Counter(k for o in cmp for k in o.edge_kinds)
    for k in ("end", "root", "dW*", "slide"):
        assert kinds[k] >= 20, kinds  # interior extremes are rare: see LITERAL_CASES
    # cones crossing the +-pi cut: compared on the circle
    assert sum(o.straddles_pi for o in cmp) >= 5
    assert sum(o.disagree_allowed for res in outcomes.values() for o in res) <= 5


# -- the built-in scenarios over their task ranges ------------------------------------------

SWEEPS = [
    ("s1-single-pivot", np.arange(55.0, 90.01, 0.5)),
    ("s1-low-friction", np.arange(55.0, 90.01, 0.5)),
    ("s1-heavy", np.arange(55.0, 90.01, 0.5)),
    ("s2-two-point", np.arange(0.0, 89.01, 0.5)),
    ("s3-edge-pivot", np.arange(-89.0, 0.01, 0.5)),
    ("m1-pivot-then-lean", np.arange(60.0, 89.01, 0.5)),
]


@pytest.mark.parametrize(("name", "angles"), SWEEPS, ids=[s[0] for s in SWEEPS])
def test_builtin_scenarios_match_bruteforce(name, angles):
    d = load_scenario_dict(name)
    scn = scenario_from_dict(d)
    n_cmp = 0
    for a in angles:
        phi = math.radians(a)
        ref = cone_bruteforce(d, phi)
        cone = motion_cone(scn, phi)
        assert (cone is None) == ref.empty, (a, ref.reason, cone)
        if cone is not None:
            n_cmp += 1
            assert edge_error(cone, ref.kept()) < TOL, (a, cone.degrees(), np.degrees(ref.kept()))
    assert n_cmp > 0


def test_m1_second_mode_matches_bruteforce():
    # MECHANICS 9, M1: vertex 0 slides left on the table, vertex 1 down the wall, cw, 60 -> 40
    d = load_scenario_dict("m1-pivot-then-lean")
    scn = scenario_from_dict(d)
    mode_d = d["task"]["goal_contacts"]
    mode = ContactMode.from_dict(mode_d)
    n_cmp = 0
    for a in np.arange(40.0, 60.01, 0.5):
        phi = math.radians(a)
        ref = cone_bruteforce(d, phi, mode=mode_d)
        cone = motion_cone(scn, phi, mode=mode)
        assert (cone is None) == ref.empty, a
        if cone is not None:
            n_cmp += 1
            assert edge_error(cone, ref.kept()) < TOL, a
    assert n_cmp >= 30


# -- single sliding contact: 2-D EMS (MECHANICS 4-5) ------------------------------------------

@pytest.mark.parametrize("slide", [-1, 1])
def test_single_sliding_contact_cone_spanned_by_dW_and_slide_t(slide):
    # S1 with vertex 0 sliding on the table: the cone is spanned by d(W*) and slide * t, where
    # t = (n_y, -n_x) = (1, 0) for the table, so one edge is exactly 0 or 180 deg.
    d = load_scenario_dict("s1-single-pivot")
    mode_d = {"rotation": "cw", "contacts": [{"vertex": 0, "surface": "table", "slide": slide}]}
    scn = scenario_from_dict(d)
    mode = ContactMode("cw", (VertexContact(0, "table", slide),))
    slide_dir = 0.0 if slide > 0 else math.pi
    n_cmp = 0
    for a in np.arange(30.0, 90.01, 1.0):
        phi = math.radians(a)
        ref = cone_bruteforce(d, phi, mode=mode_d)
        cone = motion_cone(scn, phi, mode=mode)
        assert (cone is None) == ref.empty, a
        if cone is None:
            continue
        n_cmp += 1
        assert edge_error(cone, ref.kept()) < TOL
        assert min(abs(float(wrap(cone.lo - slide_dir))), abs(float(wrap(cone.hi - slide_dir)))) < 1e-9
        assert cone.width < math.pi
    assert n_cmp >= 30


# -- literal cases found by random search: interior extremes and a split cone (MECHANICS 5) ---

def make_case(vertices, mass, com, grasp, mu_g, force, radius, fingers, surfaces, corners,
              rotation, contacts, phi_deg) -> tuple[dict, float]:
    """A scenario dict; ``surfaces`` as (name, normal angle in deg, mu), ``corners`` (name, mu)."""
    d = {
        "name": "literal",
        "object": {"vertices": vertices, "mass": mass, "com": com},
        "grasp": {"position": grasp, "friction": mu_g, "force": force, "patch_radius": radius,
                  "fingers": fingers},
        "surfaces": [{"name": n, "point": [0.0, 0.0],
                      "normal": [math.cos(math.radians(a)), math.sin(math.radians(a))], "friction": mu}
                     for n, a, mu in surfaces],
        "corners": [{"name": n, "point": [0.0, 0.0], "friction": mu} for n, mu in corners],
        "mode": {"rotation": rotation, "contacts": contacts},
        "task": {"start_angle_deg": phi_deg, "goal_angle_deg": phi_deg + 10.0},
    }
    return d, math.radians(phi_deg)


def _v(i, s, sl):
    return {"vertex": i, "surface": s, "slide": sl}


def _c(face, along, sl):
    return {"corner": "c0", "face": face, "along": along, "slide": sl}


RECT = lambda w, h: [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]  # noqa: E731

# (case, expected edge kinds of the kept arc, expected cone in deg) -- rare in random sampling
# (about 1 in 300 two-sliding cases has an interior extreme, 1 in 6000 a split)
LITERAL_CASES = {
    "interior-hi": (make_case(
        RECT(0.21123, 0.088303), 0.1833, [0.16265, 0.047257], [0.10238, 0.071793], 0.74236, 22.146,
        0.019029, 2, [("floor", 12.2208, 0.24012), ("wall", -25.0164, 0.87849)], [], "ccw",
        [_v(3, "floor", -1), _v(2, "wall", 1)], 170.5), ("root", "interior"), (-174.982, -173.606)),
    "interior-lo-corner": (make_case(
        [[0.0, 0.0], [-0.051838, -0.035605], [0.11493, -0.18117]], 0.15852, [0.057473, -0.12534],
        [0.040231, -0.095652], 0.6927, 7.7691, 0.0081557, 2, [("floor", 101.4265, 0.54237)],
        [("c0", 0.097337)], "ccw", [_v(1, "floor", 1), _c(1, 0.14234, -1)], 147.52),
        ("interior", "root"), (-21.795, -14.635)),
    "end-interior": (make_case(
        RECT(0.086887, 0.11487), 0.06396, [0.051899, 0.029423], [0.034645, 0.067223], 0.26184,
        14.165, 0.010049, 2, [("floor", -169.1027, 0.75489)], [("c0", 0.0088837)], "cw",
        [_v(3, "floor", -1), _c(1, 0.036645, -1)], -116.31), ("end", "interior"), (-78.909, -78.578)),
    "interior-end": (make_case(
        RECT(0.086351, 0.042171), 0.31118, [0.035781, 0.020474], [0.02857, 0.021217], 0.2637,
        26.293, 0.011942, 2, [("floor", 145.9333, 0.81363)], [("c0", 0.50065)], "cw",
        [_v(1, "floor", 1), _c(2, 0.053749, 1)], -150.96), ("interior", "end"), (24.563, 24.701)),
    "heptagon": (make_case(
        [[0.0, 0.0], [0.10717, -0.014019], [0.18463, 0.043612], [0.19116, 0.19687],
         [0.13805, 0.22244], [0.00068037, 0.15615], [-0.02303, 0.032896]], 0.30338,
        [0.071644, 0.096085], [0.084908, 0.069997], 0.39612, 35.927, 0.0122, 1,
        [("floor", 140.2015, 0.90302)], [("c0", 0.55407)], "ccw",
        [_v(3, "floor", 1), _c(5, 0.11196, -1)], -63.74), ("interior", "root"), (28.845, 39.018)),
    # psi in [0, 11.5] and [66.8, 90] deg admissible, directions [-90.9, -77.6] and
    # [142.3, 161.5] deg: the wider is kept
    "split": (make_case(
        [[0.0, 0.0], [-0.061979, -0.0046653], [-0.018838, -0.068142]], 0.16161,
        [-0.027636, -0.025755], [-0.039294, -0.0091055], 0.73412, 6.182, 0.019568, 2,
        [("floor", 98.6497, 0.04075)], [("c0", 0.55291)], "cw",
        [_v(0, "floor", 1), _c(0, 0.038651, -1)], 85.343), ("end", "root"), (142.309, 161.465)),
}


@pytest.mark.parametrize("name", list(LITERAL_CASES))
def test_literal_cases(name):
    (d, phi), kinds, (lo_deg, hi_deg) = LITERAL_CASES[name]
    ref = cone_bruteforce(d, phi)
    assert ref.kept_kinds() == kinds
    res = motion_cone_result(scenario_from_dict(d), phi)
    assert res.cone is not None
    assert edge_error(res.cone, ref.kept()) < TOL
    assert res.cone.degrees() == pytest.approx((lo_deg, hi_deg), abs=0.002)
    assert res.cone.split == ref.split == (name == "split")


def test_split_cone_keeps_the_wider_piece():
    (d, phi), _, _ = LITERAL_CASES["split"]
    ref = cone_bruteforce(d, phi)
    assert ref.split and ref.kinds == [("root", "end"), ("end", "root")]
    res = motion_cone_result(scenario_from_dict(d), phi)
    assert "split" in res.reason
    # one interval never holds directions outside the cone: the other piece stays out of it
    other = min(ref.pieces, key=lambda p: p[1] - p[0])
    assert not any(res.cone.contains(float(x)) for x in np.linspace(other[0], other[1], 50))
    # and the gap between the pieces' arcs is outside both
    gap = np.linspace(ref.pieces[0][1], ref.pieces[1][0], 52)[1:-1]
    assert not any(ref.contains(float(x)) or res.cone.contains(float(x)) for x in gap)
