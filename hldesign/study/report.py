"""Write the clearance study to a directory: NPZ results, summary.json, figures, report.md.

Every number in ``report.md`` is read from the summary dict (never typed in),
and the output directory is never overwritten silently.

``summary.json`` is byte-reproducible: two identical runs write identical
files.  What differs between runs (the date, the wall-clock timings, the host)
goes to ``provenance.json``.  The date honours ``SOURCE_DATE_EPOCH``
(https://reproducible-builds.org/specs/source-date-epoch/).
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import math
import os
import platform
import subprocess
from pathlib import Path

from hldesign import __version__
from hldesign.atomic import write_atomic
from hldesign.errors import OutputExistsError, ParameterError
from hldesign.study.figures import FIGURE_CAPTIONS, plot_study
from hldesign.study.summary import clearance_table, speed_key

__all__ = ["prepare_output_dir", "provenance", "speed_paragraph", "study_date", "verdict",
           "write_report", "write_study"]

log = logging.getLogger(__name__)


def _is_study_file(name: str) -> bool:
    if name in ("summary.json", "report.md", "provenance.json"):
        return True
    if name.startswith("result_") and name.endswith("kmh.npz"):
        return True
    stem, _, suffix = name.rpartition(".")
    return suffix in ("png", "svg", "pdf") and (stem == "gap_spectra_speeds" or any(
        name.startswith(s + "_") for s in FIGURE_CAPTIONS))


def prepare_output_dir(path, force: bool = False) -> Path:
    """Create ``path``; refuse an existing non-empty directory unless ``force``.

    With ``force`` the files an earlier study wrote there (``summary.json``,
    ``report.md``, ``result_*kmh.npz``, the study's ``*.png``) are removed first,
    so that none of them is left stale; other files are kept.

    Raises
    ------
    OutputExistsError
        ``path`` exists and is not empty (and ``force`` is false), or is a file.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputExistsError(f"{path} exists and is not a directory")
    if path.is_dir() and any(path.iterdir()):
        if not force:
            raise OutputExistsError(f"{path} exists and is not empty; use --force to replace "
                                    "its content or choose another --output-dir")
        for child in path.iterdir():
            if child.is_file() and _is_study_file(child.name):
                child.unlink()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"cannot create output directory {path}: {exc.strerror}") from exc
    return path


def _json_default(o):
    try:
        return float(o)
    except (TypeError, ValueError):
        return str(o)


def _clean(o):
    """Replace NaN/inf by None (strict JSON)."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def study_date() -> _dt.datetime:
    """The run's date: ``SOURCE_DATE_EPOCH`` if set (reproducible builds), else now (UTC)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch:
        try:
            return _dt.datetime.fromtimestamp(int(epoch), tz=_dt.UTC)
        except (ValueError, OverflowError, OSError):
            raise ParameterError(f"SOURCE_DATE_EPOCH = {epoch!r} is not a Unix time in "
                                 "seconds") from None
    return _dt.datetime.now(tz=_dt.UTC).replace(microsecond=0)


def _git_commit() -> str | None:
    """The commit of the hldesign source tree, if it is a git checkout."""
    here = Path(__file__).resolve().parent.parent  # the hldesign package
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "--short=12", "HEAD"],
                             capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--", "."],
                           capture_output=True, text=True, timeout=5, check=False)
    return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def provenance(study=None, timings: dict | None = None) -> dict:
    """What differs between identical runs: date, timings, host, commit (``provenance.json``)."""
    out = {"hldesign_version": __version__, "commit": _git_commit(),
           "date": study_date().isoformat(), "source_date_epoch":
           os.environ.get("SOURCE_DATE_EPOCH"), "python": platform.python_version(),
           "host": platform.node(), "platform": platform.platform()}
    if study is not None:
        out["crossing_runtime_s"] = {f"{v:g}": t for v, t in study.runtime_s.items()}
        out["result_created"] = {f"{v:g}": r.metadata.get("created")
                                 for v, r in study.results.items()}
    out["timings_s"] = dict(timings or {})
    return out


