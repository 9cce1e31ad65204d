"""What a sweep runs: the grid, the model, the run options (command line or TOML file).

A sweep is the Cartesian grid

    speed [km/h] x track (irregularity name) x one varied parameter x realisation

of single crossings.  Realisation ``r`` uses the irregularity seed ``seed + r``
for every speed, track class and parameter value (common random numbers:
differences along the other axes are not blurred by different tracks).

A TOML sweep file (all keys optional except ``speeds``)::

    name = "span-length"
    parameters = "kisilowski2020"      # built-in set or a TOML parameter file
    speeds = [1000, 1500, 2000]        # km/h
    tracks = ["german-low", "fra-5"]   # german-low | german-high | fra-1..fra-6 | none
    realisations = 4                   # seeds seed, seed + 1, ...
    seed = 1
    modes = 3                          # bending modes per span
    transverse_modes = 3               # lateral / torsion modes per span (default: as
                                       # modes with the transverse fields; 0 = rigid)
    magnets = "linear"                 # linear | ems | eds (eds: the set needs [eds])
    guideway = "flexible"              # flexible | rigid
    distance = 300.0                   # m (default: the whole guideway + car body)
    dt = 1e-4                          # s (default: chosen per crossing)
    start = "track-equilibrium"        # or "ideal"
    components = 2000                  # cosines per synthesised track profile

    [vary]                             # the third axis: one parameter, its values
    "guideway.span_length" = [20.0, 25.0, 30.0]

    [set]                              # fixed parameter changes
    "guideway.span_count" = 12
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from hldesign.errors import ParameterError
from hldesign.irregularity import make_irregularity

__all__ = ["SweepDefinition", "TRACK_NAMES", "load_sweep_file", "make_irregularity",
           "DEFAULT_VARY"]


#: Track names accepted on the ``track`` axis.
TRACK_NAMES = ("german-low", "german-high", "fra-1", "fra-2", "fra-3", "fra-4", "fra-5",
               "fra-6", "none")

#: The third axis when nothing is varied: the span length at its set value.
DEFAULT_VARY = "guideway.span_length"

_KEYS = {"name", "parameters", "speeds", "tracks", "realisations", "seed", "modes",
         "transverse_modes", "magnets", "guideway", "distance", "dt", "start", "vary", "set",
         "components"}
_NAME = re.compile(r"^[a-z_]+\.[a-z0-9_]+$")
_MAX_TASKS = 100_000_000
#: Bounds of the run options (as the command line's; beyond them a crossing is not physics
#: or does not fit in memory): bending modes per span, cosines per track profile, run length.
MAX_MODES = 20
MAX_COMPONENTS = 100_000
MAX_DISTANCE_M = 1e6


@dataclass(frozen=True)
class SweepDefinition:
    """A sweep grid and how each crossing is run.

    Attributes
    ----------
    speeds_kmh : tuple of float
        Vehicle speeds [km/h].
    tracks : tuple of str
        Irregularity names (:data:`TRACK_NAMES`).
    vary : str
        Dotted parameter name of the third axis (default the span length).
    values : tuple of float or None
        Its values [SI]; ``None``: the parameter set's own value (one point).
    realisations : int
        Track realisations per grid point (seeds ``seed ... seed + realisations - 1``).
    seed : int
        First irregularity seed.
    parameters : str
        Built-in parameter-set name or TOML file.
    overrides : dict
        Fixed parameter changes ``{"section.key": value}`` [SI].
    modes : int
        Bending modes per span.
    transverse_modes : int or None
        Lateral-bending and torsion modes per span each (``transverse_modes_per_span``
        of :func:`hldesign.model.build_capsule_model`); ``None``: as many as ``modes``
        when the parameter set has the transverse guideway fields; 0: laterally rigid
        spans.
    magnets, guideway : str
        Model options of :func:`hldesign.model.build_capsule_model`.
    distance : float or None
        Run length [m]; ``None`` for the whole guideway plus the car body.
    dt : float or None
        Time step [s]; ``None`` chooses it per crossing.
    start : {"track-equilibrium", "ideal"}
        Initial state (see :func:`hldesign.study.clearance.initial_state`).
    components : int
        Cosines per synthesised irregularity profile (1 m to 300 m wavelengths).
    name : str
        Label of the sweep.
    source : str
        Where the definition came from (for error messages; not part of it).
    """

    speeds_kmh: tuple
    tracks: tuple = ("german-low",)
    vary: str = DEFAULT_VARY
    values: tuple | None = None
    realisations: int = 1
    seed: int = 1
    parameters: str = "kisilowski2020"
    overrides: dict = field(default_factory=dict)
    modes: int = 3
    transverse_modes: int | None = None
    magnets: str = "linear"
    guideway: str = "flexible"
    distance: float | None = None
    dt: float | None = None
    start: str = "track-equilibrium"
    components: int = 2000
    name: str = "sweep"
    source: str = field(default="command line", compare=False)

    # -- construction ---------------------------------------------------------------
    @classmethod
    def from_mapping(cls, raw: dict, source: str = "command line") -> SweepDefinition:
        """Definition from a TOML-shaped mapping (see the module docstring)."""
        unknown = sorted(set(raw) - _KEYS)
        if unknown:
            raise ParameterError(f"{source}: unknown key {unknown[0]!r}; allowed: "
                                 f"{', '.join(sorted(_KEYS))}")
        kw: dict = {"source": source}
        simple = {"name": "name", "parameters": "parameters", "realisations": "realisations",
                  "seed": "seed", "modes": "modes", "transverse_modes": "transverse_modes",
                  "magnets": "magnets",
                  "guideway": "guideway", "distance": "distance", "dt": "dt",
                  "start": "start", "components": "components"}
        for key, attr in simple.items():
            if key in raw:
                kw[attr] = raw[key]
        if "speeds" in raw:
            kw["speeds_kmh"] = raw["speeds"]
        else:
            raise ParameterError(f"{source}: missing key 'speeds' (km/h, a list)")
        if "tracks" in raw:
            kw["tracks"] = raw["tracks"]
        vary = raw.get("vary")
        if vary is not None:
            if not isinstance(vary, dict) or len(vary) != 1:
                raise ParameterError(f"{source}: [vary] must hold exactly one parameter "
                                     f"= [values], got {vary!r}")
            (kw["vary"], kw["values"]), = vary.items()
        if "set" in raw:
            kw["overrides"] = raw["set"]
        return cls(**kw).validated()

    def validated(self) -> SweepDefinition:
        """Return a normalised copy; raises :class:`ParameterError` naming field and value."""
        src = self.source
        speeds = _numbers(self.speeds_kmh, f"{src}: speeds", positive=True)
        if any(not 1.0 <= v <= 4000.0 for v in speeds):
            bad = next(v for v in speeds if not 1.0 <= v <= 4000.0)
            raise ParameterError(f"{src}: speeds: {bad:g} km/h is outside 1..4000 km/h")
        tracks = _strings(self.tracks, f"{src}: tracks")
        for t in tracks:
            if t not in TRACK_NAMES:
                raise ParameterError(f"{src}: tracks: unknown track {t!r}; use one of "
                                     f"{', '.join(TRACK_NAMES)}")
        if not isinstance(self.vary, str) or not _NAME.match(self.vary):
            raise ParameterError(f"{src}: vary = {self.vary!r} is not a dotted parameter "
                                 "name (section.key)")
        values = None if self.values is None else _numbers(self.values, f"{src}: vary "
                                                           f"{self.vary}")
        overrides = _overrides(self.overrides, f"{src}: set")
        if self.vary in overrides:
            raise ParameterError(f"{src}: {self.vary} is both varied and set")
        out = replace(self, speeds_kmh=speeds, tracks=tracks, values=values,
                      overrides=overrides,
                      realisations=_integer(self.realisations, f"{src}: realisations", 1,
                                            _MAX_TASKS),
                      seed=_integer(self.seed, f"{src}: seed", 0, 2**32 - 1),
                      components=_integer(self.components, f"{src}: components", 1,
                                          MAX_COMPONENTS),
                      modes=_integer(self.modes, f"{src}: modes", 1, MAX_MODES),
                      transverse_modes=None if self.transverse_modes is None else _integer(
                          self.transverse_modes, f"{src}: transverse_modes", 0, MAX_MODES),
                      magnets=_choice(self.magnets, ("linear", "ems", "eds"),
                                      f"{src}: magnets"),
                      guideway=_choice(self.guideway, ("flexible", "rigid"),
                                       f"{src}: guideway"),
                      start=_choice(self.start, ("track-equilibrium", "ideal"),
                                    f"{src}: start"),
                      distance=_optional_positive(self.distance, f"{src}: distance",
                                                  (1e-3, MAX_DISTANCE_M, "m")),
                      dt=_optional_positive(self.dt, f"{src}: dt", (1e-7, 0.1, "s")),
                      parameters=_string(self.parameters, f"{src}: parameters"),
                      name=_string(self.name, f"{src}: name"))
        if out.seed + out.realisations - 1 >= 2**32:
            raise ParameterError(f"{src}: seeds {out.seed}..{out.seed + out.realisations - 1} "
                                 f"go beyond {2**32 - 1}; use a smaller seed")
        if out.n_tasks > _MAX_TASKS:
            raise ParameterError(f"{src}: {_shown(out.n_tasks)} tasks is above {_MAX_TASKS}")
        return out

    def with_values(self, values) -> SweepDefinition:
        """Copy with the varied parameter's values filled in (from the parameter set)."""
        return replace(self, values=tuple(float(v) for v in values))

    # -- the grid -------------------------------------------------------------------
    @property
    def vary_dim(self) -> str:
        """Dimension name of the varied parameter (its key, e.g. ``span_length``)."""
        return self.vary.split(".", 1)[1]

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """``(speeds, tracks, values, realisations)``."""
        return (len(self.speeds_kmh), len(self.tracks), len(self.values or (0,)),
                self.realisations)

    @property
    def n_tasks(self) -> int:
        """Number of crossings."""
        return math.prod(self.shape)

    @property
    def seeds(self) -> tuple[int, ...]:
        """Irregularity seed of each realisation."""
        return tuple(self.seed + r for r in range(self.realisations))

    def to_dict(self) -> dict:
        """JSON/TOML-ready definition (lists, numbers, strings; ``None`` dropped)."""
        d = asdict(self)
        d.pop("source")
        d["speeds_kmh"] = list(d["speeds_kmh"])
        d["tracks"] = list(d["tracks"])
        d["values"] = None if d["values"] is None else list(d["values"])
        return {k: v for k, v in d.items() if v is not None}

    def fingerprint(self) -> str:
        """Hash of :meth:`to_dict` (a store holds one sweep)."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def differences(self, other: SweepDefinition) -> list[str]:
        """Fields in which two definitions differ, ``"field: a != b"``."""
        a, b = self.to_dict(), other.to_dict()
        return [f"{k}: {a.get(k)!r} != {b.get(k)!r}" for k in sorted(set(a) | set(b))
                if a.get(k) != b.get(k)]


def load_sweep_file(path) -> SweepDefinition:
    """Read a TOML sweep file (see the module docstring).

    Raises
    ------
    ParameterError
        Missing or unreadable file, bad TOML, unknown key, bad value (names file,
        key and value).
    """
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"sweep file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"sweep file {path}: cannot read it ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"sweep file {path}: not valid TOML ({exc})") from None
    return SweepDefinition.from_mapping(raw, source=str(path))


# -- validation helpers ---------------------------------------------------------------
def _numbers(values, where: str, positive: bool = False) -> tuple[float, ...]:
    if isinstance(values, (int, float)) and not isinstance(values, bool):
        values = [values]
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise ParameterError(f"{where} = {values!r} must be a list of numbers")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"{where}: {_shown(v)} is not a finite number")
        if positive and not v > 0:
            raise ParameterError(f"{where}: {_shown(v)} must be > 0")
        out.append(float(v))
    if not out:
        raise ParameterError(f"{where} is empty")
    if len(set(out)) != len(out):
        raise ParameterError(f"{where} = {out!r} repeats a value")
    return tuple(out)


def _strings(values, where: str) -> tuple[str, ...]:
    if isinstance(values, str):
        values = [values]
    if not hasattr(values, "__iter__"):
        raise ParameterError(f"{where} = {values!r} must be a list of names")
    out = []
    for v in values:
        if not isinstance(v, str):
            raise ParameterError(f"{where}: {v!r} is not a name")
        out.append(v.strip().lower())
    if not out:
        raise ParameterError(f"{where} is empty")
    if len(set(out)) != len(out):
        raise ParameterError(f"{where} = {out!r} repeats a name")
    return tuple(out)


def _string(value, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ParameterError(f"{where} = {value!r} must be a non-empty string")
    return value.strip()


def _shown(value) -> str:
    """A value for a message: numbers plainly, a huge integer as ``1e+170``."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**15:
        return f"{float(value):.3g}" if abs(value) < 10**308 else "a number beyond 1e308"
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)


