"""The numbers users read (README.md, docs/study.md, docs/linear.md, docs/model.md,
docs/rig.md) equal what the library computes.

Every number is PARSED from the text (never copied into this file) and recomputed
the way the text says it was produced: the README's main job is ``hldesign study
clearance`` with every default, run through the CLI itself (``--no-figures``; its
``summary.json`` is read), the modal tables are ``hldesign linear`` (``linearize`` +
``modal_analysis``).

Tolerance: the texts round, so a stated number must equal the computed one
rounded to the digits shown, i.e. differ by at most half a unit of its last
digit (``4.10 mm`` covers 4.095-4.105 mm).  A change in the code that moves a
headline number past its rounding fails here until the text is updated.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
NUM = r"[−-]?\d+(?:\.\d+)?"  # the docs write minus signs as U+2212


def _text(relpath: str) -> str:
    return (ROOT / relpath).read_text(encoding="utf-8")


def _section(text: str, heading: str) -> str:
    """Text from the heading line that starts with ``heading`` to the next heading."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("#") and line.lstrip("#").strip().startswith(heading):
            level = len(line) - len(line.lstrip("#"))
            body = []
            for nxt in lines[i + 1:]:
                if nxt.startswith("#") and len(nxt) - len(nxt.lstrip("#")) <= level:
                    break
                body.append(nxt)
            return " ".join(body)
    raise AssertionError(f"heading {heading!r} not found")


def _search(pattern: str, text: str, where: str) -> re.Match:
    m = re.search(pattern, re.sub(r"\s+", " ", text))
    assert m, f"{where}: the sentence matching {pattern!r} is missing or was reworded"
    return m


def _value(stated: str) -> float:
    return float(stated.replace("−", "-"))


def _half_unit(stated: str) -> float:
    """Half a unit of the last stated digit (+ 1e-9 for binary representation)."""
    decimals = len(stated.split(".")[1]) if "." in stated else 0
    return 0.5 * 10.0 ** (-decimals) + 1e-9


#: Numbers a text states wrongly, ``what -> (stated, correct)``: the check runs against the
#: correct value (so the number stays guarded) and fails as soon as the text changes, to
#: have the entry removed.  Empty: every stated number agrees with the library.
KNOWN_TEXT_ERRORS: dict[str, tuple[str, str]] = {}


def check(stated: str, computed: float, what: str) -> None:
    """``stated`` (text) is ``computed`` rounded to the digits shown."""
    if what in KNOWN_TEXT_ERRORS:
        wrong, correct = KNOWN_TEXT_ERRORS[what]
        assert stated == wrong, (f"{what}: the text now says {stated} (was {wrong}); "
                                 "remove its entry from KNOWN_TEXT_ERRORS")
        stated = correct
    assert abs(_value(stated) - computed) <= _half_unit(stated), (
        f"{what}: the text says {stated}, the library gives {computed:.6g}")


def check_range(lo: str, hi: str, computed, what: str) -> None:
    """A stated range ``lo``-``hi`` is the computed minimum and maximum, rounded."""
    check(lo, min(computed), f"{what} (lower end)")
    check(hi, max(computed), f"{what} (upper end)")


# ---- the main job, run once ------------------------------------------------------------

def _run_cli(out_dir: Path, *options: str) -> dict:
    """``hldesign study clearance OPTIONS`` exactly as a user runs it; its summary.json."""
    from hldesign.cli.main import main

    code = main(["study", "clearance", *options, "--output-dir", str(out_dir),
                 "--no-figures", "--quiet"])
    assert code in (0, 1)  # 1 = ran, contact reported
    return json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def main_job(tmp_path_factory):
    """The README's main job: ``hldesign study clearance`` with every default (no figures)."""
    summary = _run_cli(tmp_path_factory.mktemp("main-job"))
    assert summary["options"]["speeds_kmh"] == [1000.0, 2000.0]  # the texts' speeds
    return summary


def _speed(study, v):
    return study["speeds"][f"{v:g}"]