def verdict(summary: dict) -> str:
    """One line: does the clearance hold, and where is the worst gap (numbers from the summary)."""
    worst = max((s["clearance"]["worst_channel"] | {"speed_kmh": s["speed_kmh"]}
                 for s in summary["speeds"].values()),
                key=lambda w: w["peak"] / w["limit"])
    contact = [s["speed_kmh"] for s in summary["speeds"].values() if s["clearance"]["any_contact"]]
    head = ("CONTACT at " + ", ".join(f"{v:g}" for v in contact) + " km/h: a gap reaches its "
            "clearance" if contact else "clearance holds at every speed")
    text = (f"{head}; worst {worst['name']} {worst['peak'] * 1e3:.3f} mm of "
            f"{worst['limit'] * 1e3:g} mm at {worst['speed_kmh']:g} km/h "
            f"(margin {worst['margin_percent']:.1f} %)")
    return text + force_verdict(summary)


def _force_rows(summary: dict):
    for s in summary["speeds"].values():
        for mset, dd in (s.get("forces") or {}).get("sets", {}).items():
            for direction, d in dd.items():
                yield s["speed_kmh"], mset, direction, d


def force_verdict(summary: dict) -> str:
    """``"; magnet force ..."``: the largest force demand / capacity (empty without capacity)."""
    rows = list(_force_rows(summary))
    if not rows:
        return ""
    v, mset, direction, d = max(rows, key=lambda r: r[3]["usage"])
    over = [r for r in rows if r[3]["exceeded"]]
    head = ("magnet force demand EXCEEDS capacity" + (" (an attractive magnet would push)"
                                                      if any(r[3].get("sign_change")
                                                             for r in over) else "")
            if over else "magnet forces within capacity")
    return (f"; {head}: largest usage {d['usage']:.2f} ({mset} {direction} at {v:g} km/h, "
            f"force {d['min_N'] / 1e3:.1f}..{d['max_N'] / 1e3:.1f} kN of "
            f"{d['low_N'] / 1e3:.1f}..{d['high_N'] / 1e3:.1f} kN)")


#: A margin below this [%] (without contact) is flagged.
MARGIN_FLAG_PERCENT = 5.0
#: ISO 2631-1 Annex C: a weighted r.m.s. above 0.315 m/s^2 is "a little uncomfortable".
ISO_COMFORT_M_S2 = 0.315
#: Sperling Wz above 2.5 is worse than "good" for passenger vehicles (2.5-3: satisfactory).
SPERLING_GOOD = 2.5
#: Frame accelerations above this [m/s^2] (5 g) are stated: the magnet frames, their
#: attachments and on-board electronics must be designed for them.
FRAME_ACCELERATION_NOTE_M_S2 = 5 * 9.81
#: Force usage from this fraction up to 1 is flagged as close to capacity.
FORCE_USAGE_FLAG = 0.95


def report_flags(summary: dict) -> list[str]:
    """What an engineer should look at: small margins, ride beyond comfort thresholds, frame
    accelerations that load the structure, forces close to capacity (one line each)."""
    out = []
    for s in summary["speeds"].values():
        out += _margin_flags(s) + _comfort_flags(s) + _frame_flags(s)
    for v, mset, direction, d in _force_rows(summary):
        if FORCE_USAGE_FLAG <= d.get("usage", 0.0) < 1.0:
            out.append(f"{v:g} km/h, {mset} {direction}: magnet force usage "
                       f"{d['usage']:.2f} (close to capacity)")
    return out


def _margin_flags(s: dict) -> list[str]:
    """Gaps without contact but with a margin below :data:`MARGIN_FLAG_PERCENT`."""
    v = s["speed_kmh"]
    return [f"{v:g} km/h, {mset} {direction}: margin only {d['margin_percent']:.1f} % "
            f"({d['peak_mm']:.3f} of {d['limit_mm']:g} mm)"
            for mset, dirs in s["clearance"]["magnets"].items()
            for direction, d in dirs.items()
            if not d["contact"] and d["margin_percent"] < MARGIN_FLAG_PERCENT]


