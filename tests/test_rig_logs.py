"""Tests of rig-log reading and writing (hldesign.rig.logs)."""


import numpy as np
import pytest
from _shared import LOGS

from hldesign.errors import LogFormatError, OutputExistsError
from hldesign.rig.logs import COLUMNS, RigLog, read_rig_log, write_rig_log

GOOD_HEAD = (
    "# format: hldesign-rig-log 1\n# direction: vertical\n# scale: 0.1\n"
    "# sample_rate_hz: 1000\n# note: test\n# operator: anna\n"
)


def _rows(n=20, scale=1.0):
    lines = []
    for k in range(n):
        t = k * 1e-3
        v = 1e-6 * np.sin(k) * scale
        lines.append(f"{t:g},{v:g},{v:g},{v:g},{v:g},0.01,0.02,0.003")
    return "\n".join(lines) + "\n"


def _write(tmp_path, text, name="log.csv"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize("name", sorted(p.name for p in LOGS.glob("*.csv")) or ["none"])
def test_example_logs_read(name):
    log = read_rig_log(LOGS / name)
    assert log.direction in name
    assert log.sample_rate_hz == 1000.0
    assert log.n_samples >= 10000  # 12 s since the December 2026 regeneration (was 10 s)
    assert log.dt == pytest.approx(1e-3)
    assert log.duration == pytest.approx(log.n_samples * 1e-3)
    assert log.t[-1] == pytest.approx((log.n_samples - 1) * 1e-3)
    assert log.scale == 0.1 and log.speed_kmh_full_scale == 1000.0
    assert "truth" in log.note
    assert set(log.metadata) >= {"format", "direction", "sample_rate_hz", "note"}
    assert np.all(np.isfinite(log.as_array()))


def test_roundtrip_keeps_metadata(tmp_path):
    p = _write(tmp_path, GOOD_HEAD + ",".join(COLUMNS) + "\n" + _rows())
    log = read_rig_log(p)
    assert log.metadata["operator"] == "anna"
    out = write_rig_log(log, tmp_path / "copy.csv")
    again = read_rig_log(out)
    assert again.metadata["operator"] == "anna"
    np.testing.assert_allclose(again.as_array(), log.as_array(), rtol=1e-8, atol=1e-15)
    with pytest.raises(OutputExistsError, match="refusing to overwrite"):
        write_rig_log(log, out)
    write_rig_log(log, out, overwrite=True)


def test_in_memory_log_properties():
    n = 50
    z = np.zeros(n)
    log = RigLog(t=np.arange(n) * 2e-3, zg1=z, zg2=z, zb1=z, zb2=z, F1=z, F2=z, ac=z,
                 sample_rate_hz=500.0)
    assert log.n_samples == n and log.dt == 2e-3 and log.duration == pytest.approx(0.1)


HEADER = ",".join(COLUMNS) + "\n"
BAD = {
    "missing format": (GOOD_HEAD.replace("# format: hldesign-rig-log 1\n", "") + HEADER
                       + _rows(), "line 1.*missing format"),
    "unknown version": (GOOD_HEAD.replace("log 1", "log 7") + HEADER + _rows(),
                        "line 1.*unsupported format version '7'"),
    "unknown format": (GOOD_HEAD.replace("hldesign-rig-log 1", "csv 1") + HEADER + _rows(),
                       "line 1.*unknown format"),
    "missing direction": (GOOD_HEAD.replace("# direction: vertical\n", "") + HEADER + _rows(),
                          "missing required metadata 'direction'"),
    "missing rate": (GOOD_HEAD.replace("# sample_rate_hz: 1000\n", "") + HEADER + _rows(),
                     "missing required metadata 'sample_rate_hz'"),
    "bad direction": (GOOD_HEAD.replace("vertical", "roll") + HEADER + _rows(),
                      "line 2.*bad direction 'roll'"),
    "bad rate": (GOOD_HEAD.replace("1000", "1k") + HEADER + _rows(),
                 "line 4.*bad number '1k'"),
    "bad controller rate": (GOOD_HEAD.replace("# sample_rate_hz: 1000\n",
                                              "# sample_rate_hz: 1000\n"
                                              "# controller_rate_hz: fast\n") + HEADER + _rows(),
                            "line 5.*'controller_rate_hz': bad number 'fast'"),
    "nan controller rate": (GOOD_HEAD.replace("# sample_rate_hz: 1000\n",
                                              "# sample_rate_hz: 1000\n"
                                              "# controller_rate_hz: nan\n") + HEADER + _rows(),
                            "line 5.*'controller_rate_hz': not a finite number"),
    "zero controller rate": (GOOD_HEAD.replace("# sample_rate_hz: 1000\n",
                                               "# sample_rate_hz: 1000\n"
                                               "# controller_rate_hz: 0\n") + HEADER + _rows(),
                             "line 5.*controller_rate_hz must be > 0"),
    "missing column": (GOOD_HEAD + HEADER.replace(",ac", "") + _rows(),
                       "line 7.*(missing column|expected)"),
    "duplicate column": (GOOD_HEAD + HEADER.replace("zb2", "zb1") + _rows(),
                         "line 7.*duplicate column 'zb1'"),
    "unexpected column": (GOOD_HEAD + HEADER.replace("ac", "acc") + _rows(),
                          "line 7.*unexpected column"),
    "short row": (GOOD_HEAD + HEADER + _rows() + "0.02,1,2\n", "line 28.*expected 8 cells"),
    "non numeric": (GOOD_HEAD + HEADER + _rows().replace("0.003", "abc", 1),
                    "line 8.*non-numeric cell 'abc' in column 'ac'"),
    "nan": (GOOD_HEAD + HEADER + _rows().replace("0.003", "nan", 1), "line 8.*non-finite"),
    "inf": (GOOD_HEAD + HEADER + _rows().replace("0.02,", "inf,", 1), "line 8.*non-finite"),
    "time jitter": (GOOD_HEAD + HEADER + _rows().replace("0.003,", "0.0035,", 1),
                    "line 11.*time not uniform"),
    "too few rows": (GOOD_HEAD + HEADER + _rows(3), "too few rows: 3"),
    "millimetres": (GOOD_HEAD + HEADER + _rows(scale=3e4), "suspect.*millimetres"),
    "force units": (GOOD_HEAD + HEADER + _rows().replace(",0.01,", ",9800,"),
                    "suspect.*F1.*beyond"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_logs_raise(tmp_path, case):
    text, pattern = BAD[case]
    p = _write(tmp_path, text)
    with pytest.raises(LogFormatError, match=pattern) as info:
        read_rig_log(p)
    assert str(p) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(LogFormatError, match="no such rig log"):
        read_rig_log(tmp_path / "nope.csv")


def test_utf8_bom_is_accepted(tmp_path):
    src = (LOGS / "example_lateral_1.csv").read_bytes()
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbf" + src)
    a, b = read_rig_log(p), read_rig_log(LOGS / "example_lateral_1.csv")
    assert a.direction == b.direction and np.array_equal(a.as_array(), b.as_array())