def _peak_mm(study, v, direction):
    """Largest gap excursion [mm] in ``direction`` over all magnet sets, and its set."""
    mags = _speed(study, v)["clearance"]["magnets"]
    name = max(mags, key=lambda s: mags[s][direction]["peak_mm"])
    return mags[name][direction]["peak_mm"], name, mags[name][direction]


def _modes(study, dof_prefix):
    return [m for m in study["vehicle_modes"] if m["dof"].startswith(dof_prefix)]


# ---- README.md "What the main job finds" -----------------------------------------------

@pytest.fixture(scope="module")
def readme():
    return _section(_text("README.md"), "What the main job finds")


def test_readme_levitation_and_guidance_peaks(main_job, readme):
    m = _search(rf"levitation gaps stay inside ({NUM}) mm.*?peak ({NUM}) mm at 1000 km/h, "
                rf"({NUM}) mm at 2000 km/h", readme, "README levitation")
    for stated, v in ((m.group(2), 1000), (m.group(3), 2000)):
        check(stated, _peak_mm(main_job, v, "vertical")[0], f"README levitation peak {v} km/h")
        assert _peak_mm(main_job, v, "vertical")[0] < _value(m.group(1))  # "stay inside"
    check(m.group(1), main_job["limits_mm"]["vertical"], "README levitation limit")
    g = _search(rf"guidance gaps use ({NUM}) mm of ({NUM}) mm at 1000 km/h and (?:reach )?"
                rf"({NUM}) mm", readme, "README guidance")
    check(g.group(2), main_job["limits_mm"]["lateral"], "README guidance limit")
    for stated, v in ((g.group(1), 1000), (g.group(3), 2000)):
        peak, _, rep = _peak_mm(main_job, v, "lateral")
        check(stated, peak, f"README guidance peak {v} km/h")
        # the text calls it contact exactly when the stated peak reaches the limit
        assert rep["contact"] == (_value(stated) >= _value(g.group(2))), v


def test_readme_guideway_deflection_and_speed_parameter(main_job, readme):
    m = _search(rf"deflects up to ({NUM}) / ({NUM}) mm, ({NUM}) / ({NUM}) times its static",
                readme, "README guideway")
    a = _search(rf"α = v/\(2 f1 L\) = ({NUM}) / ({NUM})", readme, "README alpha")
    for i, v in enumerate((1000, 2000)):
        gw = _speed(main_job, v)["guideway"]
        check(m.group(1 + i), gw["peak_deflection_m"] * 1e3, f"README deflection {v} km/h")
        check(m.group(3 + i), gw["dynamic_amplification"], f"README amplification {v} km/h")
        check(a.group(1 + i), gw["speed_parameter_alpha"], f"README alpha {v} km/h")


def test_readme_lateral_span_deflection_and_twist(main_job, readme):
    m = _search(rf"laterally it deflects up to ({NUM}) / ({NUM}) mm and twists up to ({NUM}) / "
                rf"({NUM}) mrad", readme, "README lateral guideway")
    for i, v in enumerate((1000, 2000)):
        gw = _speed(main_job, v)["guideway"]
        check(m.group(1 + i), gw["peak_lateral_deflection_m"] * 1e3,
              f"README lateral deflection {v} km/h")
        check(m.group(3 + i), gw["peak_twist_rad"] * 1e3, f"README twist {v} km/h")


@pytest.fixture(scope="module")
def rigid_lateral_job(tmp_path_factory):
    """The main job on laterally rigid spans (``--transverse-modes 0``)."""
    summary = _run_cli(tmp_path_factory.mktemp("rigid-lateral"), "--transverse-modes", "0")
    assert summary["options"]["transverse_modes_per_span"] == 0
    return summary


