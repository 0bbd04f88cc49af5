"""The simulated avatar: the IK pose is the reference, MuJoCo dynamics give the pose the sinks see.

One stage between the IK (with the behaviour layers on top) and the FBA conversion: the model's
dynamic side (``avatar_physics.xml`` and the desk) and the controller in :mod:`.stage`, the
comparison with the kinematic reference in :mod:`.metrics`.
"""

from retarget.physics.metrics import PENETRATION_TOLERANCE_M, PhysicsMetrics
from retarget.physics.stage import DESK_SIZE_M, SIDES, PhysicsFrame, PhysicsStage, load_physics_model

__all__ = [
    "DESK_SIZE_M",
    "PENETRATION_TOLERANCE_M",
    "SIDES",
    "PhysicsFrame",
    "PhysicsMetrics",
    "PhysicsStage",
    "load_physics_model",
]
