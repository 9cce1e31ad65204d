"""Reading and writing rig logs (format ``hldesign-rig-log 1``).

The format is specified in docs/rig.md ("Logs"): UTF-8 text,
``# key: value`` metadata lines, one header line with the column names
``t,zg1,zg2,zb1,zb2,F1,F2,ac`` and one comma-separated row per sample at the
constant rate ``sample_rate_hz``.  Every malformed file raises
:class:`hldesign.errors.LogFormatError` naming the file and the line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hldesign.errors import LogFormatError, OutputExistsError

__all__ = [
    "COLUMNS",
    "OPTIONAL_COLUMNS",
    "DIRECTIONS",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "RigLog",
    "read_rig_log",
    "write_rig_log",
    "check_magnitudes",
]

#: The format identifier expected in the ``format`` metadata line.
FORMAT_NAME = "hldesign-rig-log"
#: Supported format versions.
FORMAT_VERSION = "1"
#: Columns of a rig log, in file order.
COLUMNS = ("t", "zg1", "zg2", "zb1", "zb2", "F1", "F2", "ac")
#: Optional columns (the active secondary, issue 21), after :data:`COLUMNS` in file order:
#: name -> (unit, largest plausible magnitude at rig scale).  ``fa1`` / ``fa2``: the
#: actuator (voice-coil) force command of unit 1 / 2 [N]; ``ia1`` / ``ia2``: the coil
#: current command of one coil of unit 1 / 2 [A].  Logs without them stay valid.
OPTIONAL_COLUMNS = {"fa1": ("N", 2000.0), "fa2": ("N", 2000.0),
                    "ia1": ("A", 100.0), "ia2": ("A", 100.0)}
#: Allowed values of the ``direction`` metadata.
DIRECTIONS = ("vertical", "lateral")
REQUIRED_METADATA = ("format", "direction", "sample_rate_hz")
#: Minimum number of samples a log must hold to be usable.
MIN_ROWS = 10
#: Relative tolerance (fraction of one sample period) on time-stamp uniformity.
TIME_TOLERANCE = 1e-3

# Plausibility limits at rig scale (1/10 model, seed 001): platform stroke is
# +-5 mm, actuators give at most 6 x 210 N, the car body is ~10 kg.
_MAX_DISPLACEMENT_M = 0.02  # 20 mm: beyond the platform's +-5 mm workspace
_MAX_FORCE_N = 2000.0
_MAX_ACCEL = 200.0  # m/s^2, ~20 g


@dataclass
class RigLog:
    """One test run of the reduced-scale rig.

    Parameters
    ----------
    t : numpy.ndarray
        Time since the start of the run [s].
    zg1, zg2 : numpy.ndarray
        Commanded guideway irregularity under bogie 1 (front) and 2 (rear),
        scaled to the rig [m].
    zb1, zb2 : numpy.ndarray
        Measured platform (bogie) displacement [m].
    F1, F2 : numpy.ndarray
        Load-cell force of suspension unit 1 and 2 on its bogie, positive
        towards the car body [N].
    ac : numpy.ndarray
        Measured car-body acceleration at its centre [m/s^2].
    direction : str
        ``"vertical"`` or ``"lateral"``.
    sample_rate_hz : float
        Sample rate [Hz].
    metadata : dict of str to str
        Every metadata line of the file, verbatim (unknown keys kept).
    scale, speed_kmh_full_scale : float or None
        Optional length scale factor (model/full) [-] and full-scale speed
        [km/h].
    note : str
        Free text.
    path : pathlib.Path or None
        File the log was read from, if any.
    optional : dict of str to numpy.ndarray
        The :data:`OPTIONAL_COLUMNS` the log has (actuator commands [N], coil
        currents [A]); empty for a log without them.
    """

    t: np.ndarray
    zg1: np.ndarray
    zg2: np.ndarray
    zb1: np.ndarray
    zb2: np.ndarray
    F1: np.ndarray
    F2: np.ndarray
    ac: np.ndarray
    direction: str = "vertical"
    sample_rate_hz: float = 1000.0
    metadata: dict[str, str] = field(default_factory=dict)
    scale: float | None = None
    speed_kmh_full_scale: float | None = None
    note: str = ""
    path: Path | None = None
    optional: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """Number of samples (rows)."""
        return int(np.asarray(self.t).size)

    @property
    def dt(self) -> float:
        """Sample period [s]."""
        return 1.0 / float(self.sample_rate_hz)

    @property
    def duration(self) -> float:
        """Time covered by the log, ``n_samples * dt`` [s]."""
        return self.n_samples * self.dt

    @property
    def name(self) -> str:
        """File name of the log (or ``"<memory>"``)."""
        return self.path.name if self.path is not None else "<memory>"

    def column(self, name: str) -> np.ndarray:
        """Return the column ``name`` (one of :data:`COLUMNS`, or an optional one it has)."""
        if name in self.optional:
            return np.asarray(self.optional[name], dtype=float)
        if name not in COLUMNS:
            raise KeyError(name)
        return np.asarray(getattr(self, name), dtype=float)

    def as_array(self) -> np.ndarray:
        """Return the data as an ``(n_samples, 8)`` array in :data:`COLUMNS` order."""
        return np.column_stack([self.column(c) for c in COLUMNS])


def _err(path, line, msg) -> LogFormatError:
    where = f"{path}" if line is None else f"{path}, line {line}"
    return LogFormatError(f"{where}: {msg}")


def _parse_float(path, lineno, key, text) -> float:
    try:
        value = float(text)
    except ValueError:
        raise _err(path, lineno, f"metadata {key!r}: bad number {text!r}") from None
    if not math.isfinite(value):
        raise _err(path, lineno, f"metadata {key!r}: not a finite number: {text!r}")
    return value


def _read_text(path: Path) -> str:
    """The file's text, or a :class:`LogFormatError` naming why it cannot be read."""
    try:
        return path.read_text(encoding="utf-8-sig")  # a UTF-8 byte-order mark is accepted
    except FileNotFoundError:
        raise _err(path, None, "no such rig log file") from None
    except IsADirectoryError:
        raise _err(path, None, "is a directory, not a rig log file") from None
    except UnicodeDecodeError as exc:
        raise _err(path, None, f"not UTF-8 text ({exc.reason})") from None
    except OSError as exc:  # a symlink loop, no permission, an I/O error
        raise _err(path, None, f"cannot read it ({exc.strerror or exc})") from None


