"""Units and signs of a rig log's columns, checked against the car body's physics.

A rig log whose forces are in kN, whose acceleration is in g, or one of whose
columns has the wrong sign is read without complaint by
:func:`hldesign.rig.logs.read_rig_log` when its magnitudes are plausible, and a
fit then explains it with a wrong load-cell gain or "friction".  Two relations
that hold for *any* secondary (linear, damped, frictional, stuck) and any HIL loop
expose such columns before a fit (:func:`check_log_physics`):

* **Newton's law on the car body.**  The two units are the only forces on it, so
  ``F1 + F2 = -loadcell_gain * m_carbody * ac`` at every frequency, and in the
  bounce band also ``F_i ~ -loadcell_gain * m_carbody / 2 * ac`` per unit (the
  pitch/yaw part of ``F_i`` is small against it).  Regressing ``-(F_i)`` on
  ``m_carbody / 2 * ac`` in the frequency domain (``BAND``) gives the load-cell
  gain per unit: ~1 for a sound log (0.7-1.1 measured: the seed's load cell reads
  ~0.73), ~1e-3 for a force in kN, ~9.8 for an acceleration in g, negative for a
  flipped sign.
* **The secondary's law, for the sign.**  When Newton's law comes out negative it
  cannot tell a flipped ``ac`` from flipped forces.  The sum of the unit forces
  is ``gain (2k (z_c - z_b) + 2c (v_c - v_b))`` (pitch cancels), with ``z_c``
  from ``ac``; both sign hypotheses are fitted by linear least squares in the
  frequency domain, and only the right one gives a plausible spring (``k``
  within ``[1/5, 5]`` x design) and a damper with ``c >= 0``.

Decisions are taken only where the data are clear (|correlation| above
:data:`MIN_CORRELATION`); a log with too little motion to tell passes.
"""

from __future__ import annotations

import math

import numpy as np

from hldesign.errors import LogFormatError
from hldesign.rig.logs import RigLog

__all__ = ["BAND", "check_log_physics", "column_consistency"]

#: Frequency band of the checks [Hz] (the example input has no power below ~2.9 Hz).
BAND = (2.0, 30.0)
#: Smallest |correlation| of force and acceleration for a verdict [-].
MIN_CORRELATION = 0.5
#: Accepted range of the per-unit Newton gain ``-F_i / (m_carbody / 2 * ac)`` [-].
GAIN_RANGE = (0.2, 5.0)
#: Per-unit Newton gain that reads as a force logged in kN (true ~1e-3).
KN_RANGE = (1e-4, 1e-2)
#: Newton gain that reads as an acceleration logged in g (true ~9.81).
G_RANGE = (4.0, 25.0)
#: Credible stiffness range of the secondary, as a factor of the design value.
STIFFNESS_FACTOR = 5.0
G0 = 9.80665


def _spectra(log: RigLog, band):
    n = log.n_samples
    idx = np.arange(n)
    win = np.hanning(n)

    def sp(x):
        x = np.asarray(x, float)
        x = x - np.polyval(np.polyfit(idx, x, 1), idx)
        return np.fft.rfft(x * win)

    f = np.fft.rfftfreq(n, log.dt)
    sel = (f >= band[0]) & (f <= min(band[1], 0.45 / log.dt))
    cols = {c: sp(log.column(c))[sel] for c in ("F1", "F2", "ac", "zb1", "zb2")}
    return 2 * np.pi * f[sel], cols


def _regress(y, x):
    """Slope of ``y`` on ``x`` (complex spectra) and their correlation."""
    sxy = float(np.real(np.vdot(x, y)))
    sxx = float(np.sum(np.abs(x) ** 2))
    syy = float(np.sum(np.abs(y) ** 2))
    if not (sxx > 0 and syy > 0):
        return float("nan"), 0.0
    return sxy / sxx, sxy / math.sqrt(sxx * syy)


def _secondary_fit(F, A, Zb, om):
    """``F = 2 gain k rel + 2 gain c rel'`` with ``rel = z_c - z_b``, ``z_c = -A / om^2``.

    Returns ``(gain*k, gain*c)`` [N/m, N s/m] per unit.
    """
    rel = -A / om**2 - Zb
    X = np.column_stack([rel, 1j * om * rel])
    Xr = np.vstack([X.real, X.imag])
    y = np.r_[F.real, F.imag]
    coef = np.linalg.lstsq(Xr, y, rcond=None)[0]
    return float(coef[0]) / 2, float(coef[1]) / 2


def column_consistency(log: RigLog, m_carbody: float, k_design: float,
                       band=BAND) -> dict:
    """Physics-consistency numbers of one log (see the module docstring).

    Parameters
    ----------
    log : RigLog
    m_carbody : float
        Car-body mass [kg].
    k_design : float
        Design stiffness of one secondary unit [N/m] (only for the plausibility range).
    band : tuple of float
        Frequency band [Hz].

    Returns
    -------
    dict
        ``gain_unit`` (per unit ``F1``, ``F2``: Newton gain [-]), ``corr_unit``
        (their force/acceleration correlations [-]), ``gain`` and ``corr`` of the
        sum, and, for the two sign hypotheses, ``k_as_logged`` / ``c_as_logged``
        (forces and ``ac`` as logged) and ``k_ac_flipped`` / ``c_ac_flipped``
        [N/m, N s/m] (gain times the secondary's stiffness and damping).
    """
    om, s = _spectra(log, band)
    out: dict = {"band_hz": tuple(band), "gain_unit": {}, "corr_unit": {}}
    if om.size < 8:
        return out
    half = -0.5 * m_carbody * s["ac"]
    for c in ("F1", "F2"):
        g, r = _regress(s[c], half)
        out["gain_unit"][c], out["corr_unit"][c] = g, r
    g, r = _regress(s["F1"] + s["F2"], -m_carbody * s["ac"])
    out["gain"], out["corr"] = g, r
    Zb = 0.5 * (s["zb1"] + s["zb2"])
    Fs = s["F1"] + s["F2"]
    out["k_as_logged"], out["c_as_logged"] = _secondary_fit(Fs, s["ac"], Zb, om)
    out["k_ac_flipped"], out["c_ac_flipped"] = _secondary_fit(Fs, -s["ac"], Zb, om)
    out["k_design"] = float(k_design)
    return out