def _comfort_flags(s: dict) -> list[str]:
    """ISO 2631 a_w above :data:`ISO_COMFORT_M_S2` and Sperling Wz above
    :data:`SPERLING_GOOD` (one line each, all points together)."""
    v = s["speed_kmh"]
    iso, wz = [], []
    for point, c in s.get("comfort", {}).items():
        where = point.replace("_", " ")
        iso += [f"{where} {label} {c[key]:.3f}"
                for key, label in (("iso2631_wk_vertical_m_s2", "vertical"),
                                   ("iso2631_wd_lateral_m_s2", "lateral"))
                if c.get(key, 0.0) > ISO_COMFORT_M_S2]
        wz += [f"{where} {label} {c[key]:.2f}"
               for key, label in (("sperling_wz_vertical", "vertical"),
                                  ("sperling_wz_lateral", "lateral"))
               if c.get(key, 0.0) > SPERLING_GOOD]
    out = []
    if iso:
        out.append(f"{v:g} km/h: ISO 2631 a_w above {ISO_COMFORT_M_S2} m/s² (a little "
                   f"uncomfortable or worse) at {'; '.join(iso)} m/s²")
    if wz:
        out.append(f"{v:g} km/h: Sperling Wz above {SPERLING_GOOD} (worse than good) at "
                   f"{'; '.join(wz)}")
    return out


def _frame_flags(s: dict) -> list[str]:
    """The largest frame acceleration above :data:`FRAME_ACCELERATION_NOTE_M_S2`."""
    frames = {n: a["peak"] for n, a in s.get("accelerations", {}).items()
              if "frame" in n and a["peak"] > FRAME_ACCELERATION_NOTE_M_S2}
    if not frames:
        return []
    n, a = max(frames.items(), key=lambda kv: kv[1])
    return [f"{s['speed_kmh']:g} km/h: frame acceleration up to {a:.1f} m/s² "
            f"({a / 9.81:.1f} g, {n}): the magnet frames and their attachments must carry it"]


def force_table(summary: dict) -> list[str]:
    """Markdown lines: per speed, set and direction the force range against its capacity."""
    rows = list(_force_rows(summary))
    if not rows:
        return []
    law = next(iter(summary["speeds"].values()))["forces"].get("law")
    lines = ["## Magnet force demand", "",
             f"Capacity from the {str(law).upper()} law of the parameter set "
             "(docs/model.md, \"Magnet force capacity\"): vertical = total force, lateral = "
             "dynamic guidance force; usage >= 1 is flagged like contact.", "",
             "| speed [km/h] | set | direction | min [kN] | max [kN] | capacity [kN] | "
             "peak / capacity | usage | flag |", "|---|---|---|---|---|---|---|---|---|"]
    for v, mset, direction, d in rows:
        flag = ("sign change" if d.get("sign_change") else "EXCEEDED") if d["exceeded"] else "ok"
        lines.append(f"| {v:g} | {mset} | {direction} | {d['min_N'] / 1e3:.1f} | "
                     f"{d['max_N'] / 1e3:.1f} | {d['low_N'] / 1e3:.1f}..{d['high_N'] / 1e3:.1f} | "
                     f"{d['peak_over_capacity']:.3f} | {d['usage']:.3f} | {flag} |")
    return lines + [""]


def speed_paragraph(s: dict) -> str:
    """One paragraph stating whether the clearance holds at one speed (numbers from ``s``)."""
    holds = not s["clearance"]["any_contact"]
    body = "; ".join(_clearance_clauses(s))
    text = (f"**{s['speed_kmh']:g} km/h — clearance {'holds' if holds else 'is violated'}.** "
            + body[:1].upper() + body[1:] + ".")
    gw = s["guideway"]
    if gw.get("flexible") and "peak_deflection_m" in gw:
        text += _guideway_sentences(gw)
    return text + _comfort_sentence(s["comfort"].get("centre")) + _spectrum_sentence(s)


