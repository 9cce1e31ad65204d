"""``--transverse-modes`` of ``tune`` and ``sweep`` reaches the model they build.

The option is ``simulate``'s (``hldesign.cli.common.add_transverse_modes_option``): the
lateral-bending and torsion modes per span of the 3-D flexible guideway
(``transverse_modes_per_span``), default as many as ``--modes``, 0 laterally rigid spans.
Checked on the built models: their option and their lateral / torsion coordinates, one
family per mode and window slot.
"""

from __future__ import annotations

import pytest

from hldesign.cli.main import build_parser
from hldesign.errors import ParameterError


def _families(model):
    """Number of lateral-bending and torsion coordinates of ``model``."""
    names = model.state_names
    lateral = [n for n in names if "_lateral" in n and n.startswith("beam_")
               and not n.endswith("_rate")]
    torsion = [n for n in names if "_torsion" in n and not n.endswith("_rate")]
    return len(lateral), len(torsion)


def _parse(argv):
    return build_parser(argv).parse_args(argv)


@pytest.mark.parametrize("given, expected", [(None, 3), ("1", 1), ("0", 0)])
def test_tune_transverse_modes_reach_the_tuning_models(given, expected):
    from hldesign.cli.tune import _problem
    from hldesign.design.cases import build_models

    argv = ["tune", "--guideway", "flexible"] + (["--transverse-modes", given] if given else [])
    pr = _problem(_parse(argv))
    assert pr.transverse_modes_per_span == (None if given is None else int(given))
    (model,) = build_models(pr)
    assert model.options["transverse_modes_per_span"] == expected
    slots = model.beam.n_slots
    assert _families(model) == (expected * slots, expected * slots)


def test_tune_problems_that_differ_only_in_transverse_modes_differ():
    from hldesign.cli.tune import _problem

    a = _problem(_parse(["tune", "--transverse-modes", "1"]))
    b = _problem(_parse(["tune", "--transverse-modes", "2"]))
    # the worker caches of the tuning models are keyed by the problem's dict
    assert a.to_dict() != b.to_dict()


@pytest.mark.parametrize("given, expected", [(None, 3), ("2", 2), ("0", 0)])
def test_sweep_transverse_modes_reach_the_sweep_models(given, expected):
    from hldesign.cli.sweep import definition_from_args
    from hldesign.sweep.runner import plan_sweep
    from hldesign.sweep.task import _model

    argv = ["sweep", "--speeds", "1000", "--tracks", "none"] + (
        ["--transverse-modes", given] if given else [])
    d = definition_from_args(_parse(argv))
    assert d.transverse_modes == (None if given is None else int(given))
    plan = plan_sweep(d)
    model = _model(plan.tasks[0])  # what a worker builds from its task
    assert model.options["transverse_modes_per_span"] == expected
    slots = model.beam.n_slots
    assert _families(model) == (expected * slots, expected * slots)


def test_sweep_file_key_and_its_checks():
    from hldesign.sweep import SweepDefinition

    d = SweepDefinition.from_mapping({"speeds": [1000], "transverse_modes": 1})
    assert d.transverse_modes == 1 and d.to_dict()["transverse_modes"] == 1
    # absent: not part of the definition, so the fingerprint of an older store is kept
    assert "transverse_modes" not in SweepDefinition.from_mapping({"speeds": [1000]}).to_dict()
    with pytest.raises(ParameterError, match=r"transverse_modes = -1 must be an integer >= 0"):
        SweepDefinition.from_mapping({"speeds": [1000], "transverse_modes": -1})


@pytest.mark.parametrize("command", ["tune", "sweep"])
def test_bad_transverse_modes_is_a_usage_error(command, capsys):
    from hldesign.cli.main import main

    assert main([command, "--transverse-modes", "-2"]) == 2
    assert "--transverse-modes -2" in capsys.readouterr().err
