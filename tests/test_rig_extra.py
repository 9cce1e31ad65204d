"""Without numba (the ``[rig]`` extra) the numba-backed rig features stop with one line
naming the extra, never an internal error."""

from __future__ import annotations

import sys

import pytest

from hldesign.errors import ParameterError


@pytest.fixture
def without_numba(monkeypatch):
    # a None entry in sys.modules makes ``import numba`` raise ImportError, as on an
    # install without the extra; the modules that imported it are forgotten too
    for name in [m for m in sys.modules if m == "numba" or m.startswith("numba.")
                 or m in ("hldesign.rig.generator_kernels",
                          "hldesign.identification.friction_kernels")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "numba", None)
    # ``from package import module`` finds a loaded module as the package's attribute
    import hldesign.identification
    import hldesign.rig

    monkeypatch.delattr(hldesign.identification, "friction_kernels", raising=False)
    monkeypatch.delattr(hldesign.rig, "generator_kernels", raising=False)


def test_the_log_generator_names_the_rig_extra(without_numba, monkeypatch):
    from hldesign.rig import generator

    monkeypatch.setattr(generator, "_KERNEL", [])
    with pytest.raises(ParameterError, match=r"hldesign\[rig\]") as err:
        generator.generate_log(generator.RigTruth(), duration=0.5)
    assert "\n" not in str(err.value)


def test_friction_identification_names_the_rig_extra(without_numba):
    from hldesign.identification import carbody

    with pytest.raises(ParameterError, match=r"hldesign\[rig\]"):
        carbody._kernels()
