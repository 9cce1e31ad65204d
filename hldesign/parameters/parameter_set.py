"""Typed, validated parameter sets loaded from TOML files.

A :class:`ParameterSet` is immutable data: sections of named floats checked
against :data:`hldesign.parameters.schema.SCHEMA`, the assumptions that were
made to fill in what the source left open, and where it came from.  Built-in
sets ship in ``hldesign/parameters/data/`` and load by name::

    from hldesign.parameters import load_parameter_set
    ps = load_parameter_set("kisilowski2020")
    softer = ps.updated({"primary.vertical_stiffness": 3.0e7})
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType

from hldesign.errors import ParameterError
from hldesign.parameters.schema import (
    FIELD_GROUP_ABSENT,
    FIELD_GROUPS,
    OPTIONAL_SECTIONS,
    SCHEMA,
    FieldSpec,
)

__all__ = ["PHYSICAL_RANGES", "ParameterSet", "load_parameter_set", "builtin_parameter_sets"]

_META_SECTIONS = ("meta", "assumptions")

#: Sane bounds ``(low, high)`` by SI unit.  They are generous (a 1:100 similarity-scaled rig
#: and a 10x heavier capsule both fit) and exist to refuse values that are not physics:
#: ``1e300`` N/m, a car body of 1e-9 kg.  Such values overflow the equilibrium, give 0 Hz
#: modes or need time steps of 1e-20 s.  ``None`` leaves that side to the field's kind.
PHYSICAL_RANGES: dict[str, tuple[float | None, float | None]] = {
    "kg": (1e-6, 1e8),
    "kg m^2": (1e-12, 1e12),
    "kg/m": (1e-3, 1e7),
    "N/m": (1e-6, 1e13),
    "N s/m": (None, 1e12),
    "m": (1e-12, 1e5),  # the point-load reference model uses a 1e-9 m car body
    "m^2": (1e-8, 1e4),
    "m^4": (1e-16, 1e4),
    "Pa": (1e3, 1e13),
    "m/s^2": (0.1, 100.0),
    "Hz": (1e-3, 1e6),
    "ohm": (1e-6, 1e6),
    "1/m": (1e-3, 1e9),
    "s/m": (None, 1e6),
    "m/s": (1e-3, 1e4),
    "T": (1e-3, 20.0),
    "A": (1e-3, 1e6),
    "V": (1e-3, 1e6),
    "kg m": (1e-9, 1e8),
}

#: Bounds ``(low, high)`` of single fields that the unit's bounds do not fit (signed lengths).
FIELD_RANGES: dict[str, tuple[float, float]] = {
    "guideway.guidance_height": (-20.0, 20.0),
    # simply supported guideway spans are 10-100 m; 1 km admits any bridge span, and
    # refuses 25000 (mm typed for m: a 25 km span whose first mode is ~0 Hz)
    "guideway.span_length": (1e-12, 1000.0),
}

#: Upper bound of whole-number fields (span count, coil turns).  10 000 spans of 25 m are
#: 250 km: a 0 -> 2000 -> 0 km/h run at 0.5 g covers 63 km (2520 spans); the sliding
#: window keeps the cost of a step independent of the count.
MAX_COUNT = {"guideway.span_count": 10000, "ems.turns": 1e6}


def _num(value) -> str:
    """A number as the user wrote it, without numpy reprs (``np.float64(0.1)`` -> ``0.1``)."""
    try:
        return repr(float(value))
    except (TypeError, ValueError):
        return repr(value)


def builtin_parameter_sets() -> list[str]:
    """Return the names of the parameter sets shipped with hldesign."""
    data = resources.files("hldesign.parameters") / "data"
    return sorted(p.name[:-5] for p in data.iterdir() if p.name.endswith(".toml"))


def _check_value(where: str, dotted: str, spec: FieldSpec, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(
            f"{where}: {dotted} = {value!r} must be a number ({spec.unit}), "
            f"not {type(value).__name__}"
        )
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{where}: {dotted} = {_num(value)} must be finite")
    kind = spec.kind
    if kind == "positive" and not value > 0:
        raise ParameterError(f"{where}: {dotted} = {_num(value)} must be > 0 ({spec.description})")
    if kind == "nonnegative" and not value >= 0:
        raise ParameterError(f"{where}: {dotted} = {_num(value)} must be >= 0 ({spec.description})")
    if kind == "ratio" and not 0 <= value < 1:
        raise ParameterError(f"{where}: {dotted} = {_num(value)} must lie in [0, 1)")
    if kind == "count" and not (value >= 1 and value == int(value)):
        raise ParameterError(f"{where}: {dotted} = {_num(value)} must be a whole number >= 1")
    _check_range(where, dotted, spec, value)
    return value


def _check_range(where: str, dotted: str, spec: FieldSpec, value: float) -> None:
    """Refuse a value outside :data:`PHYSICAL_RANGES` (or :data:`MAX_COUNT`), with the reason."""
    if dotted in MAX_COUNT and value > MAX_COUNT[dotted]:
        raise ParameterError(
            f"{where}: {dotted} = {_num(value)} is above the sane bound "
            f"{_num(MAX_COUNT[dotted])} ({spec.description})")
    low, high = FIELD_RANGES.get(dotted) or PHYSICAL_RANGES.get(spec.unit, (None, None))
    if value == 0 and spec.kind == "nonnegative":
        return
    if low is not None and value < low:
        raise ParameterError(
            f"{where}: {dotted} = {_num(value)} {spec.unit} is below the sane bound "
            f"{_num(low)} {spec.unit} for {spec.description}; a value this small is not "
            "physical and would give degenerate modes or time steps")
    if high is not None and value > high:
        raise ParameterError(
            f"{where}: {dotted} = {_num(value)} {spec.unit} is above the sane bound "
            f"{_num(high)} {spec.unit} for {spec.description}; a value this large is not "
            "physical and would overflow the equilibrium or the step size")


def _validate_section(section: str, fields: Mapping, table, where: str) -> dict[str, float]:
    """The checked values of one section: a table of known keys, the required ones present."""
    if not isinstance(table, Mapping):
        raise ParameterError(f"{where}: [{section}] must be a table, not {table!r}")
    for key in table:
        if key not in fields:
            raise ParameterError(
                f"{where}: unknown key {section}.{key} = {table[key]!r}; known keys of "
                f"[{section}]: {', '.join(fields)}"
            )
    checked = {}
    for key, spec in fields.items():
        dotted = f"{section}.{key}"
        if key not in table:
            if spec.required:
                raise ParameterError(
                    f"{where}: missing key {dotted} ({spec.description}, {spec.unit})"
                )
            continue
        checked[key] = _check_value(where, dotted, spec, table[key])
    return checked


def _validate(raw: Mapping, where: str) -> dict[str, dict[str, float]]:
    if not isinstance(raw, Mapping):
        raise ParameterError(f"{where}: a parameter set must be a table of sections")
    unknown = [s for s in raw if s not in SCHEMA and s not in _META_SECTIONS]
    if unknown:
        raise ParameterError(
            f"{where}: unknown section [{unknown[0]}]; known sections: "
            + ", ".join(list(SCHEMA) + list(_META_SECTIONS))
        )
    values: dict[str, dict[str, float]] = {}
    for section, fields in SCHEMA.items():
        if section not in raw:
            if section in OPTIONAL_SECTIONS:
                continue
            raise ParameterError(f"{where}: missing section [{section}]")
        values[section] = _validate_section(section, fields, raw[section], where)
    _cross_checks(values, where)
    return values


#: A car body shorter than this is a point-like placeholder (the reference beam models):
#: the frame-position check does not apply to it [m].
POINT_BODY_M = 1e-3
#: Lowest natural frequency of a suspension stage on the mass it carries [Hz]: below it the
#: static deflection under gravity (g / omega^2) exceeds 2.5 km: the value is a typo.
MIN_SUSPENSION_HZ = 0.01


def _suspension_checks(values, where: str) -> None:
    """Refuse a secondary stiffness that cannot carry the car body (e.g. 1e-6 N/m)."""
    veh = values.get("vehicle", {})
    body = veh.get("carbody_mass")
    if body is None:
        return
    g = values.get("environment", {}).get("gravity", 9.81)
    # the secondary only: a near-zero primary (magnet) stiffness is a legitimate way to
    # decouple the vehicle from a flexible guideway in a frozen linear analysis
    for stage, mass, carries in (("secondary", body / 2, "half the car body"),):
        for direction in ("vertical", "lateral"):
            k = values.get(stage, {}).get(f"{direction}_stiffness")
            if k is None:
                continue
            omega = math.sqrt(k / mass)
            if omega / (2 * math.pi) < MIN_SUSPENSION_HZ:
                raise ParameterError(
                    f"{where}: {stage}.{direction}_stiffness = {_num(k)} N/m carrying "
                    f"{carries} ({mass:g} kg) gives a natural frequency of "
                    f"{omega / (2 * math.pi):.3g} Hz, below {MIN_SUSPENSION_HZ:g} Hz "
                    f"(static deflection {g / omega ** 2:.3g} m): not a suspension; check "
                    "the unit (N/m)")


def _cross_checks(values, where: str) -> None:
    """Consistency between fields (each alone may be valid)."""
    for what, names in FIELD_GROUPS.items():
        have = [n for n in names if n.partition(".")[2] in values.get(n.partition(".")[0], {})]
        if have and len(have) != len(names):
            missing = [n for n in names if n not in have]
            raise ParameterError(
                f"{where}: {what} needs all of {', '.join(names)}; {', '.join(missing)} "
                f"missing (give all of them, or none for {FIELD_GROUP_ABSENT[what]})")
    gw = values.get("guideway", {})
    if "lateral_bearing_stiffness" in gw and "lateral_second_moment_of_area" not in gw:
        raise ParameterError(
            f"{where}: guideway.lateral_bearing_stiffness = {gw['lateral_bearing_stiffness']!r}"
            " N/m needs the transverse [guideway] fields (lateral_second_moment_of_area, ...):"
            " laterally rigid spans have no lateral bearings")
    mag, veh = values.get("magnets", {}), values.get("vehicle", {})
    for kind in ("vertical", "lateral"):
        c, g = mag.get(f"{kind}_clearance"), mag.get(f"nominal_{kind}_gap")
        if c is not None and g is not None and c > g:
            raise ParameterError(
                f"{where}: magnets.{kind}_clearance = {c!r} m exceeds magnets.nominal_{kind}_gap"
                f" = {g!r} m: the magnet would touch before reaching its clearance limit"
            )
    eds = values.get("eds", {})
    wg, g0 = eds.get("wheel_gap"), mag.get("nominal_vertical_gap")
    if wg is not None and g0 is not None and not wg < g0:
        raise ParameterError(
            f"{where}: eds.wheel_gap = {_num(wg)} m must be smaller than "
            f"magnets.nominal_vertical_gap = {_num(g0)} m: the landing wheels would carry the "
            "capsule at its nominal gap")
    body, half = veh.get("carbody_length"), veh.get("frame_half_spacing")
    if body is not None and half is not None and body >= POINT_BODY_M and half > body / 2:
        raise ParameterError(
            f"{where}: vehicle.frame_half_spacing = {_num(half)} m puts the frames outside the "
            f"car body (vehicle.carbody_length = {_num(body)} m, so at most {_num(body / 2)} m)")
    _suspension_checks(values, where)
    length = mag.get("length")
    if length is not None and half is not None and length > 2 * half:
        raise ParameterError(
            f"{where}: magnets.length = {length!r} m is longer than the frame spacing "
            f"2 * vehicle.frame_half_spacing = {2 * half!r} m: front and rear magnets overlap"
        )


@dataclass(frozen=True)
class ParameterSet:
    """An immutable, validated set of physical parameters.

    Parameters
    ----------
    name : str
        Short name (the built-in set's name or the file stem).
    values : Mapping[str, Mapping[str, float]]
        Section → field → value, in the units of :data:`SCHEMA`.
    assumptions : Mapping[str, str]
        Dotted field name → why the value was assumed (the source left it open).
    meta : Mapping[str, str]
        Free-form provenance (title, source, notes).
    source : str
        File the set was read from, or ``"<memory>"``.

    Notes
    -----
    Use :meth:`updated` to change values; it returns a new validated set.
    """

    name: str
    values: Mapping[str, Mapping[str, float]]
    assumptions: Mapping[str, str] = field(default_factory=dict)
    meta: Mapping[str, str] = field(default_factory=dict)
    source: str = "<memory>"

    def __post_init__(self):
        checked = _validate(self.values, self.source)
        object.__setattr__(
            self, "values", MappingProxyType({s: MappingProxyType(v) for s, v in checked.items()})
        )
        object.__setattr__(self, "assumptions", MappingProxyType(dict(self.assumptions)))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    # -- construction -------------------------------------------------------
    @classmethod
    def from_dict(cls, raw: Mapping, name: str = "custom", source: str = "<memory>"):
        """Build a set from a nested mapping shaped like a parameter file."""
        raw = dict(raw)
        meta = dict(raw.pop("meta", {}) or {})
        assumptions = dict(raw.pop("assumptions", {}) or {})
        for key in assumptions:
            section, _, fld = key.partition(".")
            if section not in SCHEMA or fld not in SCHEMA[section]:
                raise ParameterError(f"{source}: [assumptions] names unknown field {key!r}")
        return cls(name=meta.get("name", name), values=raw, assumptions=assumptions,
                   meta=meta, source=source)

    @classmethod
    def from_file(cls, path) -> ParameterSet:
        """Read and validate a TOML parameter file.

        Raises
        ------
        ParameterError
            If the file is missing, is not valid TOML, or breaks the schema; the
            message names the file, the key and the value.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8-sig")  # a UTF-8 BOM is accepted
        except UnicodeDecodeError as exc:
            raise ParameterError(f"{path}: not a UTF-8 text file ({exc.reason} at byte "
                                 f"{exc.start})") from None
        except OSError as exc:
            raise ParameterError(f"{path}: cannot read parameter file ({exc.strerror})") from exc
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError(f"{path}: not valid TOML: {exc}") from exc
        return cls.from_dict(raw, name=path.stem, source=str(path))

    # -- access -------------------------------------------------------------
    def __getitem__(self, dotted: str) -> float:
        section, _, key = dotted.partition(".")
        try:
            return self.values[section][key]
        except KeyError:
            raise KeyError(f"parameter set {self.name!r} has no value {dotted!r}") from None

    def get(self, dotted: str, default=None):
        """Return the value of a dotted field name, or ``default`` if absent."""
        try:
            return self[dotted]
        except KeyError:
            return default

    def __contains__(self, dotted: str) -> bool:
        return self.get(dotted) is not None

    def has_section(self, section: str) -> bool:
        """Whether the set defines ``section``."""
        return section in self.values

    def flat(self) -> dict[str, float]:
        """Return all values as ``{"section.key": value}``."""
        return {f"{s}.{k}": v for s, t in self.values.items() for k, v in t.items()}

    def require(self, dotted: str, purpose: str) -> float:
        """Return a value that ``purpose`` needs, with a clear error if it is absent."""
        value = self.get(dotted)
        if value is None:
            raise ParameterError(
                f"{self.source}: {purpose} needs {dotted}, which parameter set "
                f"{self.name!r} does not define"
            )
        return value

    def updated(self, changes: Mapping[str, float], name: str | None = None) -> ParameterSet:
        """Return a copy with some values replaced (dotted names), validated.

        A new section (e.g. ``"ems.turns"`` on a set without EMS data) must be
        given completely.
        """
        raw = {s: dict(t) for s, t in self.values.items()}
        for dotted, value in changes.items():
            section, _, key = dotted.partition(".")
            if section not in SCHEMA or key not in SCHEMA[section]:
                raise ParameterError(f"{self.source}: unknown parameter {dotted!r} in update")
            raw.setdefault(section, {})[key] = value
        return ParameterSet(
            name=name or self.name, values=raw, assumptions=dict(self.assumptions),
            meta=dict(self.meta), source=f"{self.source} (updated)",
        )

    def to_dict(self) -> dict:
        """Return a JSON/TOML-ready nested dict (values, assumptions, meta)."""
        out = {s: dict(t) for s, t in self.values.items()}
        out["meta"] = dict(self.meta) | {"name": self.name, "source": self.source}
        out["assumptions"] = dict(self.assumptions)
        return out

    def to_toml(self) -> str:
        """Return the set as TOML text that :meth:`from_file` reads back identically.

        Written with :mod:`tomlkit`, so any string (newlines, quotes, backslashes,
        non-ASCII) is escaped correctly; every value carries a comment with its unit
        and meaning.
        """
        import tomlkit

        doc = tomlkit.document()
        doc.add(tomlkit.comment("hldesign parameter set (SI units; see "
                                "hldesign/parameters/schema.py)"))
        meta = tomlkit.table()
        for k, v in (dict(self.meta) | {"name": self.name}).items():
            meta.add(str(k), str(v))
        doc.add("meta", meta)
        for section, table in self.values.items():
            t = tomlkit.table()
            for key, value in table.items():
                spec = SCHEMA[section][key]
                item = tomlkit.integer(int(value)) if spec.kind == "count" else \
                    tomlkit.float_(repr(float(value)))
                item.comment(f"{spec.unit}, {spec.description}")
                t.add(key, item)
            doc.add(section, t)
        if self.assumptions:
            a = tomlkit.table()
            for k, v in self.assumptions.items():
                a.add(str(k), str(v))
            doc.add("assumptions", a)
        return tomlkit.dumps(doc)

    def __repr__(self) -> str:
        n = sum(len(t) for t in self.values.values())
        return (f"ParameterSet({self.name!r}, {n} values in {len(self.values)} sections: "
                f"{', '.join(self.values)}; source={self.source!r})")

    def _repr_html_(self) -> str:
        import html

        rows = []
        for section, table in self.values.items():
            rows.append(f"<tr><th colspan=3 style='text-align:left'>[{section}]</th></tr>")
            for key, value in table.items():
                mark = " (assumed)" if f"{section}.{key}" in self.assumptions else ""
                rows.append(f"<tr><td style='text-align:left'>{html.escape(key)}</td>"
                            f"<td>{value:.6g}</td><td style='text-align:left'>"
                            f"{html.escape(SCHEMA[section][key].unit)}{mark}</td></tr>")
        return (f"<b>ParameterSet {html.escape(self.name)}</b> "
                f"({html.escape(self.source)})<table>{''.join(rows)}</table>")

    def describe(self) -> str:
        """Return a human-readable table: field, value, unit, and assumption marks."""
        lines = [f"parameter set {self.name} ({self.source})"]
        for section, table in self.values.items():
            lines.append(f"[{section}]")
            for key, value in table.items():
                spec = SCHEMA[section][key]
                mark = "  (assumed)" if f"{section}.{key}" in self.assumptions else ""
                lines.append(f"  {key:<28} {value:>14.6g} {spec.unit:<8}{mark}")
        return "\n".join(lines)


def load_parameter_set(name_or_path, overrides: Mapping[str, float] | None = None):
    """Load a built-in parameter set by name, or a TOML file by path.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A built-in name (see :func:`builtin_parameter_sets`) or a file path.
    overrides : Mapping[str, float], optional
        Dotted names and values to replace after loading.

    Returns
    -------
    ParameterSet
    """
    if isinstance(name_or_path, ParameterSet):
        ps = name_or_path
    else:
        text = str(name_or_path)
        builtin = resources.files("hldesign.parameters") / "data" / f"{text}.toml"
        if not text.endswith(".toml") and builtin.is_file():
            with resources.as_file(builtin) as p:
                ps = ParameterSet.from_file(p)
            ps = ParameterSet(name=text, values=ps.values, assumptions=ps.assumptions,
                              meta=ps.meta, source=f"built-in:{text}")
        elif Path(text).exists():
            ps = ParameterSet.from_file(text)
        else:
            raise ParameterError(
                f"no parameter set {text!r}: not a file and not one of the built-in sets "
                f"({', '.join(builtin_parameter_sets())})"
            )
    if overrides:
        ps = ps.updated(overrides)
    return ps
