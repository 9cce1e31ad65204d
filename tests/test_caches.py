"""One cache registry (issue 24, item 3): every module-level cache is registered,
``hldesign.clear_caches()`` empties them all, and results do not depend on them."""

from __future__ import annotations

import re

import numpy as np
from _shared import package_modules

import hldesign
from hldesign._cache import _REGISTRY

#: Names that mark a module-level mutable cache.
CACHE_NAME = re.compile(r"CACHE|TABLES|PLANS|ROOTFINDER|MEMO", re.IGNORECASE)


def test_every_module_level_cache_is_registered():
    modules = list(package_modules())           # importing them fills the registry
    registered = {id(c) for c in _REGISTRY.values()}
    missing = []
    for mod in modules:
        for name, value in vars(mod).items():
            owned = getattr(value, "__module__", mod.__name__) == mod.__name__
            if isinstance(value, dict) and CACHE_NAME.search(name) and id(value) not in registered:
                missing.append(f"{mod.__name__}.{name}")
            elif (callable(value) and hasattr(value, "cache_clear") and owned
                  and id(value) not in registered):
                missing.append(f"{mod.__name__}.{name} (lru_cache)")
    assert not missing, missing


def test_clear_caches_empties_every_cache_and_results_do_not_depend_on_them():
    from hldesign.irregularity import TrackIrregularity
    from hldesign.model import build_capsule_model
    from hldesign.simulation import kmh, simulate

    model = build_capsule_model("kisilowski2020", layout="vertical", guideway="flexible",
                                modes_per_span=2)
    track = TrackIrregularity.from_psd("low", seed=4, n_components=200)
    first = simulate(model, kmh(1500), track, distance=100.0)
    assert sum(hldesign.cache_info().values()) > 0
    dropped = hldesign.clear_caches()
    assert sum(dropped.values()) > 0
    assert all(n == 0 for n in hldesign.cache_info().values()), hldesign.cache_info()
    again = simulate(model, kmh(1500), track, distance=100.0)
    for name in ("gap_vertical_front", "acc_carbody_vertical"):
        np.testing.assert_array_equal(first[name], again[name])
