"""Span deflections from a run: mid-span histories and peaks, fed chunk by chunk.

The beam window holds the spans under the loads; a span that leaves the window
(after a step with ``shift = 1``) vibrates freely, in closed form, from the
modal state the integrator dropped.  :class:`SpanTracker` collects the mid-span
deflection of every real span (optionally the whole ``(n_spans, n_t)``
history) and its largest downward value including the free vibration, from
consecutive pieces of a run, so a long run never needs its whole history.
:class:`LaneSpanTrackers` does the same for the lanes of a batch
(:mod:`hldesign.simulation.batch`) together, with the numbers of each lane alone.
"""

from __future__ import annotations

import math

import numpy as np

from hldesign._cache import registered, trim
from hldesign.model.guideway import (
    BEARING_FIELDS,
    DECK_ACCELERATION_FAMILIES,
    bearing_coordinates,
    family_frequencies,
    midspan_factor,
)

__all__ = ["SpanTracker", "BearingSpanTracker", "SpanTrackers", "LaneSpanTrackers",
           "MAX_SPAN_MATRIX",
           "MIDSPAN_PREFIX", "ACCELERATION_KEYS", "acceleration_key", "acceleration_outputs"]

#: Prefix of the per-slot mid-span outputs of each mode family.
MIDSPAN_PREFIX = {"vertical": "deflection_midspan_slot",
                  "lateral": "deflection_lateral_midspan_slot",
                  "torsion": "twist_midspan_slot"}

#: ``{tracker key: output prefix}`` of the per-slot mid-span deck accelerations [m/s^2].
ACCELERATION_KEYS = {f"{fam}_acceleration": prefix
                     for fam, prefix in DECK_ACCELERATION_FAMILIES.items()}


def acceleration_key(family: str) -> str:
    """Key of the deck-acceleration tracker of mode family ``family`` (``"vertical"``, ..)."""
    return f"{family}_acceleration"


#: Keep the full span deflection matrix only up to this many numbers.
MAX_SPAN_MATRIX = 20_000_000
#: Largest free-vibration table (numbers) kept between runs in :data:`_TABLES`.
_MAX_TABLE = 2_000_000
#: ``(omega, zeta, dt) -> (env cos, env sin)`` history tables of the last two guideways
#: (one per mode family: vertical, lateral, torsion).
_TABLES: dict = registered("simulation.spans._TABLES")
#: ``(omega, zeta, dt) -> (env, cos, sin)`` on the free-vibration peak search times.
_PEAK_TABLES: dict = registered("simulation.spans._PEAK_TABLES")


