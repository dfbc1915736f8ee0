"""The model at one point of the uncertainty box (MECHANICS section 7).

A box point is ``z`` in ``[-1, 1]^D`` (one coordinate per non-zero half-width, in the order of
:func:`contact_modes.cones.uncertainty_dims`); ``z = 0`` is the nominal model.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .cones import param_batch, uncertainty_dims
from .geometry import Corner, GraspModel, ObjectModel, Surface
from .scenario import Scenario


def box_dims(scn: Scenario) -> int:
    """Number of dimensions of the scenario's uncertainty box."""
    return len(uncertainty_dims(scn))


def scenario_at(scn: Scenario, z) -> tuple[Scenario, tuple[float, float]]:
    """The certain scenario at box point ``z`` and the grasp offset there (m, object frame:
    the true grasp is the estimated one plus this offset)."""
    p = param_batch(scn, np.asarray(z, dtype=float).reshape(1, -1))
    obj = ObjectModel(tuple(map(tuple, p.verts[0].tolist())), float(p.mass[0]),
                      (float(p.com[0][0]), float(p.com[0][1])))
    g = scn.grasp
    # the mechanics see the grip only through F = fingers mu_g N_g (tau): an uncertain
    # friction or force is carried as the equivalent force at the nominal mu_g
    force = float(np.sqrt(p.tau[0][0])) / (g.fingers * g.friction)
    grasp = GraspModel(g.position, g.friction, force, g.patch_radius, g.fingers, g.kappa)
    surfaces = tuple(Surface(s.name, s.point, s.normal, float(p.surf_mu[0][i]))
                     for i, s in enumerate(scn.surfaces))
    corners = tuple(Corner(c.name, c.point, float(p.corner_mu[0][i]))
                    for i, c in enumerate(scn.corners))
    true = replace(scn, object=obj, grasp=grasp, surfaces=surfaces, corners=corners,
                   uncertainty=())
    off = p.grasp_off[0]
    return true, (float(off[0]), float(off[1]))