def _read_metadata(path, lines) -> tuple[dict, dict, int]:
    """``(metadata, line number per key, index of the first non-metadata line)``."""
    metadata: dict[str, str] = {}
    meta_lines: dict[str, int] = {}
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        raw = lines[i]
        lineno = i + 1
        i += 1
        body = raw[1:].strip() if raw.strip() else ""
        if not body:
            continue
        if ":" not in body:
            raise _err(path, lineno, f"metadata line is not 'key: value': {raw!r}")
        key, value = body.split(":", 1)
        key, value = key.strip(), value.strip()
        if not key:
            raise _err(path, lineno, f"metadata line without key: {raw!r}")
        if key in metadata:
            raise _err(path, lineno, f"duplicate metadata key {key!r}")
        metadata[key] = value
        meta_lines[key] = lineno
    return metadata, meta_lines, i


def _check_format(path, metadata, meta_lines, missing_line) -> None:
    """The format line and the required keys; ``missing_line`` is reported for a missing key."""
    if "format" not in metadata:
        raise _err(path, 1, f"missing format version line '# format: {FORMAT_NAME} 1'")
    fmt = metadata["format"].split()
    if len(fmt) != 2 or fmt[0] != FORMAT_NAME:
        raise _err(path, meta_lines["format"], f"unknown format {metadata['format']!r} "
                   f"(expected '{FORMAT_NAME} {FORMAT_VERSION}')")
    if fmt[1] != FORMAT_VERSION:
        raise _err(path, meta_lines["format"], f"unsupported format version {fmt[1]!r} "
                   f"(this reader knows version {FORMAT_VERSION})")
    for key in REQUIRED_METADATA:
        if key not in metadata:
            raise _err(path, missing_line, f"missing required metadata {key!r}")
    if metadata["direction"] not in DIRECTIONS:
        raise _err(path, meta_lines["direction"],
                   f"bad direction {metadata['direction']!r} (expected 'vertical' or 'lateral')")


def _positive_rate(path, metadata, meta_lines, key) -> float:
    """Metadata ``key`` as a rate > 0 [Hz]."""
    rate = _parse_float(path, meta_lines[key], key, metadata[key])
    if rate <= 0:
        raise _err(path, meta_lines[key], f"{key} must be > 0, got {rate}")
    return rate


