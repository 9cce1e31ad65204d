"""Measured profiles: a table ``(x, z)`` read from a CSV file, interpolated linearly."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hldesign.errors import ParameterError
from hldesign.irregularity._checks import _as_float_array
from hldesign.irregularity.shapes import _PiecewiseLinear

__all__ = ["TabulatedProfile"]


_OUTSIDE_MODES = ("zero", "hold", "error")


class TabulatedProfile(_PiecewiseLinear):
    """Measured profile: linear interpolation in a table ``(x, z)``.

    Outside ``[x[0], x[-1]]`` the profile is, by ``outside``:

    * ``"zero"`` (default) -- zero deviation (the table is a local measured
      stretch of an otherwise ideal guideway; note the jump if the table does
      not end at zero);
    * ``"hold"`` -- the first/last value is held;
    * ``"error"`` -- :class:`~hldesign.errors.ParameterError` is raised.

    The slope outside the table is zero for ``"zero"`` and ``"hold"``.

    Parameters
    ----------
    x : array_like
        Strictly increasing positions [m], at least 2.
    z : array_like
        Deviations [m], same length.
    outside : {"zero", "hold", "error"}
        Behaviour outside the table.
    source : str, optional
        File the table was read from (kept in :meth:`to_dict`).

    Raises
    ------
    ParameterError
        For fewer than 2 points, unequal lengths, non-finite values or
        non-increasing ``x``.
    """

    type_name = "tabulated"

    def __init__(
        self,
        x: Sequence[float] | np.ndarray,
        z: Sequence[float] | np.ndarray,
        outside: str = "zero",
        source: str | None = None,
    ) -> None:
        xk = np.array(x, dtype=float).ravel()
        zk = np.array(z, dtype=float).ravel()
        where = f" ({source})" if source else ""
        if xk.size != zk.size:
            raise ParameterError(
                f"TabulatedProfile{where}: x and z must have equal length, "
                f"got {xk.size} and {zk.size}"
            )
        if xk.size < 2:
            raise ParameterError(f"TabulatedProfile{where}: need at least 2 points, got {xk.size}")
        if not (np.all(np.isfinite(xk)) and np.all(np.isfinite(zk))):
            raise ParameterError(f"TabulatedProfile{where}: x and z must be finite")
        bad = np.nonzero(np.diff(xk) <= 0.0)[0]
        if bad.size:
            i = int(bad[0]) + 1
            raise ParameterError(
                f"TabulatedProfile{where}: x must be strictly increasing, "
                f"x[{i}] = {xk[i]!r} after x[{i - 1}] = {xk[i - 1]!r}"
            )
        if outside not in _OUTSIDE_MODES:
            raise ParameterError(
                f"TabulatedProfile: outside must be one of {list(_OUTSIDE_MODES)}, got {outside!r}"
            )
        xk.setflags(write=False)
        zk.setflags(write=False)
        self.x = self._xk = xk
        self.z = self._zk = zk
        self.outside = outside
        self.source = source

    @classmethod
    def from_file(cls, path: str | Path, outside: str = "zero") -> TabulatedProfile:
        """Read a profile from a two-column CSV file.

        Format: one ``x, z`` pair per line (x [m], z [m]), separated by a comma
        (or whitespace); an optional header line of two non-numeric names
        (e.g. ``x,z``) before the first data row; ``#`` starts a comment (whole
        line or trailing); blank lines are ignored.

        Parameters
        ----------
        path : str or pathlib.Path
            CSV file.
        outside : {"zero", "hold", "error"}
            Behaviour outside the table, see :class:`TabulatedProfile`.

        Returns
        -------
        TabulatedProfile

        Raises
        ------
        ParameterError
            If the file cannot be read, or (naming the file and line) a row
            does not have 2 cells, a cell is not a number, a value is NaN or
            infinite, ``x`` does not strictly increase, or there are fewer than
            2 data rows.
        """
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(f"{p}: cannot read irregularity profile file: {exc}") from None
        xs: list[float] = []
        zs: list[float] = []
        x_line: list[int] = []
        header_allowed = True
        last_line = 0
        for lineno, raw in enumerate(text.splitlines(), start=1):
            last_line = lineno
            row = _csv_row(p, lineno, raw)
            if row is None:
                continue
            cells, values = row
            if header_allowed and all(v is None for v in values):
                header_allowed = False
                continue
            header_allowed = False
            xv, zv = _checked_numbers(p, lineno, cells, values)
            if xs and xv <= xs[-1]:
                raise ParameterError(
                    f"{p}, line {lineno}: x = {xv!r} m does not increase "
                    f"(previous x = {xs[-1]!r} m on line {x_line[-1]})"
                )
            xs.append(xv)
            zs.append(zv)
            x_line.append(lineno)
        if len(xs) < 2:
            raise ParameterError(
                f"{p}, line {last_line}: end of file after {len(xs)} data row(s); "
                "a profile needs at least 2"
            )
        return cls(xs, zs, outside=outside, source=str(p))

    def _check_range(self, x: np.ndarray) -> np.ndarray:
        xa = _as_float_array(x)
        if self.outside == "error" and xa.size:
            lo, hi = float(np.min(xa)), float(np.max(xa))
            if lo < self._xk[0] or hi > self._xk[-1]:
                where = f" ({self.source})" if self.source else ""
                raise ParameterError(
                    f"TabulatedProfile{where}: x in [{lo!r}, {hi!r}] m outside the table "
                    f"[{self._xk[0]!r}, {self._xk[-1]!r}] m"
                )
        return xa

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Deviation [m] at ``x`` [m], linear interpolation."""
        xa = self._check_range(x)
        if self.outside == "zero":
            return self._interp(xa, left=0.0, right=0.0)
        return self._interp(xa, left=self._zk[0], right=self._zk[-1])

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Slope [dimensionless] of the table segment containing ``x`` [m]."""
        return self._slope(self._check_range(x))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TabulatedProfile:
        """Rebuild from :meth:`to_dict`."""
        return cls(d["x"], d["z"], outside=d.get("outside", "zero"), source=d.get("source"))

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "tabulated", "x", "z", "outside", "source"}``."""
        return {
            "type": "tabulated",
            "x": self._xk.tolist(),
            "z": self._zk.tolist(),
            "outside": self.outside,
            "source": self.source,
        }

    def __repr__(self) -> str:
        src = f", source={self.source!r}" if self.source else ""
        return f"TabulatedProfile(n={self._xk.size}, outside={self.outside!r}{src})"


def _csv_row(p: Path, lineno: int, raw: str):
    """``(cells, numbers)`` of one line of a profile file (a number is None where the cell
    is not one), or None for a blank or comment line."""
    line = raw.split("#", 1)[0].strip()
    if not line:
        return None
    cells = [c.strip() for c in line.split(",")] if "," in line else line.split()
    if len(cells) != 2:
        raise ParameterError(
            f"{p}, line {lineno}: expected 2 columns (x, z), got {len(cells)}: {raw!r}"
        )
    values = []
    for cell in cells:
        try:
            values.append(float(cell))
        except ValueError:
            values.append(None)
    return cells, values


def _checked_numbers(p: Path, lineno: int, cells: list, values: list) -> list:
    """``values`` of a data row, each a finite number (else the error naming the cell)."""
    for col, (cell, v) in enumerate(zip(cells, values, strict=True), start=1):
        name = "x" if col == 1 else "z"
        if v is None:
            raise ParameterError(
                f"{p}, line {lineno}: non-numeric {name} value {cell!r} (column {col})"
            )
        if not math.isfinite(v):
            raise ParameterError(
                f"{p}, line {lineno}: {name} value {cell!r} is not finite (column {col})"
            )
    return values