class SpanTracker:
    """Mid-span deflections of every span of a run.

    Parameters
    ----------
    model : Model
        A model with a flexible guideway (``model.beam``).
    p : numpy.ndarray
        Parameter vector of the run.
    dt : float
        Step [s].
    n_t : int
        Number of output times of the whole run.
    keep_full : bool
        Keep the ``(n_spans, n_t)`` history (else only the peaks).
    family : {"vertical", "lateral", "torsion"}, optional
        Mode family whose mid-span value is tracked: vertical deflection [m]
        (default, or the first family of a beam without vertical modes), lateral
        deflection [m] or twist [rad].
    absolute : bool, optional
        Peak of the absolute value (default for the lateral and torsion
        families, and for accelerations) instead of the largest downward
        (negative) value (default for the vertical deflection); :meth:`finish`
        returns it as a positive number.
    quantity : {"deflection", "acceleration"}, optional
        What is tracked: the mid-span deflection (default) or the mid-span deck
        acceleration [m/s^2] (fed as the model's ``acceleration_*midspan_slot<s>``
        outputs; after the loads have left, the free vibration's acceleration).
    """

    def __init__(self, model, p, dt: float, n_t: int, keep_full: bool,
                 family: str | None = None, absolute: bool | None = None,
                 quantity: str = "deflection") -> None:
        beam = model.beam
        if family is None:
            family = "vertical" if "vertical" in beam.families else beam.families[0]
        if quantity not in ("deflection", "acceleration"):
            raise ValueError(f"quantity = {quantity!r}: 'deflection' or 'acceleration'")
        self.family, self.quantity = family, quantity
        if absolute is None:
            absolute = family != "vertical" or quantity == "acceleration"
        self.absolute = bool(absolute)
        self.model, self.beam, self.dt, self.n_t = model, beam, float(dt), int(n_t)
        val = dict(zip(model.parameter_names, p))
        self.cols = beam.columns(family)
        if self.cols.size == 0:
            raise ValueError(f"model {model.name!r} has no {family} span modes")
        n_fam = int(self.cols.size)
        self.omega = np.array(family_frequencies(family, beam.span_length, val.__getitem__,
                                                 n_fam))
        self.zeta = val["guideway.damping_ratio"]
        self.factors = np.array([midspan_factor(k + 1) for k in range(n_fam)])
        self.n_spans = beam.span_count
        self.full = np.zeros((self.n_spans, self.n_t)) if keep_full else None
        self.peak = np.zeros(self.n_spans)
        self.wd = self.omega * math.sqrt(1 - self.zeta**2)
        # the free-vibration peak is searched over 1.5 periods of the first mode, sampled at
        # the run's step or 40 points per period of the highest mode, whichever is coarser
        period = 2 * math.pi / self.omega[0]
        h_peak = max(self.dt, 2 * math.pi / self.omega[-1] / 40)
        self.tau_peak = h_peak * np.arange(int(1.5 * period / h_peak) + 2)
        key = (self.omega.tobytes(), float(self.zeta), self.dt)
        self._peak_trig = _PEAK_TABLES.get(key)
        if self._peak_trig is None:
            self._peak_trig = _PEAK_TABLES[key] = self._trig(self.tau_peak)
            trim(_PEAK_TABLES, 16)
        self._table = None

    def _released(self, q0, v0):
        """Initial values of the tracked quantity's free vibration from the modal state.

        A free mode obeys ``q'' + 2 zeta omega q' + omega^2 q = 0``, and so do its
        derivatives: its acceleration is the free vibration released with
        ``a0 = -omega^2 q0 - 2 zeta omega v0`` and ``a0' = -omega^2 v0 - 2 zeta omega a0``.
        """
        if self.quantity == "deflection":
            return q0, v0
        w, z = self.omega, self.zeta
        a0 = -w**2 * q0 - 2 * z * w * v0
        return a0, -w**2 * v0 - 2 * z * w * a0

    def _low(self, values):
        """What the peak is the minimum of: the values, or minus their magnitude."""
        return -np.abs(values) if self.absolute else values

    def free_vibration(self, q0, v0, tau, trig=None):
        """Mid-span deflection [m] at times ``tau`` [s] of a span released with ``(q0, v0)``.

        ``trig``: optional ``(envelope, cos, sin)`` already evaluated at ``tau``.
        """
        omega, zeta, wd = self.omega, self.zeta, self.wd
        if trig is None:
            trig = self._trig(tau)
        env, cos, sin = trig
        q = env * (q0[:, None] * cos + ((v0 + zeta * omega * q0) / wd)[:, None] * sin)
        return self.factors @ q

    def _trig(self, tau):
        omega, zeta, wd = self.omega, self.zeta, self.wd
        return (np.exp(-zeta * omega[:, None] * tau[None, :]), np.cos(wd[:, None] * tau),
                np.sin(wd[:, None] * tau))

    def _history_table(self, n: int):
        """``(env cos, env sin)`` of every mode at ``tau = 0, dt, ..`` (``>= n`` columns).

        The histories after each drop start at ``tau = 0`` on the run's step: one
        table serves every span, and runs of the same guideway and step share it
        (:data:`_TABLES`).
        """
        if self._table is None or self._table[0].shape[1] < n:
            key = (self.omega.tobytes(), float(self.zeta), self.dt)
            table = _TABLES.get(key)
            if table is None or table[0].shape[1] < n:
                env, cos, sin = self._trig(self.dt * np.arange(max(n, self.n_t)))
                table = (env * cos, env * sin)
                for a in table:
                    a.setflags(write=False)
                if table[0].size <= _MAX_TABLE:
                    _TABLES[key] = table
                    trim(_TABLES, 6)
            self._table = table
        return self._table[0][:, :n], self._table[1][:, :n]

    def _history(self, q0, v0, n: int):
        """Mid-span deflection [m] at ``tau = 0, dt, .., (n - 1) dt`` after a release."""
        ec, es = self._history_table(n)
        b = (v0 + self.zeta * self.omega * q0) / self.wd
        return (self.factors * q0) @ ec + (self.factors * b) @ es

    def add_times(self, k0: int, n0, X, mids=None) -> None:
        """Record the spans in the window at output times ``k0, k0 + 1, ...``.

        Parameters
        ----------
        k0 : int
            Index of the first output time.
        n0 : numpy.ndarray
            Window start span at those times.
        X : numpy.ndarray or None
            ``(nx, m)`` states at those times.
        mids : sequence of numpy.ndarray, optional
            Instead of ``X``: the mid-span deflection [m] of each window slot at
            those times (the model's ``deflection_midspan_slot<s>`` outputs).
        """
        beam = self.beam
        if mids is None:
            if self.quantity != "deflection":
                raise ValueError("the deck acceleration is tracked from the model's "
                                 "acceleration_*midspan_slot<s> outputs: pass them as mids")
            mids = [self.factors @ X[beam.q_index[s, self.cols], :] for s in range(beam.n_slots)]
        n0 = np.asarray(n0)
        if n0.size and np.all(n0[1:] >= n0[:-1]):  # a run: each span is one stretch of times
            self._add_stretches(k0, n0, mids)
            return
        k_idx = k0 + np.arange(mids[0].size)
        for s in range(beam.n_slots):
            span = n0 + s
            ok = (span >= 0) & (span < self.n_spans)
            if self.full is not None:
                self.full[span[ok], k_idx[ok]] = mids[s][ok]
            np.minimum.at(self.peak, span[ok], self._low(mids[s][ok]))

    def _add_stretches(self, k0: int, n0, mids) -> None:
        """:meth:`add_times` for a non-decreasing window start: slices instead of scatters."""
        cuts = np.flatnonzero(n0[1:] != n0[:-1]) + 1
        starts = np.concatenate([[0], cuts])
        ends = np.concatenate([cuts, [n0.size]])
        for s in range(self.beam.n_slots):
            mid = mids[s]
            lows = np.minimum.reduceat(self._low(mid), starts)
            for a, b, low in zip(starts.tolist(), ends.tolist(), lows.tolist()):
                j = int(n0[a]) + s
                if not 0 <= j < self.n_spans:
                    continue
                if self.full is not None:
                    self.full[j, k0 + a:k0 + b] = mid[a:b]
                if low < self.peak[j]:
                    self.peak[j] = low

    def add_steps(self, k0: int, n0, shift, D) -> None:
        """Free vibration of the spans dropped after steps ``k0, k0 + 1, ...``.

        Parameters
        ----------
        k0 : int
            Index of the first step.
        n0 : numpy.ndarray
            Window start span at the start of each step.
        shift : numpy.ndarray
            1.0 where the window moved on after the step.
        D : numpy.ndarray
            ``(2 n_coords, steps)`` modal state (all families: positions, then rates)
            of the dropped span after each step.
        """
        nc = self.beam.n_coords
        rows_q, rows_v = self.cols, nc + self.cols
        for k in np.nonzero(shift > 0.5)[0]:
            j = n0[k]
            if not (0 <= j < self.n_spans):
                continue
            start = k0 + k + 1
            # the history until the end of the run (if kept) and the peak of the free
            # vibration (its maximum comes within one period of the first mode)
            q0, v0 = self._released(D[rows_q, k], D[rows_v, k])
            if self.full is not None:
                self.full[j, start:] = self._history(q0, v0, self.n_t - start)
            self.peak[j] = min(self.peak[j], self._low(self.free_vibration(
                q0, v0, self.tau_peak, self._peak_trig)).min())

    def finish(self, n0_last: int, position_last: float, x_last):
        """Close the run: spans still in the window but left by every load vibrate on.

        Returns
        -------
        full : numpy.ndarray or None
            ``(n_spans, n_t)`` mid-span deflection [m] (positive up; lateral:
            positive left; twist [rad]) if kept.
        peak : numpy.ndarray
            Largest downward mid-span deflection of each span [m] (positive), or
            the largest magnitude (``absolute``).
        """
        beam = self.beam
        rear_end = position_last - beam.rear_extent
        for s in range(beam.n_slots):
            j = n0_last + s
            if 0 <= j < self.n_spans and (j + 1) * beam.span_length <= rear_end:
                qi = beam.q_index[s, self.cols]
                q0, v0 = self._released(x_last[qi], x_last[qi + self.model.n_q])
                w = self.free_vibration(q0, v0, self.tau_peak, self._peak_trig)
                self.peak[j] = min(self.peak[j], self._low(w).min())
        return self.full, -self.peak


