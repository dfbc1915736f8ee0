"""The vertex rule (paper eq. 13) and the conservative box cone (MECHANICS.md section 7)."""

from __future__ import annotations

import math

import numpy as np

from contact_modes import Cone, check_robust_cone, robust_motion_cone, vertex_oracle
from contact_modes.cones import ConeOracle, uncertainty_dims


def test_vertex_rule_fails_near_61deg_and_box_cone_holds(s1):
    # MECHANICS 7: on S1 near 61-63 deg interior points of the box have cones that stick out of
    # the vertex cone by up to about 1 deg; the conservative cone must hold for all of them.
    a = math.radians(61)
    vertex = check_robust_cone(s1, a, n_samples=500, rng=np.random.default_rng(7),
                               method="vertex")
    assert vertex.n_violations >= 1
    assert 0.3 < math.degrees(vertex.max_violation) < 1.5
    box = check_robust_cone(s1, a, n_samples=500, rng=np.random.default_rng(7), method="box")
    assert box.n_violations == 0
    # the box cone is a subset of the vertex cone
    assert vertex.cone.contains(box.cone.lo) and vertex.cone.contains(box.cone.hi)
    assert box.cone.width < vertex.cone.width


def test_box_cone_independent_interior_check(s1):
    # independent of check_robust_cone: evaluate 500 fresh interior points directly
    a = math.radians(61)
    box = robust_motion_cone(s1, a, method="box")
    z = np.random.default_rng(11).uniform(-1, 1, size=(500, len(uncertainty_dims(s1))))
    lo, hi, st = ConeOracle(s1, s1.mode, z).cones(a, s1.grasp.position)
    assert not np.isnan(lo).any()
    for lo_i, hi_i in zip(lo, hi, strict=True):
        c = Cone(lo_i, hi_i)
        assert c.contains(box.lo, tol=1e-9) and c.contains(box.hi, tol=1e-9)


def test_robust_cone_equals_intersection_of_vertex_cones(s2):
    a = math.radians(60)
    lo, hi, _ = vertex_oracle(s2).cones(a, s2.grasp.position)
    rc = robust_motion_cone(s2, a, method="vertex")
    # by hand: all cones overlap here, so the intersection is [max lo, min hi] on one branch
    lo_u = rc.mid + np.array([math.remainder(x - rc.mid, 2 * math.pi) for x in lo])
    hi_u = lo_u + (hi - lo)
    assert rc.lo == np.float64(lo_u.max()) or math.isclose(rc.lo, lo_u.max(), abs_tol=1e-12)
    assert math.isclose(rc.hi, hi_u.min(), abs_tol=1e-12)


def test_no_uncertainty_robust_equals_nominal(s3):
    from contact_modes import motion_cone

    a = math.radians(-30)
    assert robust_motion_cone(s3, a) == motion_cone(s3, a)
    assert robust_motion_cone(s3, a, method="box") == motion_cone(s3, a)
    assert robust_motion_cone(s3, a, method="vertex") == motion_cone(s3, a)
