"""Simulation results: time, named channels, and everything needed to reproduce them."""

from __future__ import annotations

import csv
import json
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hldesign.errors import HLDesignError, OutputExistsError

__all__ = ["SimulationResult"]

#: Per-span arrays a result may hold (saved and loaded under these names).
_SPAN_ARRAYS = ("span_midspan_deflection", "span_peak_deflection", "span_midspan_lateral",
                "span_peak_lateral", "span_midspan_twist", "span_peak_twist",
                "span_peak_acceleration", "span_peak_lateral_acceleration")


@dataclass(repr=False)
class SimulationResult:
    """The outcome of :func:`hldesign.simulation.simulate`.

    Attributes
    ----------
    t : numpy.ndarray
        Output times [s].
    channels : dict[str, numpy.ndarray]
        Named outputs (gaps [m], gap rates [m/s], accelerations [m/s^2], ...).
    units : dict[str, str]
        Unit of each channel (and of each channel in ``statistics``).
    metadata : dict
        Model, options, parameter values, speed, irregularity (with its seed),
        integrator, step, package versions and creation time.
    span_midspan_deflection : numpy.ndarray or None
        ``(n_spans, n_t)`` mid-span deflection of every span [m] (positive up),
        including free vibration after the vehicle has left it; ``None`` on a
        rigid guideway or when too large to keep (see ``span_peak_deflection``).
    span_peak_deflection : numpy.ndarray or None
        Largest downward mid-span deflection of each span [m] (positive number).
    span_midspan_lateral, span_peak_lateral : numpy.ndarray or None
        As ``span_midspan_deflection`` / ``span_peak_deflection`` for the lateral
        deflection of the shear centre [m] (positive left; peak: largest
        magnitude); ``None`` on laterally rigid spans.
    span_midspan_twist, span_peak_twist : numpy.ndarray or None
        The same for the twist about x [rad] (positive: left side up).
    span_peak_acceleration, span_peak_lateral_acceleration : numpy.ndarray or None
        Peak |mid-span deck acceleration| of each span [m/s^2], vertical and
        lateral, during the passage and the free vibration after it (see
        :meth:`deck_acceleration`); ``None`` on a rigid (or laterally rigid) guideway.
    states : numpy.ndarray or None
        ``(nx, n_t)`` state history if requested (``keep_states=True``).
    state_names : list of str
        Names of the state rows.
    statistics : dict or None
        With ``record="peaks"``: ``{channel: {"max", "t_max", "min", "t_min",
        "abs_max", "t_abs_max", "mean", "rms"}}`` (channel unit, s); ``channels``
        then holds only the car-body accelerations.  ``None`` for full records.
    """

    t: np.ndarray
    channels: dict
    units: dict
    metadata: dict
    span_midspan_deflection: np.ndarray | None = None
    span_peak_deflection: np.ndarray | None = None
    states: np.ndarray | None = None
    state_names: list = field(default_factory=list)
    statistics: dict | None = None
    span_midspan_lateral: np.ndarray | None = None
    span_peak_lateral: np.ndarray | None = None
    span_midspan_twist: np.ndarray | None = None
    span_peak_twist: np.ndarray | None = None
    span_peak_acceleration: np.ndarray | None = None
    span_peak_lateral_acceleration: np.ndarray | None = None

    def peak(self, name: str) -> float:
        """Largest absolute value of a channel [its unit], from its history or statistics."""
        if name in self.channels:
            return float(np.max(np.abs(self.channels[name])))
        if self.statistics is not None and name in self.statistics:
            return self.statistics[name]["abs_max"]
        self[name]  # raises KeyError naming the channels
        raise KeyError(name)  # pragma: no cover

    def force_demand(self):
        """Magnet force demand per set against its capacity.

        Returns
        -------
        hldesign.analysis.forces.ForceReport
            Peak force / capacity per magnet set, vertical and lateral (``None``
            capacity when the parameter set has no capacity data); ``any_exceedance``
            is flagged like gap contact.
        """
        from hldesign.analysis.forces import force_report

        return force_report(self)

    def __repr__(self) -> str:
        from hldesign.simulation.views import result_repr

        return result_repr(self)

    def _repr_html_(self) -> str:
        from hldesign.simulation.views import result_html

        return result_html(self)

    def to_xarray(self):
        """The result as an :class:`xarray.Dataset` (channels over ``time`` [s], units and
        ``long_name`` in the attributes, metadata as JSON); see
        :func:`hldesign.simulation.views.result_to_xarray`."""
        from hldesign.simulation.views import result_to_xarray

        return result_to_xarray(self)

    def plot(self, channels=None, x: str = "time", ax=None):
        """Histories of ``channels`` (default: the air gaps, with their clearance lines)
        against ``x`` = ``"time"`` [s] or ``"distance"`` [m]; returns the Figure.  See
        :func:`hldesign.simulation.views.plot_result`."""
        from hldesign.simulation.views import plot_result

        return plot_result(self, channels=channels, x=x, ax=ax)

    def deck_acceleration(self):
        """Peak guideway deck acceleration per span against its limit.

        Returns
        -------
        hldesign.analysis.deck.DeckAccelerationReport
            Vertical (and lateral) peak per span [m/s^2] against
            ``design.guideway_deck_acceleration`` (default 5 m/s^2, EN 1990 A2.4.4.2.1
            for direct-fastened track).
        """
        from hldesign.analysis.deck import deck_acceleration_report

        return deck_acceleration_report(self)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.channels[name]
        except KeyError:
            raise KeyError(f"no channel {name!r}; channels: {', '.join(self.channels)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.channels

    @property
    def dt(self) -> float:
        """Output sample period [s]."""
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.0

    def select(self, prefix: str) -> dict:
        """Channels whose name starts with ``prefix``."""
        return {k: v for k, v in self.channels.items() if k.startswith(prefix)}

    # -- persistence -------------------------------------------------------------
    def save(self, path, overwrite: bool = False) -> Path:
        """Write an ``.npz`` file (channels, arrays, and metadata as JSON).

        Parameters
        ----------
        path : str or os.PathLike
            File to write.
        overwrite : bool
            Replace an existing file (refused by default).

        Returns
        -------
        pathlib.Path
            The file written.

        Raises
        ------
        OutputExistsError
            If ``path`` exists and ``overwrite`` is false.
        OutputWriteError
            The write failed (e.g. a full disk); nothing is left at ``path``.
        """
        path = Path(path)
        if path.exists() and not overwrite:
            raise OutputExistsError(f"{path} exists; refusing to overwrite it (overwrite=True)")
        arrays = {f"ch:{k}": v for k, v in self.channels.items()}
        if self.span_midspan_deflection is not None:
            arrays["span_midspan_deflection"] = self.span_midspan_deflection
        for name in _SPAN_ARRAYS[1:]:
            if getattr(self, name) is not None:
                arrays[name] = getattr(self, name)
        if self.states is not None:
            arrays["states"] = self.states
        meta = {"metadata": self.metadata, "units": self.units, "state_names": self.state_names,
                "statistics": self.statistics}
        from hldesign.atomic import atomic_file

        with atomic_file(path, "wb") as fh:  # complete at `path`, or nothing there
            np.savez_compressed(fh, t=self.t, _meta=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path) -> SimulationResult:
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            An ``.npz`` file from :meth:`save`.

        Returns
        -------
        SimulationResult

        Raises
        ------
        HLDesignError
            If the file is missing or not an hldesign result.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["_meta"]))
                arrays = {k: data[k] for k in data.files}  # read now: a damaged member fails here
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            why = (exc.strerror or str(exc) if isinstance(exc, OSError) and exc.errno else
                   "no hldesign metadata" if isinstance(exc, KeyError) else
                   "damaged, or not an .npz archive")
            raise HLDesignError(f"{path}: not an hldesign result file ({why})") from None
        channels = {k[3:]: v for k, v in arrays.items() if k.startswith("ch:")}
        get = arrays.get
        try:
            return cls(t=arrays["t"], channels=channels, units=meta["units"],
                       metadata=meta["metadata"],
                       states=get("states"), **{k: get(k) for k in _SPAN_ARRAYS},
                       state_names=meta.get("state_names", []),
                       statistics=meta.get("statistics"))
        except (KeyError, TypeError, AttributeError) as exc:
            raise HLDesignError(f"{path}: not an hldesign result file (missing {exc})") from None

    def to_csv(self, path, channels=None, overwrite: bool = False) -> Path:
        """Write time and channels as CSV, with ``# key: value`` provenance lines.

        Parameters
        ----------
        path : str or os.PathLike
            File to write.
        channels : list of str, optional
            Channels to include (default all); the second row holds their units.
        overwrite : bool
            Replace an existing file (refused by default).

        Returns
        -------
        pathlib.Path
            The file written.
        """
        path = Path(path)
        if path.exists() and not overwrite:
            raise OutputExistsError(f"{path} exists; refusing to overwrite it (overwrite=True)")
        names = list(channels or self.channels)
        for n in names:
            self[n]
        from hldesign.atomic import atomic_file

        with atomic_file(path, "w", newline="") as fh:  # complete at `path`, or nothing
            fh.write(f"# model: {self.metadata.get('model')}\n")
            fh.write(f"# speed_m_s: {self.metadata.get('speed_m_s')}\n")
            fh.write(f"# versions: {json.dumps(self.metadata.get('versions'))}\n")
            w = csv.writer(fh)
            w.writerow(["t"] + names)
            w.writerow(["s"] + [self.units.get(n, "") for n in names])
            cols = np.column_stack([self.t] + [self.channels[n] for n in names])
            for row in cols:
                w.writerow([f"{v:.10g}" for v in row])
        return path