class BearingSpanTracker(SpanTracker):
    """:class:`SpanTracker` of the deflection of spans on elastic bearings (one bending family).

    The vertical coordinates of a slot are the sine coefficients ``p_k`` and the support
    coordinates ``u_s``, ``u_d`` (:func:`~hldesign.model.guideway.bearing_coordinates`),
    coupled through the bending springs, so a released span does not vibrate mode by
    mode.  Its free vibration is that of the span's linear system
    ``M z'' + C z' + K z = 0`` in closed form, through the eigen-decomposition of the
    first-order matrix: mid-span ``w(tau) = Re sum_j g_j c_j exp(lambda_j tau)``, with
    ``c = V^-1 [z0; v0]`` and ``g`` the mid-span row ``sum_k sin(k pi / 2) q_k + u_s``
    times the eigenvectors.  ``family``: ``"vertical"`` (default) or ``"lateral"``.
    """

    def __init__(self, model, p, dt: float, n_t: int, keep_full: bool,
                 family: str = "vertical") -> None:
        super().__init__(model, p, dt, n_t, keep_full, family=family)
        val = dict(zip(model.parameter_names, p))
        n = self.cols.size - 2
        L = self.beam.span_length
        a, b, ms, md = bearing_coordinates(n)
        mg = val["guideway.mass_per_length"]
        omega = np.array(family_frequencies(family, L, val.__getitem__, n))
        k_b, c_b = (val[name] for name in BEARING_FIELDS[family])
        T = np.hstack([np.eye(n), -a[:, None], -b[:, None]])  # bending q = T z
        modal = 0.5 * mg * L
        K = T.T @ np.diag(modal * omega**2) @ T
        C = T.T @ np.diag(2.0 * self.zeta * omega * modal) @ T
        K[n, n] += 2.0 * k_b  # u_a^2 + u_b^2 = 2 (u_s^2 + u_d^2)
        K[n + 1, n + 1] += 2.0 * k_b
        C[n, n] += 2.0 * c_b
        C[n + 1, n + 1] += 2.0 * c_b
        minv = 1.0 / np.concatenate([np.full(n, modal), [ms * mg * L, md * mg * L]])
        A = np.block([[np.zeros((n + 2, n + 2)), np.eye(n + 2)],
                      [-minv[:, None] * K, -minv[:, None] * C]])
        lam, V = np.linalg.eig(A)
        # mid-span row on the positions: sum_k sin(k pi/2) q_k + u_s
        self.factors = np.array([midspan_factor(k + 1) for k in range(n)]) @ T
        self.factors[n] += 1.0
        self.lam, self.Vinv = lam, np.linalg.inv(V)
        self.g = self.factors @ V[:n + 2, :]
        w = np.abs(lam)
        self.omega = np.sort(w[w > 0]) if np.any(w > 0) else np.array([1.0])
        period = 2 * math.pi / self.omega[0]
        h_peak = max(self.dt, 2 * math.pi / self.omega[-1] / 40)
        self.tau_peak = h_peak * np.arange(int(1.5 * period / h_peak) + 2)
        self._peak_trig = self._exp(self.tau_peak)
        self._exp_table = None

    def _exp(self, tau):
        """``(Re, Im)`` of ``exp(lambda_j tau)`` ``(2 n, len(tau))`` (real parts kept apart:
        the products below are real matrix-vector products)."""
        e = np.exp(self.lam[:, None] * np.asarray(tau, dtype=float)[None, :])
        return np.ascontiguousarray(e.real), np.ascontiguousarray(e.imag)

    def free_vibration(self, q0, v0, tau, trig=None):
        """Mid-span deflection [m] at times ``tau`` [s] of a span released with ``(q0, v0)``.

        ``trig``: optional :meth:`_exp` of ``tau``.
        """
        w = self.g * (self.Vinv @ np.concatenate([q0, v0]))
        re, im = self._exp(tau) if trig is None else trig
        return w.real @ re - w.imag @ im

    def _history(self, q0, v0, n: int):
        """Mid-span deflection [m] at ``tau = 0, dt, .., (n - 1) dt`` after a release (one
        table of ``exp(lambda_j k dt)`` serves every span of the run)."""
        if self._exp_table is None or self._exp_table[0].shape[1] < n:
            self._exp_table = self._exp(self.dt * np.arange(max(n, self.n_t)))
        re, im = self._exp_table
        return self.free_vibration(q0, v0, None, (re[:, :n], im[:, :n]))


