"""Components of the capsule-guideway model (see :mod:`hldesign.model.components.base`).

Each component adds its coordinates, inputs, force elements (with their stored
energy), states and outputs to a :class:`~hldesign.model.system.SystemBuilder`;
:func:`~hldesign.model.components.base.assemble` runs them in order.
"""

from hldesign.model.components.actuator import SecondaryActuators
from hldesign.model.components.base import (
    MOTIONS,
    CapsuleContext,
    Component,
    MagnetSet,
    assemble,
)
from hldesign.model.components.bodies import CarBody, Frames
from hldesign.model.components.primary import (
    EdsGuidance,
    EdsLevitation,
    EmsLevitation,
    LinearGuidance,
    LinearLevitation,
    MagnetSets,
)
from hldesign.model.components.secondary import Secondary
from hldesign.model.components.track import FlexibleGuideway, RigidGuideway

__all__ = [
    "MOTIONS", "CapsuleContext", "Component", "MagnetSet", "assemble",
    "CarBody", "Frames", "MagnetSets", "LinearLevitation", "EmsLevitation",
    "LinearGuidance", "EdsLevitation", "EdsGuidance", "Secondary", "RigidGuideway",
    "FlexibleGuideway", "SecondaryActuators",
]
