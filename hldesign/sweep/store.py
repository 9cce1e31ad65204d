"""The sweep's Zarr store: one labelled record per task, committed atomically.

Layout (an xarray Dataset in a Zarr 3 group)::

    dims    speed [km/h], track, <varied parameter> [SI], realisation, magnet
    vars    every name of :data:`hldesign.sweep.task.VARIABLES`, plus
            status (int8: 0 pending, 1 done, 2 failed) and seed (realisation)
    attrs   definition (JSON), fingerprint, versions (JSON), format, created

How a record is committed.  Only the driver process writes (workers return
records).  A batch of finished records is written in two steps: first every
value array, then ``status``.  Zarr's local store replaces each chunk file
atomically (write to a temporary name, rename), so a chunk is always either
its old or its new version.  A record counts only once its ``status`` is
set, and ``status`` is set only after all its values are on disk: an
interrupt at any moment (Ctrl-C, kill -9 of the driver, a lost node) leaves
complete records and pending ones, never a partial record; the rerun
recomputes exactly the pending ones and rewrites their values.

A lock file (``.<store name>.lock`` beside the store) keeps a second driver
from creating or writing to the same store at the same time.  The marker file
``.hldesign-sweep`` inside a store says hldesign wrote it: ``force`` replaces
only such a folder, never another directory.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import shutil
import warnings
from pathlib import Path

import numpy as np

from hldesign.errors import OutputExistsError, ParameterError, ResourceLimitError
from hldesign.resources import format_bytes
from hldesign.sweep.definition import SweepDefinition
from hldesign.sweep.task import STATUS, VARIABLES

__all__ = ["SweepStore", "open_sweep", "FORMAT", "estimate_store_bytes"]

FORMAT = "hldesign-sweep/1"
DIMS = ("speed", "track", None, "realisation")   # None: the varied parameter
LOCK_NAME = ".sweep.lock"
#: File in every store hldesign creates: only such a folder may be replaced (``--force``).
MARKER_NAME = ".hldesign-sweep"
MARKER_TEXT = f"{FORMAT}: written by hldesign sweep; --force may replace this folder\n"


def _dims(definition: SweepDefinition) -> tuple[str, ...]:
    return tuple(definition.vary_dim if d is None else d for d in DIMS)


def _chunks(definition: SweepDefinition) -> tuple[int, ...]:
    ns, nt, nv, nr = definition.shape
    return (ns, 1, 1, min(nr, max(1, 8192 // ns)))


def estimate_store_bytes(definition: SweepDefinition, n_magnets: int) -> int:
    """Uncompressed size of the store's arrays [bytes]."""
    per = sum(np.dtype(dt).itemsize * (n_magnets if mag else 1)
              for mag, dt, *_ in VARIABLES.values()) + 1
    return int(definition.n_tasks * per)


def _template(definition: SweepDefinition, magnets, versions: dict):
    import dask.array as da
    import xarray as xr

    dims = _dims(definition)
    shape = definition.shape
    chunks = _chunks(definition)
    coords = {
        "speed": ("speed", np.array(definition.speeds_kmh),
                  {"units": "km/h", "long_name": "vehicle speed"}),
        "track": ("track", np.array(definition.tracks, dtype=object),
                  {"long_name": "guideway irregularity"}),
        dims[2]: (dims[2], np.array(definition.values),
                  {"parameter": definition.vary, "long_name": f"varied {definition.vary}"}),
        "realisation": ("realisation", np.arange(definition.realisations)),
        "magnet": ("magnet", np.array(magnets, dtype=object), {"long_name": "magnet set"}),
        "seed": ("realisation", np.array(definition.seeds),
                 {"long_name": "irregularity seed"}),
    }
    ds = xr.Dataset(coords={k: xr.Variable(*v) for k, v in coords.items()})
    for name, (per_magnet, dtype, unit, text) in VARIABLES.items():
        sh = shape + ((len(magnets),) if per_magnet else ())
        ch = chunks + ((len(magnets),) if per_magnet else ())
        fill = np.nan if dtype == "f8" else 0
        ds[name] = (dims + (("magnet",) if per_magnet else ()),
                    da.full(sh, fill, dtype=dtype, chunks=ch), {"units": unit,
                                                               "long_name": text})
    ds["status"] = (dims, da.zeros(shape, dtype="i1", chunks=chunks),
                    {"long_name": "task status: 0 pending, 1 done, 2 failed (solver error)",
                     "flag_values": "0 1 2", "flag_meanings": "pending done failed"})
    ds.attrs.update({
        "format": FORMAT,
        "title": f"hldesign sweep {definition.name}",
        "definition": json.dumps(definition.to_dict(), sort_keys=True),
        "fingerprint": definition.fingerprint(),
        "versions": json.dumps(versions, sort_keys=True),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "contact_rule": "a gap reaches its clearance (hldesign.analysis.check_clearance)",
    })
    return ds


