"""Units of the clearance study's ``summary.json`` (issue 25, reports): every number's
key ends in its unit or is in the summary's ``units`` table (``SUMMARY_UNITS``)."""

from __future__ import annotations

import re
from fnmatch import fnmatchcase

import pytest

from hldesign.study import run_clearance_study
from hldesign.study.summary import SUMMARY_UNITS

_SUFFIX = re.compile(r"_(m|mm|m2|s|hz|kmh|m_s|m_s2|percent|n|kn|t|rad|mrad|a|v|deg|kg)$",
                     re.IGNORECASE)


@pytest.fixture(scope="module")
def summary():
    return run_clearance_study(speeds_kmh=(2000,),
                               overrides={"guideway.span_count": 4}).summary


def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, (*path, str(k)))
    elif isinstance(obj, list):
        for v in obj:
            yield from _leaves(v, (*path, "#"))
    elif isinstance(obj, int | float) and not isinstance(obj, bool):
        yield path


def test_every_number_has_its_unit_in_the_key_or_the_table(summary):
    assert summary["units"] == SUMMARY_UNITS
    missing = []
    for path in _leaves(summary):
        if path[0] == "options" or path[:1] == ("speeds",) and path[2] == "metadata":
            continue        # the run's inputs, in the SI units of the parameter schema
        key = next(p for p in reversed(path) if p != "#")
        dotted = ".".join(path)
        parent = path[-2] if len(path) > 1 else ""
        if _SUFFIX.search(key) or _SUFFIX.search(parent) or any(
                fnmatchcase(dotted, pattern) for pattern in SUMMARY_UNITS):
            continue
        missing.append(dotted)
    assert not missing, missing


def test_the_table_states_the_units_the_values_have(summary):
    """``clearance.*.peak`` and ``.limit`` are in m: the worst channel's values are its
    magnet entry's ``peak_mm`` and ``limit_mm`` / 1000 (checked against suffixed keys)."""
    (speed,) = summary["speeds"].values()
    worst = speed["clearance"]["worst_channel"]
    entry = next(d for m in speed["clearance"]["magnets"].values() for d in m.values()
                 if d["channel"] == worst["name"])
    assert SUMMARY_UNITS["speeds.*.clearance.worst_channel.peak"] == "m"
    assert worst["peak"] * 1e3 == pytest.approx(entry["peak_mm"], rel=1e-12)
    assert worst["limit"] * 1e3 == pytest.approx(entry["limit_mm"], rel=1e-12)
    ch = speed["clearance"]["channels"][worst["name"]]
    assert ch["peak_time"] == pytest.approx(entry["peak_time_s"])          # s
    assert ch["usage"] == pytest.approx(ch["peak"] / ch["limit"])          # "-": a ratio