def acceleration_outputs(model) -> dict:
    """``{tracker key: [output name of each window slot]}`` of the model's deck accelerations.

    Only families whose every slot has its ``acceleration_*midspan_slot<s>`` output
    (a model built before these outputs existed has none).
    """
    names = set(model.output_names)
    out = {}
    for fam in model.beam.families:
        key = acceleration_key(fam)
        if key not in ACCELERATION_KEYS:
            continue
        slots = [f"{ACCELERATION_KEYS[key]}{s}" for s in range(model.beam.n_slots)]
        if all(n in names for n in slots):
            out[key] = slots
    return out


class SpanTrackers:
    """One :class:`SpanTracker` per mode family of the beam, fed together.

    Keys: the family (its mid-span deflection or twist) and, where the model has
    the outputs, ``"<family>_acceleration"`` (the mid-span deck acceleration,
    vertical and lateral).
    Spans on elastic bearings: :class:`BearingSpanTracker` for each family on them; their
    deck acceleration is an output during the passage but has no per-span peak yet (the
    free vibration of coupled span-bearing modes is not tracked for it).

    Parameters
    ----------
    model, p, dt, n_t, keep_full
        As :class:`SpanTracker` (the full history is kept for the deflections only).
    """

    def __init__(self, model, p, dt: float, n_t: int, keep_full: bool) -> None:
        self.trackers = {
            f: (BearingSpanTracker(model, p, dt, n_t, keep_full, family=f)
                if f in model.beam.bearing_families
                else SpanTracker(model, p, dt, n_t, keep_full, family=f))
            for f in model.beam.families}
        for key in acceleration_outputs(model):
            if key[:-len("_acceleration")] in model.beam.bearing_families:
                continue   # coupled span-bearing free vibration: not tracked for it
            self.trackers[key] = SpanTracker(model, p, dt, n_t, False,
                                             family=key[:-len("_acceleration")],
                                             quantity="acceleration")

    def add_times(self, k0: int, n0, X, mids=None) -> None:
        """As :meth:`SpanTracker.add_times`; ``mids``: ``{key: [slot arrays]}`` or ``None``.

        A deflection missing from ``mids`` is read from the states ``X``; the
        accelerations must be in ``mids``.
        """
        for f, tr in self.trackers.items():
            tr.add_times(k0, n0, X, None if mids is None else mids.get(f))

    def add_steps(self, k0: int, n0, shift, D) -> None:
        """As :meth:`SpanTracker.add_steps`, for every family."""
        for tr in self.trackers.values():
            tr.add_steps(k0, n0, shift, D)

    def finish(self, n0_last: int, position_last: float, x_last) -> dict:
        """``{key: (full, peak)}`` (see :meth:`SpanTracker.finish`)."""
        return {f: tr.finish(n0_last, position_last, x_last) for f, tr in self.trackers.items()}