def _clearance_clauses(s: dict) -> list[str]:
    """Per direction, the largest gap: within the clearance, or where and how long not."""
    parts = []
    for direction, kind in (("vertical", "levitation"), ("lateral", "guidance")):
        rows = [(m, d[direction]) for m, d in s["clearance"]["magnets"].items() if direction in d]
        if not rows:
            continue
        mset, w = max(rows, key=lambda r: r[1]["peak_mm"])
        ch = s["clearance"]["channels"][w["channel"]]
        if w["contact"]:
            parts.append(
                f"the {kind} gaps do **not** stay within the {w['limit_mm']:g} mm clearance: "
                f"the {mset} gap reaches {w['peak_mm']:.3f} mm (margin "
                f"{w['margin_percent']:.1f} %), first at t = {ch['first_contact_time']:.3f} s, "
                f"for {ch['contact_duration'] * 1e3:.1f} ms in total")
        else:
            parts.append(
                f"the {kind} gaps stay within the {w['limit_mm']:g} mm clearance: the largest, "
                f"{mset}, peaks at {w['peak_mm']:.3f} mm (margin {w['margin_percent']:.1f} %)")
    return parts


def _guideway_sentences(gw: dict) -> str:
    """The flexible guideway's deflection (dynamic amplification, twist) and deck check."""
    text = (f" The guideway deflects at most {gw['peak_deflection_m'] * 1e3:.2f} mm "
            f"(span {gw['peak_span']})")
    if "dynamic_amplification" in gw:
        text += (f", {gw['dynamic_amplification']:.2f} times the static "
                 f"{gw['static_deflection_m'] * 1e3:.2f} mm under the vehicle weight")
    if "speed_parameter_alpha" in gw:
        text += f" (speed parameter α = v/(2 f1 L) = {gw['speed_parameter_alpha']:.2f})"
    if "peak_lateral_deflection_m" in gw:
        text += (f"; laterally at most {gw['peak_lateral_deflection_m'] * 1e3:.2f} mm, "
                 f"twisting at most {gw.get('peak_twist_rad', 0.0) * 1e3:.3f} mrad")
    text += "."
    deck = gw.get("deck_acceleration") or {}
    if deck.get("peak_vertical_m_s2") is not None:
        lat = deck.get("peak_lateral_m_s2")
        text += (f" Peak deck acceleration {deck['peak_vertical_m_s2']:.2f} m/s² vertical"
                 + ("" if lat is None else f" ({lat:.2f} m/s² lateral)")
                 + f", limit {deck['limit_m_s2']:g} m/s² (EN 1990 A2.4.4.2.1): "
                 + ("**exceeded**" if deck["exceeded"] else "holds") + ".")
    return text


def _comfort_sentence(c: dict | None) -> str:
    """Sperling Wz and ISO 2631-1 a_w at the car-body centre ('' without them)."""
    if not c:
        return ""
    return (f" Ride at the car-body centre: Sperling Wz {c['sperling_wz_vertical']:.2f} "
            f"vertical / {c['sperling_wz_lateral']:.2f} lateral; ISO 2631-1 "
            f"a_w = {c['iso2631_wk_vertical_m_s2']:.3f} m/s² (Wk, vertical) / "
            f"{c['iso2631_wd_lateral_m_s2']:.3f} m/s² (Wd, lateral).")


def _spectrum_sentence(s: dict) -> str:
    """The levitation-gap spectrum's first peak against the span-passing frequency."""
    pk = s["spectral_peaks"].get("gap_vertical_front_left", {}).get("peaks", [])
    if not pk:
        return ""
    p0 = pk[0]
    ref = (f", near {p0['nearest_reference']} ({p0['reference_hz']:.1f} Hz)"
           if p0["nearest_reference"] else "")
    return (f" The levitation-gap spectrum peaks at {p0['frequency_hz']:.1f} Hz{ref}; "
            f"v/L_span = {s['passing_frequencies_hz'].get('span', float('nan')):.1f} Hz.")