def test_readme_laterally_rigid_comparison(main_job, rigid_lateral_job, readme):
    m = _search(rf"On laterally rigid spans \(`hldesign study clearance --transverse-modes 0`, "
                rf"the model before issue 19\) they were ({NUM}) mm and ({NUM}) mm: .*? raises "
                rf"the 2000 km/h guidance peak by ({NUM}) %", readme, "README rigid lateral")
    for stated, v in ((m.group(1), 1000), (m.group(2), 2000)):
        check(stated, _peak_mm(rigid_lateral_job, v, "lateral")[0],
              f"README rigid-lateral guidance peak {v} km/h")
    ratio = (_peak_mm(main_job, 2000, "lateral")[0]
             / _peak_mm(rigid_lateral_job, 2000, "lateral")[0] - 1.0) * 100.0
    check(m.group(3), ratio, "README guidance increase from lateral flexibility")


def test_readme_modes_and_passing_frequency(main_job, readme):
    m = _search(rf"car body ({NUM})–({NUM}) Hz, frames ({NUM}) Hz, frame roll ({NUM}) Hz, "
                rf"span modes ({NUM}) / ({NUM}) / ({NUM}) Hz", readme, "README modes")
    check_range(m.group(1), m.group(2), [x["frequency_hz"] for x in _modes(main_job, "carbody")],
                "README car-body modes")
    for x in _modes(main_job, "frame_vertical") + _modes(main_job, "frame_lateral"):
        check(m.group(3), x["frequency_hz"], f"README frame mode {x['dof']}")
    for x in _modes(main_job, "frame_roll"):
        check(m.group(4), x["frequency_hz"], f"README frame roll {x['dof']}")
    for k, f in enumerate(main_job["guideway_frequencies_hz"]):
        check(m.group(5 + k), f, f"README span mode {k + 1}")
    p = _search(rf"v/l_magnet \(({NUM}) / ({NUM}) Hz\)", readme, "README passing frequency")
    for i, v in enumerate((1000, 2000)):
        check(p.group(1 + i), _speed(main_job, v)["passing_frequencies_hz"]["magnet_length"],
              f"README magnet passing frequency {v} km/h")


def test_readme_rigid_perfect_guideway_gives_zero_gap_motion(readme, tmp_path):
    """"exactly zero gap motion (hldesign study clearance --guideway rigid --irregularity none)"."""
    from hldesign.study.clearance import load_study_result

    m = _search(r"exactly zero gap motion \(`hldesign study clearance ([^`]*)`\)", readme,
                "README seed comparison")
    summary = _run_cli(tmp_path, *m.group(1).split(), "--speeds", "1000")
    assert summary["options"]["guideway"] == "rigid"
    res = load_study_result(tmp_path / "result_1000kmh.npz")
    gaps = [n for n in res.channels if n.startswith("gap_")]
    assert gaps and all(np.all(res[n] == 0.0) for n in gaps)


# ---- docs/study.md "Default run" ---------------------------------------------------------

@pytest.fixture(scope="module")
def study_doc():
    return _section(_text("docs/study.md"), "Default run")


@pytest.mark.parametrize("v", [1000, 2000])
def test_study_doc_clearance_table(main_job, study_doc, v):
    row = _search(rf"\| {v} km/h \| ({NUM}) mm \((\w+)\) of ({NUM}) mm \| ({NUM}) % \| "
                  rf"({NUM}) mm of ({NUM}) mm \| ({NUM}) % \| \**(yes|no)\**", study_doc,
                  f"docs/study.md table row {v} km/h")
    peak, worst_set, rep = _peak_mm(main_job, v, "vertical")
    check(row.group(1), peak, f"study.md levitation peak {v}")
    assert row.group(2) == worst_set
    check(row.group(3), rep["limit_mm"], "study.md vertical limit")
    check(row.group(4), rep["margin_percent"], f"study.md levitation margin {v}")
    peak, _, rep = _peak_mm(main_job, v, "lateral")
    check(row.group(5), peak, f"study.md guidance peak {v}")
    check(row.group(6), rep["limit_mm"], "study.md lateral limit")
    check(row.group(7), rep["margin_percent"], f"study.md guidance margin {v}")
    assert (row.group(8) == "yes") == _speed(main_job, v)["clearance"]["any_contact"]


def _study_doc_guideway(study_doc):
    return _search(rf"Guideway: peak ({NUM}) mm \(1000 km/h\) and ({NUM}) mm \(2000 km/h\), "
                   rf"({NUM}) and ({NUM}) times the static ({NUM}) mm", study_doc,
                   "docs/study.md guideway")