def _read_numbers(path, metadata, meta_lines) -> tuple[float, float | None, float | None]:
    """``(sample rate [Hz], scale or None, full-scale speed [km/h] or None)``, checked."""
    rate = _positive_rate(path, metadata, meta_lines, "sample_rate_hz")
    if "controller_rate_hz" in metadata:
        _positive_rate(path, metadata, meta_lines, "controller_rate_hz")
    scale = None
    if "scale" in metadata:
        scale = _parse_float(path, meta_lines["scale"], "scale", metadata["scale"])
        if not 0 < scale <= 1:
            raise _err(path, meta_lines["scale"], f"scale must be in (0, 1], got {scale}")
    speed = None
    if "speed_kmh_full_scale" in metadata:
        speed = _parse_float(path, meta_lines["speed_kmh_full_scale"],
                             "speed_kmh_full_scale", metadata["speed_kmh_full_scale"])
    return rate, scale, speed


def _read_header(path, lines, i) -> list[str]:
    """The column header at line index ``i``, checked against the format's columns."""
    if i >= len(lines):
        raise _err(path, i, "missing column header line")
    header_no = i + 1
    header = [c.strip() for c in lines[i].split(",")]
    seen = set()
    for c in header:
        if c in seen:
            raise _err(path, header_no, f"duplicate column {c!r}")
        seen.add(c)
    unexpected = [c for c in header if c not in COLUMNS and c not in OPTIONAL_COLUMNS]
    if unexpected:
        raise _err(path, header_no, f"unexpected column(s) {unexpected} "
                   f"(expected {','.join(COLUMNS)})")
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise _err(path, header_no, f"missing column(s) {missing}")
    return header


def _parse_row(path, lineno, raw, header) -> list[float]:
    """One data row as finite numbers, one per header column."""
    if raw.startswith("#"):
        raise _err(path, lineno, "metadata line after the column header")
    cells = raw.split(",")
    if len(cells) != len(header):
        raise _err(path, lineno, f"expected {len(header)} cells, found {len(cells)}")
    try:
        values = [float(c) for c in cells]
    except ValueError:
        bad = next(c for c in cells if not _is_float(c))
        col = header[cells.index(bad)]
        raise _err(path, lineno, f"non-numeric cell {bad.strip()!r} in column {col!r}") \
            from None
    for c, v in zip(header, values, strict=True):
        if not math.isfinite(v):
            raise _err(path, lineno, f"non-finite value {v} in column {c!r}")
    return values


def _read_rows(path, lines, first, header, header_no) -> tuple[np.ndarray, list[int]]:
    """The data rows from line index ``first`` on, and their line numbers."""
    rows = []
    row_lines = []
    for j in range(first, len(lines)):
        if not lines[j].strip():
            continue
        rows.append(_parse_row(path, j + 1, lines[j], header))
        row_lines.append(j + 1)
    if len(rows) < MIN_ROWS:
        raise _err(path, row_lines[-1] if row_lines else header_no,
                   f"too few rows: {len(rows)} (need at least {MIN_ROWS})")
    return np.asarray(rows, dtype=float), row_lines


def _check_time_grid(path, t, rate, row_lines) -> None:
    """``t`` [s] must be uniform at ``rate`` [Hz] within :data:`TIME_TOLERANCE`."""
    dt = 1.0 / rate
    expected = t[0] + dt * np.arange(t.size)
    dev = np.abs(t - expected)
    bad = np.nonzero(dev > TIME_TOLERANCE * dt + 1e-12 * np.abs(expected))[0]
    if bad.size:
        k = int(bad[0])
        raise _err(path, row_lines[k], f"time not uniform with sample_rate_hz={rate:g}: "
                   f"t={t[k]!r}, expected {expected[k]:.9g}")


def read_rig_log(path) -> RigLog:
    """Read a rig log and check it against the format specification.

    Parameters
    ----------
    path : str or os.PathLike
        File to read.

    Returns
    -------
    RigLog
        The log, with every metadata key kept in :attr:`RigLog.metadata`.

    Raises
    ------
    hldesign.errors.LogFormatError
        For a missing or malformed file; the message names the file and line.
    """
    path = Path(path)
    lines = _read_text(path).splitlines()
    metadata, meta_lines, i = _read_metadata(path, lines)
    _check_format(path, metadata, meta_lines, i + 1 if i < len(lines) else None)
    rate, scale, speed = _read_numbers(path, metadata, meta_lines)
    header = _read_header(path, lines, i)
    header_no = i + 1
    data, row_lines = _read_rows(path, lines, i + 1, header, header_no)
    cols = {c: data[:, header.index(c)] for c in COLUMNS}
    _check_time_grid(path, cols["t"], rate, row_lines)
    _check_units(path, header_no, cols, scale)
    return RigLog(
        t=cols["t"], zg1=cols["zg1"], zg2=cols["zg2"], zb1=cols["zb1"], zb2=cols["zb2"],
        F1=cols["F1"], F2=cols["F2"], ac=cols["ac"], direction=metadata["direction"],
        sample_rate_hz=rate, metadata=metadata, scale=scale,
        speed_kmh_full_scale=speed, note=metadata.get("note", ""), path=path,
        optional=_optional_columns(path, row_lines, header, data),
    )