def _integer(value, where: str, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ParameterError(f"{where} = {_shown(value)} must be an integer >= {minimum}")
    if maximum is not None and value > maximum:
        raise ParameterError(f"{where} = {_shown(value)} is above {maximum}")
    return int(value)


def _choice(value, allowed, where: str) -> str:
    if value not in allowed:
        raise ParameterError(f"{where} = {value!r} is not one of {', '.join(allowed)}")
    return value


def _optional_positive(value, where: str, bounds=None) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value > 0):
        raise ParameterError(f"{where} = {_shown(value)} must be a positive number")
    if bounds is not None and not bounds[0] <= value <= bounds[1]:
        raise ParameterError(f"{where} = {_shown(value)} is outside {bounds[0]:g}..{bounds[1]:g}"
                             f" {bounds[2]}")
    return float(value)


def _overrides(raw, where: str) -> dict:
    if not isinstance(raw, dict):
        raise ParameterError(f"{where} must be a table of parameter = value, got {raw!r}")
    out = {}
    for k, v in raw.items():
        if not isinstance(k, str) or not _NAME.match(k):
            raise ParameterError(f"{where}: {k!r} is not a dotted parameter name")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"{where}: {k} = {v!r} is not a finite number")
        out[k] = float(v)
    return dict(sorted(out.items()))
