"""contact_modes: in-gripper mechanics of robust in-hand manipulation with extrinsic contacts.

Pure mechanics (numpy/scipy, no I/O): geometry, the grasp limit surface, contact modes, load and
motion sets, exact / linear / robust motion cones, forward kinematics (Liang et al., ICRA 2024,
Sections III-IV; conventions in MECHANICS.md).
"""

from .cones import (
    Cone,
    ConeOracle,
    ConeResult,
    RobustCheck,
    box_robust_cone,
    check_robust_cone,
    intersect_arcs,
    linear_motion_cone,
    motion_cone,
    motion_cone_result,
    nominal_oracle,
    robust_motion_cone,
    robust_motion_cone_result,
    robust_oracle,
    sound_oracle,
    uncertainty_dims,
    vertex_oracle,
    wrap_angle,
)
from .errors import ContactModesError, ModeError, ModelError
from .geometry import Corner, GraspModel, ObjectModel, Surface, rot
from .modes import ContactMode, CornerContact, VertexContact
from .scenario import Scenario, Task, gravity_load_ratio

__all__ = [
    "Cone",
    "ConeOracle",
    "ConeResult",
    "ContactMode",
    "Corner",
    "CornerContact",
    "GraspModel",
    "ModeError",
    "ObjectModel",
    "RobustCheck",
    "ContactModesError",
    "Scenario",
    "ModelError",
    "Surface",
    "Task",
    "VertexContact",
    "box_robust_cone",
    "check_robust_cone",
    "gravity_load_ratio",
    "intersect_arcs",
    "linear_motion_cone",
    "motion_cone",
    "motion_cone_result",
    "nominal_oracle",
    "robust_motion_cone",
    "robust_motion_cone_result",
    "robust_oracle",
    "sound_oracle",
    "rot",
    "uncertainty_dims",
    "vertex_oracle",
    "wrap_angle",
]