def write_report(summary: dict, figures: dict, out_dir, prov: dict | None = None) -> Path:
    """Write ``report.md`` (verdict, provenance, tables, flags, one paragraph per speed,
    comfort, figures, data, then the assumptions) and return its path.  ``prov`` is
    :func:`provenance` (commit and date)."""
    lines = _report_header(summary, prov or {})
    lines += ["", "## Peak gap excursions", "", clearance_table(summary, markdown=True), ""]
    lines += force_table(summary)
    flags = report_flags(summary)
    lines += ["## Flags", ""] + ([f"- {f}" for f in flags] if flags else
                                 ["None: every margin is at least 5 %, ride and forces within "
                                  "the thresholds below."]) + [""]
    lines += ["## Results per speed", ""]
    for s in summary["speeds"].values():
        lines += [speed_paragraph(s), ""]
    lines += _ride_tables(summary) + _spectral_section(summary)
    lines += _figure_section(figures, summary["options"].get("seed"))
    lines += _data_and_assumptions(summary)
    path = Path(out_dir) / "report.md"
    write_atomic(path, "\n".join(lines))
    return path


def _report_header(summary: dict, prov: dict) -> list[str]:
    """Title, verdict, version / commit / date and time steps, the study's options."""
    o = summary["options"]
    run = summary.get("run", {})
    dts = run.get("dt_s", {})
    lines = [
        "# Clearance study",
        "",
        f"**Verdict: {verdict(summary)}.**",
        "",
        f"hldesign {summary['hldesign_version']}"
        + (f" (commit {prov['commit']})" if prov.get("commit") else "")
        + (f", {prov['date'][:10]}" if prov.get("date") else "")
        + f"; integrator {run.get('integrator', o.get('integrator', '?'))}, time step "
        + ", ".join(f"{float(dt):.3g} s at {v} km/h" for v, dt in dts.items() if dt is not None)
        + ".",
        "",
        f"Parameter set `{o.get('parameters')}` ({o.get('parameter_source')}), "
        f"{o.get('guideway')} guideway, {o.get('magnets')} magnets, irregularity "
        f"`{o.get('irregularity')}` (seed {o.get('seed')}), {o.get('modes_per_span')} modes "
        "per span. Clearance limits: "
        f"{summary['limits_mm']['vertical']:g} mm vertical, "
        f"{summary['limits_mm']['lateral']:g} mm lateral. Gap excursion = change of the air "
        "gap (+ opens); margin = 100 (1 − peak/limit).",
    ]
    if o.get("overrides"):
        lines.append("")
        lines.append("Parameter overrides: " + ", ".join(
            f"`{k} = {v:g}`" for k, v in o["overrides"].items()) + ".")
    return lines


def _ride_tables(summary: dict) -> list[str]:
    """Markdown tables: peak / r.m.s. accelerations, then Sperling Wz and ISO 2631 a_w."""
    lines = ["## Accelerations and ride comfort", "",
             "| speed [km/h] | channel | peak [m/s²] | r.m.s. [m/s²] |", "|---|---|---|---|"]
    for s in summary["speeds"].values():
        for n, a in s["accelerations"].items():
            lines.append(f"| {s['speed_kmh']:g} | {n} | {a['peak']:.3f} | {a['rms']:.3f} |")
    lines += ["", "| speed [km/h] | point | Wz vert. | Wz lat. | a_w Wk [m/s²] | a_w Wd [m/s²] |",
              "|---|---|---|---|---|---|"]
    for s in summary["speeds"].values():
        for pnt, c in s["comfort"].items():
            lines.append(f"| {s['speed_kmh']:g} | {pnt} | {c['sperling_wz_vertical']:.2f} | "
                         f"{c['sperling_wz_lateral']:.2f} | {c['iso2631_wk_vertical_m_s2']:.3f} | "
                         f"{c['iso2631_wd_lateral_m_s2']:.3f} |")
    return lines


def _spectral_section(summary: dict) -> list[str]:
    """The dominant spectral peaks per channel, then vehicle modes and span frequencies."""
    lines = ["", "## Dominant spectral peaks", "",
             "| speed [km/h] | channel | peaks [Hz] (nearest physical frequency) |",
             "|---|---|---|"]
    for s in summary["speeds"].values():
        for n, d in s["spectral_peaks"].items():
            cells = ", ".join(
                f"{p['frequency_hz']:.1f}" + (f" ({p['nearest_reference']})"
                                              if p["nearest_reference"] else "")
                for p in d["peaks"])
            lines.append(f"| {s['speed_kmh']:g} | {n} | {cells} |")
    if summary.get("vehicle_modes"):
        lines += ["", "Vehicle modes on a rigid guideway (equivalent linear primary): " + ", ".join(
            f"{m['frequency_hz']:.2f} Hz ({m['dof']}, ζ = {m['damping_ratio']:.2f})"
            for m in summary["vehicle_modes"]) + "."]
    if summary.get("guideway_frequencies_hz"):
        lines += ["Span bending frequencies: " + ", ".join(
            f"{f:.2f} Hz" for f in summary["guideway_frequencies_hz"]) + "."]
    return lines


