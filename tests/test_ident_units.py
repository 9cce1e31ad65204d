"""Units and signs of a log's columns are checked against physics before a fit.

Logs of the independent generator (:mod:`hldesign.rig.generator`) with one column
scaled (kN, g) or sign-flipped must be refused with one line naming the file, the
column and the likely cause; sound logs of unusual rigs (a load cell reading 0.73,
1 N friction, an overdamped secondary, a slow platform with delays) must pass.
"""

import dataclasses
import math

import pytest

from hldesign.cli.main import main
from hldesign.errors import LogFormatError
from hldesign.identification.identify import identify
from hldesign.rig.generator import RigTruth, generate_log
from hldesign.rig.log_physics import check_log_physics, column_consistency
from hldesign.rig.logs import write_rig_log

LATERAL = {"k_secondary": 1740.0, "c_secondary": 35.0, "k_primary": 5184.0}


@pytest.fixture(scope="module")
def vertical():
    return generate_log(RigTruth(platform=((12.0, 0.45),), force_delay=2e-3,
                                 command_delay=1e-3), "vertical", duration=4.0, seed=21)


@pytest.fixture(scope="module")
def lateral():
    return generate_log(RigTruth(**LATERAL), "lateral", duration=4.0, seed=22, delayed=True)


def _mod(log, **f):
    return dataclasses.replace(log, **{c: fn(log.column(c)) for c, fn in f.items()})


def _k(log):
    return 12500.0 if log.direction == "vertical" else 1740.0


def test_newton_gain_of_a_sound_log_is_the_load_cell_gain(vertical, lateral):
    """-F_i / (m/2 ac) is the load-cell gain (1 here) per unit, within the pitch/yaw part."""
    for lg in (vertical, lateral):
        r = column_consistency(lg, 10.0, _k(lg))
        assert r["gain"] == pytest.approx(1.0, abs=0.01)
        for c in ("F1", "F2"):
            assert r["gain_unit"][c] == pytest.approx(1.0, abs=0.15)
        # the secondary's law with the columns as logged: a positive spring near the truth
        assert r["k_as_logged"] == pytest.approx(_k(lg), rel=0.15)


@pytest.mark.parametrize("direction", ["vertical", "lateral"])
@pytest.mark.parametrize("case, cols, pattern", [
    ("force in kN", {"F1": 1e-3, "F2": 1e-3}, r"columns 'F1' and 'F2' look like kN.*1000"),
    ("one force in kN", {"F2": 1e-3}, r"column 'F2' looks like kN"),
    ("acceleration in g", {"ac": 1 / 9.80665}, r"column 'ac' looks like g.*m/s\^2"),
    ("flipped force", {"F1": -1.0}, r"column 'F1' has the wrong sign"),
    ("flipped forces", {"F1": -1.0, "F2": -1.0}, r"columns 'F1' and 'F2' have the wrong sign"),
    ("flipped acceleration", {"ac": -1.0}, r"column 'ac' has the wrong sign"),
])
def test_wrong_units_or_sign_refused_naming_the_column(direction, case, cols, pattern,
                                                       vertical, lateral):
    lg = vertical if direction == "vertical" else lateral
    lg = dataclasses.replace(lg, path=None)
    bad = _mod(lg, **{c: (lambda x, s=s: s * x) for c, s in cols.items()})
    with pytest.raises(LogFormatError, match=pattern) as exc:
        check_log_physics(bad, 10.0, _k(lg))
    assert "\n" not in str(exc.value)
    with pytest.raises(LogFormatError, match=pattern):  # before any fit
        identify([bad], split_half=False)


@pytest.mark.parametrize("truth", [
    RigTruth(loadcell_gain=0.73),
    RigTruth(friction=1.0),
    RigTruth(c_secondary=1.2 * math.sqrt(2 * 12500 * 10), platform=((38.0, 0.5),),
             decimation=2),
    RigTruth(platform=((10.0, 0.4),), force_delay=3e-3, command_delay=3e-3),
], ids=["gain 0.73", "friction 1 N", "zeta 1.2, 38 Hz, 500 Hz log", "10 Hz platform, delays"])
def test_sound_logs_of_unusual_rigs_pass(truth):
    lg = generate_log(truth, "vertical", duration=3.0, seed=5)
    r = check_log_physics(lg, 10.0, 12500.0)
    assert r["gain"] == pytest.approx(truth.loadcell_gain, rel=0.03)


def test_cli_exit_2_names_the_file_and_column(tmp_path, vertical, capsys):
    p = write_rig_log(_mod(vertical, ac=lambda x: x / 9.80665), tmp_path / "run_in_g.csv")
    assert main(["identify", str(p), "--no-split-half"]) == 2
    err = capsys.readouterr().err
    assert "run_in_g.csv" in err and "'ac'" in err and "looks like g" in err
