"""The identification modules moved from ``hldesign.rig`` to ``hldesign.identification``
(issue 22, item 2); their old import paths are the same modules."""

import importlib

import pytest

MOVED = ("identify", "identify_physical", "carbody", "carbody_fit", "carbody_pem",
         "pem_stage", "platform_kalman", "adequacy", "lm", "newton_gain", "smoother",
         "friction_kernels", "secondary_checks", "experiment_design")


@pytest.mark.parametrize("name", MOVED)
def test_old_path_is_the_new_module(name):
    old = importlib.import_module(f"hldesign.rig.{name}")
    new = importlib.import_module(f"hldesign.identification.{name}")
    assert old is new


def test_old_names_import_and_patch_the_new_module(monkeypatch):
    from hldesign.identification import pem_stage
    from hldesign.identification.identify import IdentificationResult, identify
    from hldesign.rig import pem_stage as old_stage
    from hldesign.rig.identify import IdentificationResult as OldResult
    from hldesign.rig.identify import identify as old_identify

    assert old_identify is identify and OldResult is IdentificationResult
    monkeypatch.setattr(old_stage, "AGREE_SE", 0.0)
    assert pem_stage.AGREE_SE == 0.0


def test_models_of_the_old_api_are_the_registry_names():
    from hldesign.identification.identify import MODELS
    from hldesign.identification.registry import model_names

    assert MODELS == model_names() and MODELS[0] == "auto"