def _figure_section(figures: dict, seed) -> list[str]:
    """The figures per speed with their captions, then the all-speeds comparison."""
    lines = ["", "## Figures", ""]
    for v, figs in figures.items():
        if v == "comparison":
            continue
        lines += [f"### {v:g} km/h, realisation {seed}", ""]
        for stem, path in figs.items():
            cap = FIGURE_CAPTIONS.get(stem, stem).format(v=f"{v:g} km/h, realisation {seed}")
            lines += [f"![{cap}]({Path(path).name})", "", f"*{cap}*", ""]
    if "comparison" in figures:
        lines += ["### All speeds", "", f"![gap spectra at each speed]"
                  f"({Path(figures['comparison']).name})", "",
                  "*Gap spectra at each speed: the passing-frequency peak moves with v.*", ""]
    return lines


def _data_and_assumptions(summary: dict) -> list[str]:
    """The result files, then the parameter set's assumptions the result rests on."""
    lines = []
    files = ", ".join(f"`{s['file']}`" for s in summary["speeds"].values() if "file" in s)
    if files:
        lines += ["## Data", "", f"Results (reload with `SimulationResult.load`): {files}; "
                  "evaluated numbers: `summary.json`.", ""]
    if summary.get("assumptions"):
        lines += ["## Assumptions", "",
                  "The result rests on these values, which the source left open "
                  "(from the parameter set's `[assumptions]`):", ""]
        lines += [f"- `{k}`: {str(v).strip()}" for k, v in summary["assumptions"].items()]
        lines.append("")
    return lines


def write_study(study, out_dir, force: bool = False, figures: bool = True,
                progress=None, timings: dict | None = None, figure_format: str = "png",
                dpi: float | None = None) -> dict:
    """Write a study's results, summary, provenance, figures and report to ``out_dir``.

    Parameters
    ----------
    study : ClearanceStudy
        From :func:`hldesign.study.run_clearance_study`.
    out_dir : path
        Created if missing; an existing non-empty directory is refused unless ``force``.
    force : bool
        Replace the content of a non-empty ``out_dir``.
    figures : bool
        Write the figures.
    progress : callable, optional
        ``progress(done, total, message)`` after each speed's figures.
    timings : dict, optional
        Wall-clock timings [s] recorded in ``provenance.json``.
    figure_format : {"png", "svg", "pdf"}
        Format of the figures.
    dpi : float, optional
        Raster resolution of PNG figures [dots per inch] (default 100).

    Returns
    -------
    dict
        ``{"dir", "summary", "provenance", "report", "results": {v: path},
        "figures": {...}}``.
    """
    import time

    out = prepare_output_dir(out_dir, force=force)
    t0 = time.perf_counter()
    results = {}
    for v, r in study.results.items():
        p = r.save(out / f"result_{v:g}kmh.npz")
        results[v] = p
        study.summary["speeds"][speed_key(v)]["file"] = p.name
    figs = plot_study(study, out, progress=progress, fmt=figure_format, dpi=dpi) \
        if figures else {}
    timings = dict(timings or {}) | {"write_s": time.perf_counter() - t0}
    summary_path = out / "summary.json"
    write_atomic(summary_path, json.dumps(_clean(study.summary), indent=1,
                                          default=_json_default, sort_keys=False) + "\n")
    prov = provenance(study, timings)
    prov_path = out / "provenance.json"
    write_atomic(prov_path, json.dumps(_clean(prov), indent=1, default=_json_default) + "\n")
    report = write_report(study.summary, figs, out, prov)
    log.info("study written to %s", out)
    return {"dir": out, "summary": summary_path, "provenance": prov_path, "report": report,
            "results": results, "figures": figs}