def _optional_columns(path, row_lines, header, data) -> dict:
    """The :data:`OPTIONAL_COLUMNS` of a log, each checked against its magnitude limit."""
    out = {}
    for name, (unit, limit) in OPTIONAL_COLUMNS.items():
        if name not in header:
            continue
        col = data[:, header.index(name)]
        k = int(np.argmax(np.abs(col)))
        if abs(col[k]) > limit:
            raise _err(path, row_lines[k], f"column {name!r} = {col[k]:g} {unit}: beyond "
                       f"{limit:g} {unit}, not plausible at rig scale")
        out[name] = col
    return out


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def check_magnitudes(log: RigLog, what: str = "log") -> None:
    """Raise :class:`LogFormatError` if ``log`` would be refused by :func:`read_rig_log`
    as having wrong units (the plausibility limits of the rig)."""
    cols = {c: log.column(c) for c in COLUMNS}
    _check_units(what, None, cols, log.scale)


def _check_units(path, header_no, cols, scale) -> None:
    """Refuse data whose magnitudes suggest wrong units."""
    at_rig = scale is None or scale <= 0.5
    if at_rig:
        for c in ("zg1", "zg2", "zb1", "zb2"):
            peak = float(np.max(np.abs(cols[c])))
            if peak > _MAX_DISPLACEMENT_M:
                raise _err(path, header_no, f"wrong units suspected in column {c!r}: peak "
                           f"{peak:g} is far beyond the rig's +-5 mm stroke if in m; "
                           "it looks like millimetres (the format wants metres)")
        for c in ("F1", "F2"):
            peak = float(np.max(np.abs(cols[c])))
            if peak > _MAX_FORCE_N:
                raise _err(path, header_no, f"wrong units suspected in column {c!r}: peak "
                           f"{peak:g} N is far beyond what the rig can exert; "
                           "it looks like mN or gram-force (the format wants N)")
    peak = float(np.max(np.abs(cols["ac"])))
    if peak > _MAX_ACCEL:
        raise _err(path, header_no, f"wrong units suspected in column 'ac': peak {peak:g} "
                   "m/s^2 is implausible; it looks like mm/s^2 (the format wants m/s^2)")


def write_rig_log(log: RigLog, path, overwrite: bool = False) -> Path:
    """Write ``log`` to ``path`` in format ``hldesign-rig-log 1``.

    Parameters
    ----------
    log : RigLog
        The log to write; its metadata are written first (``format``,
        ``direction`` and ``sample_rate_hz`` are always set from the log).
    path : str or os.PathLike
        Destination file.
    overwrite : bool, optional
        Replace an existing file; by default an existing file is an error.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    hldesign.errors.OutputExistsError
        If ``path`` exists and ``overwrite`` is false.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path}: exists; refusing to overwrite (use overwrite=True)")
    meta = {"format": f"{FORMAT_NAME} {FORMAT_VERSION}", "direction": log.direction}
    if log.scale is not None:
        meta["scale"] = f"{log.scale:g}"
    meta["sample_rate_hz"] = f"{float(log.sample_rate_hz):g}"
    if log.speed_kmh_full_scale is not None:
        meta["speed_kmh_full_scale"] = f"{log.speed_kmh_full_scale:g}"
    if log.note:
        meta["note"] = log.note
    for k, v in log.metadata.items():
        meta.setdefault(k, v)
    out = [f"# {k}: {v}" for k, v in meta.items()]
    extra = [c for c in OPTIONAL_COLUMNS if c in log.optional]
    out.append(",".join(COLUMNS + tuple(extra)))
    data = log.as_array()
    if extra:
        data = np.column_stack([data] + [log.column(c) for c in extra])
    for row in data:
        out.append(",".join(f"{v:.9g}" for v in row))
    from hldesign.atomic import write_atomic

    write_atomic(path, "\n".join(out) + "\n")  # complete at `path`, or nothing there
    return path