class LaneSpanTrackers:
    """:class:`SpanTrackers` of ``lanes`` crossings that share a parameter vector and a
    window schedule (the lanes of a batch), fed together.

    Every lane's numbers are those of its own :class:`SpanTrackers` bit for bit: the
    element-wise operations are the same, the mode sums are the same BLAS
    matrix-vector products (one stacked ``matmul`` call per drop instead of one call
    per lane), the minima are exact.  Only plain :class:`SpanTracker` families
    (no elastic bearings) and a non-decreasing window start are fed this way
    (:meth:`supports`).

    Parameters
    ----------
    model, p, dt, n_t, keep_full
        As :class:`SpanTrackers` (``p``: the parameter vector every lane shares).
    lanes : int
        Number of crossings.
    """

    def __init__(self, model, p, dt: float, n_t: int, keep_full: bool, lanes: int) -> None:
        self.template = SpanTrackers(model, p, dt, n_t, False)
        self.lanes = int(lanes)
        self.full, self.peak = {}, {}
        for key, tr in self.template.trackers.items():
            keep = keep_full and tr.quantity == "deflection"
            # one array per lane (as each lane's own tracker holds it: the allocator
            # recycles arrays of this size, a single (lanes, ...) block would be new pages)
            self.full[key] = [np.zeros((tr.n_spans, n_t)) for _ in range(self.lanes)] \
                if keep else None
            self.peak[key] = np.zeros((self.lanes, tr.n_spans))

    @staticmethod
    def supports(model, n0) -> bool:
        """Whether lanes of ``model`` with window starts ``n0`` can be fed together."""
        n0 = np.asarray(n0)
        return (model.beam is not None and not model.beam.bearing_families
                and bool(n0.size) and bool(np.all(n0[1:] >= n0[:-1])))

    def add_times(self, n0, mids: dict) -> None:
        """Record every output time of the run.

        Parameters
        ----------
        n0 : numpy.ndarray
            Window start span at every output time (shared by the lanes).
        mids : dict
            ``{key: [[(n_t,) array of each lane] for each window slot]}``: the lanes'
            mid-span values [m, rad or m/s^2] of the slot (the model's per-slot outputs).
        """
        cuts = np.flatnonzero(n0[1:] != n0[:-1]) + 1
        starts = np.concatenate([[0], cuts])
        ends = np.concatenate([cuts, [n0.size]])
        first = n0[starts].tolist()
        for key, tr in self.template.trackers.items():
            full, peak = self.full[key], self.peak[key]
            for s in range(tr.beam.n_slots):
                mid = mids[key][s]
                lows = np.array([np.minimum.reduceat(tr._low(m), starts) for m in mid])
                for i, (a, b, j0) in enumerate(zip(starts.tolist(), ends.tolist(), first)):
                    j = j0 + s
                    if not 0 <= j < tr.n_spans:
                        continue
                    if full is not None:
                        for lane, f in enumerate(full):
                            f[j, a:b] = mid[lane][a:b]
                    low = lows[:, i]
                    peak[:, j] = np.where(low < peak[:, j], low, peak[:, j])

    def add_steps(self, n0, D) -> None:
        """Free vibration of the spans dropped after each step.

        Parameters
        ----------
        n0 : numpy.ndarray
            Window start span at every output time (shared by the lanes).
        D : numpy.ndarray
            ``(lanes, 2 n_coords, steps)`` dropped modal state of each lane after each
            step (as :meth:`SpanTracker.add_steps`).
        """
        moved = np.flatnonzero(n0[1:] != n0[:-1])
        for key, tr in self.template.trackers.items():
            nc = tr.beam.n_coords
            k = moved[(n0[moved] >= 0) & (n0[moved] < tr.n_spans)]
            if k.size == 0:
                continue
            q0 = np.moveaxis(D[:, tr.cols][:, :, k], 2, 0)  # (drops, lanes, modes)
            v0 = np.moveaxis(D[:, nc + tr.cols][:, :, k], 2, 0)
            q0, v0 = tr._released(q0, v0)
            self._release(key, tr, n0[k].tolist(), (k + 1).tolist(), q0, v0)

    def _release(self, key, tr, spans, starts, q0, v0, history: bool = True) -> None:
        """Spans ``spans`` (distinct) of every lane released at output times ``starts``
        with ``(q0, v0)`` (``(spans, lanes, modes)``): their histories to the end of the
        run (``history``, if kept) and their peaks."""
        full, peak = self.full[key], self.peak[key]
        b = (v0 + tr.zeta * tr.omega * q0) / tr.wd
        if history and full is not None:
            fq, fb = tr.factors * q0, tr.factors * b
            for d, (j, start) in enumerate(zip(spans, starts)):
                ec, es = tr._history_table(tr.n_t - start)
                for lane, f in enumerate(full):  # the products and sum of _history
                    row = f[j, start:]
                    np.matmul(fq[d, lane], ec, out=row)
                    row += fb[d, lane] @ es
        env, cos, sin = tr._peak_trig
        q = env * (q0[..., None] * cos + b[..., None] * sin)
        low = tr._low(tr.factors @ q).min(axis=-1).T  # (lanes, spans)
        peak[:, spans] = np.where(low < peak[:, spans], low, peak[:, spans])

    def finish(self, n0_last: int, position_last: float, x_last) -> list:
        """Close the run (:meth:`SpanTracker.finish` of every lane).

        Parameters
        ----------
        n0_last : int
            Window start span at the last time.
        position_last : float
            Car-body centre [m] at the last time.
        x_last : numpy.ndarray
            ``(nx, lanes)`` last states.

        Returns
        -------
        list of dict
            Per lane ``{key: (full, peak)}`` as :meth:`SpanTrackers.finish`.
        """
        for key, tr in self.template.trackers.items():
            beam = tr.beam
            rear_end = position_last - beam.rear_extent
            for s in range(beam.n_slots):
                j = n0_last + s
                if 0 <= j < tr.n_spans and (j + 1) * beam.span_length <= rear_end:
                    qi = beam.q_index[s, tr.cols]
                    q0, v0 = tr._released(x_last[qi].T, x_last[qi + tr.model.n_q].T)
                    self._release(key, tr, [j], [0], q0[None], v0[None], history=False)
        return [{key: (None if self.full[key] is None else self.full[key][lane],
                       -self.peak[key][lane]) for key in self.template.trackers}
                for lane in range(self.lanes)]