def test_study_doc_guideway_deflection(main_job, study_doc):
    g = _study_doc_guideway(study_doc)
    for i, v in enumerate((1000, 2000)):
        gw = _speed(main_job, v)["guideway"]
        check(g.group(1 + i), gw["peak_deflection_m"] * 1e3, f"study.md deflection {v}")
        check(g.group(5), gw["static_deflection_m"] * 1e3, "study.md static deflection")
        check(g.group(3 + i), gw["dynamic_amplification"], f"study.md amplification {v}")


def test_study_doc_comfort(main_job, study_doc):
    c = _search(rf"Sperling Wz ({NUM})/({NUM}) \(1000\) and ({NUM})/({NUM}) \(2000\) "
                rf"vertical/lateral, ISO a_w ({NUM})/({NUM}) and ({NUM})/({NUM}) m/s²",
                study_doc, "docs/study.md comfort")
    for i, v in enumerate((1000, 2000)):
        centre = _speed(main_job, v)["comfort"]["centre"]
        check(c.group(1 + 2 * i), centre["sperling_wz_vertical"], f"Sperling vertical {v}")
        check(c.group(2 + 2 * i), centre["sperling_wz_lateral"], f"Sperling lateral {v}")
        check(c.group(5 + 2 * i), centre["iso2631_wk_vertical_m_s2"], f"ISO Wk vertical {v}")
        check(c.group(6 + 2 * i), centre["iso2631_wd_lateral_m_s2"], f"ISO Wd lateral {v}")


def test_study_doc_vehicle_modes_and_passing_frequencies(main_job):
    text = _section(_text("docs/study.md"), "Comparison with seed 000")
    m = _search(rf"car body sway ({NUM}) Hz, pitch ({NUM}) Hz, bounce ({NUM}) Hz, "
                rf"yaw ({NUM}) Hz, roll ({NUM}) Hz", text, "docs/study.md car-body modes")
    for k, dof in enumerate(("lateral", "pitch", "vertical", "yaw", "roll")):
        (mode,) = _modes(main_job, f"carbody_{dof}")
        check(m.group(1 + k), mode["frequency_hz"], f"study.md car-body {dof} mode")
    r = _search(rf"frame roll ({NUM}) Hz\. Span bending f_n = n² f1 = ({NUM}), ({NUM}), "
                rf"({NUM}) Hz", text, "docs/study.md frame roll and span modes")
    check(r.group(1), min(x["frequency_hz"] for x in _modes(main_job, "frame_roll")),
          "study.md frame roll")
    for k, f in enumerate(main_job["guideway_frequencies_hz"]):
        check(r.group(2 + k), f, f"study.md span mode {k + 1}")
    z = _search(rf"frames on the primary ({NUM})–({NUM}) Hz \(ζ ≈ ({NUM})", text,
                "docs/study.md frame modes")
    frames = _modes(main_job, "frame_vertical") + _modes(main_job, "frame_lateral")
    check_range(z.group(1), z.group(2), [x["frequency_hz"] for x in frames],
                "study.md frame modes")
    for x in frames:
        check(z.group(3), x["damping_ratio"], f"study.md frame damping ratio {x['dof']}")
    p = _search(rf"v/L_span = ({NUM}) / ({NUM}) Hz, v/\(frame spacing {NUM} m\) = "
                rf"({NUM}) / ({NUM}) Hz, v/\(magnet length {NUM} m\) = ({NUM}) / ({NUM}) Hz",
                text, "docs/study.md passing frequencies")
    for i, v in enumerate((1000, 2000)):
        pf = _speed(main_job, v)["passing_frequencies_hz"]
        check(p.group(1 + i), pf["span"], f"v/L_span {v}")
        check(p.group(3 + i), pf["frame_spacing"], f"v/frame spacing {v}")
        check(p.group(5 + i), pf["magnet_length"], f"v/magnet length {v}")


# ---- docs/linear.md modal tables (hldesign linear) and the reduced-scale bounce -----------

