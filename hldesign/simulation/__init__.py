"""Numerics: input schedules, integrators, compiled loops and the simulate() entry point."""

from hldesign.simulation.result import SimulationResult
from hldesign.simulation.simulate import default_run, kmh, simulate, versions
from hldesign.simulation.speed_profile import SpeedProfile

__all__ = ["simulate", "SimulationResult", "SpeedProfile", "kmh", "default_run", "versions"]