def _plausible(k: float, c: float, k_design: float) -> bool:
    return k_design / STIFFNESS_FACTOR <= k <= STIFFNESS_FACTOR * k_design and c >= 0


def check_log_physics(log: RigLog, m_carbody: float, k_design: float,
                      what: str = "identify") -> dict:
    """Refuse a log whose columns contradict the car body's physics (units or signs).

    Parameters
    ----------
    log : RigLog
    m_carbody : float
        Car-body mass [kg].
    k_design : float
        Design stiffness of one secondary unit [N/m].
    what : str
        Prefix of the error message.

    Returns
    -------
    dict
        :func:`column_consistency` of the log (for the diagnostics).

    Raises
    ------
    LogFormatError
        One line naming the file, the column, the measured ratio and the likely cause:
        a force in kN, an acceleration in g, a flipped sign of a force or of ``ac``.
    """
    r = column_consistency(log, m_carbody, k_design)
    if "gain" not in r:
        return r
    name = log.name
    gu, cu = r["gain_unit"], r["corr_unit"]
    clear = {c: abs(cu[c]) >= MIN_CORRELATION and math.isfinite(gu[c]) for c in gu}
    law = "-F/(m_carbody/2 * ac)"

    def fail(msg):
        raise LogFormatError(f"{what}: {name}: {msg}")

    kn = [c for c in ("F1", "F2") if clear[c] and KN_RANGE[0] <= abs(gu[c]) <= KN_RANGE[1]]
    if kn:
        fail(f"column{'s' if len(kn) > 1 else ''} {' and '.join(repr(c) for c in kn)} "
             f"look{'' if len(kn) > 1 else 's'} like kN: Newton's law on the car body gives "
             f"load-cell gain {law} = {gu[kn[0]]:.3g} (expected ~1); the format wants N "
             "(multiply by 1000)")
    if all(clear.values()) and all(G_RANGE[0] <= gu[c] <= G_RANGE[1] for c in gu):
        fail(f"column 'ac' looks like g: Newton's law on the car body gives load-cell gain "
             f"{law} = {r['gain']:.3g} (expected ~1, {G0:.2f} = g); the format wants m/s^2 "
             f"(multiply by {G0:g})")
    neg = [c for c in ("F1", "F2") if clear[c] and gu[c] < 0]
    if len(neg) == 1:
        c = neg[0]
        other = "F2" if c == "F1" else "F1"
        fail(f"column {c!r} has the wrong sign: Newton's law on the car body gives load-cell "
             f"gain {law} = {gu[c]:.3g} for it and {gu[other]:.3g} for {other!r}; a force "
             "is positive when it pulls the bogie towards the car body (flip the column)")
    if len(neg) == 2:
        as_logged = _plausible(-r["k_as_logged"], -r["c_as_logged"], k_design)
        ac_flip = _plausible(r["k_ac_flipped"], r["c_ac_flipped"], k_design)
        if ac_flip and not as_logged:
            fail(f"column 'ac' has the wrong sign: Newton's law on the car body gives "
                 f"load-cell gain {law} = {r['gain']:.3g} (expected ~+1), and the secondary's "
                 f"law fits the platform motion only with ac flipped (k "
                 f"{r['k_ac_flipped']:.4g} N/m; with 'F1', 'F2' flipped instead k "
                 f"{-r['k_as_logged']:.4g} N/m, c {-r['c_as_logged']:.3g} N s/m); ac is "
                 "positive along +z (+y)")
        if as_logged and not ac_flip:
            fail(f"columns 'F1' and 'F2' have the wrong sign: Newton's law on the car body "
                 f"gives load-cell gain {law} = {r['gain']:.3g} (expected ~+1), and the "
                 f"secondary's law fits the platform motion only with the forces flipped (k "
                 f"{-r['k_as_logged']:.4g} N/m); a force is positive when it pulls the bogie "
                 "towards the car body")
        fail(f"column 'ac' or columns 'F1', 'F2' have the wrong sign: Newton's law on the car "
             f"body gives load-cell gain {law} = {r['gain']:.3g} (expected ~+1); the "
             "platform motion does not tell which")
    bad = [c for c in ("F1", "F2") if clear[c] and not GAIN_RANGE[0] <= gu[c] <= GAIN_RANGE[1]]
    if bad:
        c = bad[0]
        fail(f"column {c!r} is inconsistent with Newton's law on the car body: load-cell gain "
             f"{law} = {gu[c]:.3g}, outside the credible {GAIN_RANGE[0]:g}-{GAIN_RANGE[1]:g}: "
             f"wrong units of {c!r} or 'ac', or a wrong m_carbody ({m_carbody:g} kg)")
    return r