ROW = re.compile(r"^\s*(\d+)\s+(\d+\.\d+)\s+(-?\d+\.\d+)\s+(osc|real)\s+(\S+)\s+(\d+\.\d+)\s*$")


def _table_rows(heading: str):
    text = _text("docs/linear.md")
    start = text.index(heading)
    block = text[start:].split("```")[1]
    rows = [ROW.match(line) for line in block.splitlines()]
    rows = [r for r in rows if r]
    assert rows, f"docs/linear.md {heading!r}: no table rows"
    return rows


def _library_modes(parameters, layout, guideway, position=None):
    from hldesign.linear import linearize, modal_analysis
    from hldesign.model import build_capsule_model

    model = build_capsule_model(parameters, layout=layout, guideway=guideway)
    return modal_analysis(linearize(model, position=position))


@pytest.mark.parametrize("heading, args", [
    ("### kisilowski2020 (seed 000), layout 3d, rigid guideway",
     ("kisilowski2020", "3d", "rigid")),
    ("### krri2021_reduced (seed 001), layout vertical, rigid guideway",
     ("krri2021_reduced", "vertical", "rigid")),
    ("### Frozen flexible guideway (kisilowski2020, vertical, x = 310 m)",
     ("kisilowski2020", "vertical", "flexible", 310.0)),
])
def test_linear_doc_modal_tables(heading, args):
    modes = _library_modes(*args)
    for row in _table_rows(heading):
        mode = modes[int(row.group(1))]
        what = f"docs/linear.md {heading[4:]} mode {row.group(1)}"
        check(row.group(2), mode.frequency_hz, f"{what} frequency [Hz]")
        check(row.group(3), mode.damping_ratio, f"{what} damping ratio")
        assert row.group(4) == ("osc" if mode.oscillatory else "real"), what
        assert row.group(5) == mode.dominant, what
        check(row.group(6), mode.participation, f"{what} share")


def test_reduced_scale_bounce_in_model_and_linear_docs():
    bounce = _library_modes("krri2021_reduced", "vertical", "rigid")[0]
    assert bounce.dominant == "carbody_vertical"
    m = _search(rf"pitch does not change it \(({NUM}) Hz with the reduced-scale values",
                _text("docs/model.md"), "docs/model.md bounce")
    check(m.group(1), bounce.frequency_hz, "docs/model.md reduced-scale bounce")
    m = _search(rf"The bounce mode is at ({NUM}) Hz", _text("docs/linear.md"),
                "docs/linear.md bounce")
    check(m.group(1), bounce.frequency_hz, "docs/linear.md reduced-scale bounce")
    m = _search(rf"krri2021_reduced\", layout=\"vertical\"\|\"lateral\", guideway=\"rigid\"\)` "
                rf"— the car body \+ two bogie model .*? bounce ({NUM}) Hz", _text("docs/rig.md"),
                "docs/rig.md bounce")
    check(m.group(1), bounce.frequency_hz, "docs/rig.md reduced-scale bounce")


@pytest.mark.parametrize("v", [1000, 2000])
def test_study_doc_laterally_rigid_table(rigid_lateral_job, study_doc, v):
    row = _search(rf"\| {v} \| ({NUM}) mm \| ({NUM}) mm \((\w+)\) of ({NUM}) mm \| ({NUM}) % \| "
                  rf"(yes|no) \|", study_doc, f"docs/study.md laterally rigid row {v}")
    check(row.group(1), _peak_mm(rigid_lateral_job, v, "vertical")[0],
          f"study.md rigid-lateral levitation peak {v}")
    peak, worst, rep = _peak_mm(rigid_lateral_job, v, "lateral")
    check(row.group(2), peak, f"study.md rigid-lateral guidance peak {v}")
    assert worst.startswith(row.group(3))
    check(row.group(4), rep["limit_mm"], "study.md lateral limit")
    check(row.group(5), rep["margin_percent"], f"study.md rigid-lateral guidance margin {v}")
    assert (row.group(6) == "yes") == _speed(rigid_lateral_job, v)["clearance"]["any_contact"]
