"""hldesign: dynamics and design of Hyperloop / maglev capsules on flexible guideways.

The names a notebook needs are importable from here; each is imported when first
used (``import hldesign`` stays fast, the command line starts at once)::

    import hldesign as hl

    model = hl.build_capsule_model("kisilowski2020")
    track = hl.TrackIrregularity.from_psd("low", seed=1)
    result = hl.simulate(model, hl.kmh(1000), track)
    result.plot()
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: Public name -> module that defines it (imported on first use, PEP 562).
_EXPORTS = {
    "load_parameter_set": "hldesign.parameters.parameter_set",
    "ParameterSet": "hldesign.parameters.parameter_set",
    "build_capsule_model": "hldesign.model.capsule",
    "TrackIrregularity": "hldesign.irregularity.track",
    "simulate": "hldesign.simulation.simulate",
    "kmh": "hldesign.simulation.simulate",
    "SimulationResult": "hldesign.simulation.result",
    "SpeedProfile": "hldesign.simulation.speed_profile",
    "check_clearance": "hldesign.analysis.clearance",
    "linearize": "hldesign.linear.linearize",
    "TuningProblem": "hldesign.design.problem",
    "tune": "hldesign.design.tune",
    "verify": "hldesign.design.tune",
    "TuningResult": "hldesign.design.result",
    "read_rig_log": "hldesign.rig.logs",
    "identify": "hldesign.identification.identify",
    "make_executor": "hldesign.execution",
    "clear_caches": "hldesign._cache",
    "cache_info": "hldesign._cache",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'hldesign' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
