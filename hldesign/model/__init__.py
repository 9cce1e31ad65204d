"""Symbolic models (CasADi SX) of the capsule-guideway system."""

from hldesign.model.capsule import (
    GUIDEWAYS,
    LAYOUTS,
    MAGNET_MODELS,
    assemble_capsule_model,
    build_capsule_model,
    capsule_components,
)
from hldesign.model.system import BeamWindow, MagnetChannel, Model, SystemBuilder

__all__ = ["build_capsule_model", "capsule_components", "assemble_capsule_model", "Model",
           "SystemBuilder", "BeamWindow", "MagnetChannel", "LAYOUTS", "GUIDEWAYS",
           "MAGNET_MODELS"]