class SweepStore:
    """A sweep's Zarr store opened for writing by one driver.

    Use :meth:`create_or_resume`; then :meth:`pending` lists the flat task
    indices still to run and :meth:`commit` writes finished records.
    """

    def __init__(self, path: Path, definition: SweepDefinition, magnets, lock):
        import zarr

        self.path = Path(path)
        self.definition = definition
        self.magnets = tuple(magnets)
        self._lock = lock
        self._group = zarr.open_group(str(self.path), mode="r+")
        self.shape = definition.shape

    # -- opening ---------------------------------------------------------------------
    @classmethod
    def create_or_resume(cls, path, definition: SweepDefinition, magnets, versions: dict,
                         force: bool = False) -> SweepStore:
        """Open the store at ``path`` for ``definition``, creating it if needed.

        The lock (``.<name>.lock`` beside the store) is taken before the store is
        looked at or created, so two drivers started on one new store never
        race: the second is refused with one line.  ``force`` replaces only a
        store hldesign wrote (its :data:`MARKER_NAME` file, or hldesign's
        format in ``zarr.json``), never another directory.

        Raises
        ------
        OutputExistsError
            ``path`` holds something else (a file, a folder hldesign did not
            write, or, without ``force``, another sweep).
        ParameterError
            The folder is not writable, or another sweep writes to the store.
        """
        from filelock import FileLock, Timeout

        path = Path(path)
        parent = path.parent if str(path.parent) else Path(".")
        if path.exists() and not path.is_dir():
            raise OutputExistsError(f"{path} exists and is not a sweep store (a file)")
        try:   # as the command line does: the store's folder is created
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ParameterError(f"--store {path}: cannot create folder {parent} "
                                 f"({exc.strerror or exc})") from None
        if not os.access(parent, os.W_OK):
            raise ParameterError(f"--store {path}: folder {parent} is not writable")
        lock = FileLock(str(parent / f".{path.name}.lock"), timeout=0)
        try:
            lock.acquire()
        except Timeout:
            raise ParameterError(f"another hldesign sweep is writing to {path} "
                                 f"(lock {lock.lock_file})") from None
        try:
            if path.exists():
                _check_existing(path, definition, force)
            if not (path / "zarr.json").exists():
                if path.exists():   # forced replacement of hldesign's own store (checked)
                    shutil.rmtree(path)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    _template(definition, magnets, versions).to_zarr(
                        str(path), compute=False, mode="w-", consolidated=True)
                (path / MARKER_NAME).write_text(MARKER_TEXT, encoding="utf-8")
        except BaseException:
            lock.release()
            raise
        return cls(path, definition, magnets, lock)

    def close(self) -> None:
        """Release the store's lock."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- records ---------------------------------------------------------------------
    def status(self) -> np.ndarray:
        """Status of every task, flat (C order over the four task dims)."""
        return np.asarray(self._group["status"][...]).reshape(-1)

    def pending(self) -> np.ndarray:
        """Flat indices of the tasks without a committed record."""
        return np.nonzero(self.status() == STATUS["pending"])[0]

    def commit(self, records: list[dict]) -> None:
        """Write finished records: all values first, then their status."""
        if not records:
            return
        flat = np.array([r["index"] for r in records])
        idx = np.unravel_index(flat, self.shape)
        nm = len(self.magnets)
        per_magnet_idx = tuple(np.repeat(a, nm) for a in idx) + (np.tile(np.arange(nm),
                                                                         len(records)),)
        for name, (per_magnet, dtype, *_rest) in VARIABLES.items():
            vals = np.array([r["values"][name] for r in records], dtype=dtype)
            if per_magnet:
                self._group[name].vindex[per_magnet_idx] = vals.reshape(-1)
            else:
                self._group[name].vindex[idx] = vals
        self._group["status"].vindex[idx] = np.array([r["status"] for r in records],
                                                     dtype="i1")


def written_by_hldesign(path: Path) -> bool:
    """Whether the folder ``path`` is a sweep store hldesign wrote (marker or format)."""
    if (path / MARKER_NAME).is_file():
        return True
    try:
        attrs = json.loads((path / "zarr.json").read_text()).get("attributes", {})
    except (OSError, ValueError, AttributeError):
        return False
    return isinstance(attrs, dict) and attrs.get("format") == FORMAT


def refuse_foreign(path) -> None:
    """Refuse a ``path`` that is a file or a non-empty folder hldesign did not write.

    Checked before any worker starts; ``force`` never changes the answer.

    Raises
    ------
    OutputExistsError
        ``path`` is a file, or a non-empty folder without hldesign's marker.
    """
    path = Path(path)
    if not path.exists():
        return
    if not path.is_dir():
        raise OutputExistsError(f"{path} exists and is not a sweep store (a file)")
    if not any(p.name != LOCK_NAME for p in path.iterdir()):
        return                                   # empty: created in it
    if not written_by_hldesign(path):
        raise OutputExistsError(
            f"{path} exists and is not a sweep store hldesign wrote (no {MARKER_NAME}); "
            "refusing to replace it, even with --force; choose another --store")


def _check_existing(path: Path, definition: SweepDefinition, force: bool) -> None:
    """An existing folder must be this sweep's store (or empty, or hldesign's and ``force``)."""
    if not any(p.name != LOCK_NAME for p in path.iterdir()):
        return                                   # empty: created in it
    refuse_foreign(path)
    meta = path / "zarr.json"
    if not meta.exists():       # hldesign's store, interrupted while it was created
        if force:
            return
        raise OutputExistsError(f"{path} is an incomplete sweep store; use --force to "
                                "replace it")
    try:
        attrs = json.loads(meta.read_text()).get("attributes", {})
    except (OSError, ValueError) as exc:
        if force:
            return
        raise OutputExistsError(f"{path}: unreadable store metadata ({exc}); use --force "
                                "to replace it") from None
    if attrs.get("fingerprint") == definition.fingerprint():
        return
    if force:
        shutil.rmtree(path)
        return
    try:
        old = SweepDefinition(**json.loads(attrs["definition"])).validated()
        diff = "; ".join(old.differences(definition)[:3])
    except (KeyError, TypeError, ValueError):
        diff = "definition differs"
    raise OutputExistsError(f"{path} holds a different sweep ({diff}); use another --store "
                            "or --force to replace it")


def open_sweep(path, only_done: bool = False):
    """Open a sweep store as an :class:`xarray.Dataset` (loaded into memory).

    Parameters
    ----------
    path : path
        The store.
    only_done : bool
        Mask records that are not done (pending or failed) with NaN / False.

    Raises
    ------
    ParameterError
        ``path`` is not a sweep store.
    """
    import xarray as xr

    path = Path(path)
    if not (path / "zarr.json").exists():
        raise ParameterError(f"{path} is not a sweep store (no zarr.json)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(str(path), consolidated=False).load()
    if ds.attrs.get("format") != FORMAT:
        raise ParameterError(f"{path} is not an hldesign sweep store")
    if only_done:
        done = ds["status"] == STATUS["done"]
        for name in VARIABLES:
            ds[name] = ds[name].where(done, False if ds[name].dtype == bool else np.nan)
    return ds


def check_disk(path: Path, estimate: int) -> None:
    """Refuse a store larger than 90 % of the free space of its folder."""
    parent = Path(path).resolve().parent
    try:
        free = shutil.disk_usage(parent).free
    except OSError:
        return
    if math.isfinite(estimate) and estimate > 0.9 * free:
        raise ResourceLimitError(f"the sweep store needs ~{format_bytes(estimate)}, more than "
                                 f"the free space {format_bytes(free)} in {parent}; fewer "
                                 "tasks or another --store")


def export_netcdf(ds, path) -> Path:
    """Write a sweep Dataset to a netCDF file (written under a temporary name, then renamed).

    Uses the engine xarray finds (netCDF4 / h5netcdf, else scipy's netCDF3, in
    which booleans are stored as int8 flagged ``dtype: bool`` and int64 as int32).
    """
    path = Path(path)
    out = ds.copy()
    for name in list(out.coords) + list(out.data_vars):
        if out[name].dtype.kind in ("T", "U", "O"):
            out[name] = out[name].astype(object) if name not in out.dims else out[name]
            if name in out.dims:
                out = out.assign_coords({name: np.array([str(v) for v in out[name].values],
                                                        dtype=object)})
    tmp = path.with_name(f".{path.name}.partial")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out.to_netcdf(tmp)
        os.replace(tmp, path)
    except (OSError, ValueError, TypeError) as exc:
        tmp.unlink(missing_ok=True)
        raise ParameterError(f"--netcdf {path}: cannot write it ({exc})") from None
    return path
