"""Frequency responses from track irregularities to gaps, accelerations and forces.

Irregularity inputs enter the linear model together with their rates,
``xdot = A x + B_r r + B_rd rdot``, ``y = C x + D_r r + D_rd rdot``; with
``rdot = j omega r`` the response to a harmonic irregularity is

.. math::

    H(j\\omega) = C (j\\omega I - A)^{-1} (B_r + j\\omega B_{\\dot r}) + D_r + j\\omega D_{\\dot r}

(:func:`irregularity_frequency_response`), valid for every output, also those
whose transfer function is improper (gap rates).

A single track profile ``z(x)`` reaches every magnet set: the magnet with
centre ``x_i`` ahead of the car-body centre reads the profile averaged over
its length ``l`` at ``X(t) + x_i``, ``X = v t``.  For ``z = exp(j Omega x)``,
``Omega = omega / v``, that input is
``exp(j omega t) exp(-j omega tau_i) sinc(Omega l / 2)`` with the delay
``tau_i = (x_ref - x_i) / v`` behind the foremost magnet (``x_ref``) and the
magnet-averaging factor ``sinc(u) = sin(u)/u``.
:func:`track_frequency_response` sums those contributions: the transmissibility
from the profile (referred to the foremost magnet centre) to each output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hldesign.errors import ParameterError
from hldesign.errors import plain_value as _plain
from hldesign.linear.linearize import linearize, rate_input

__all__ = [
    "FrequencyResponse",
    "irregularity_frequency_response",
    "track_frequency_response",
    "magnet_inputs",
    "bode_figure",
    "default_frequencies",
]


def default_frequencies(f_min: float = 0.1, f_max: float = 100.0, n: int = 600) -> np.ndarray:
    """Log-spaced frequencies [Hz]."""
    return np.geomspace(f_min, f_max, n)


@dataclass
class FrequencyResponse:
    """Complex frequency response data.

    Attributes
    ----------
    omega : numpy.ndarray
        Circular frequencies [rad/s], shape ``(n_w,)``.
    response : numpy.ndarray
        ``H(j omega)``, shape ``(n_outputs, n_inputs, n_w)``.
    outputs, inputs : list of str
        Signal names.
    output_units, input_units : list of str
        Their units (``H`` is in output unit per input unit).
    """

    omega: np.ndarray
    response: np.ndarray
    outputs: list
    inputs: list
    output_units: list = field(default_factory=list)
    input_units: list = field(default_factory=list)

    @property
    def frequency_hz(self) -> np.ndarray:
        """Frequencies [Hz]."""
        return self.omega / (2 * math.pi)

    @property
    def magnitude(self) -> np.ndarray:
        """``|H|`` (output unit per input unit)."""
        return np.abs(self.response)

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase [deg] along frequency."""
        return np.degrees(np.unwrap(np.angle(self.response), axis=-1))

    def __getitem__(self, key):
        """``fr[output]`` (single input) or ``fr[output, input]`` -> complex array over omega."""
        if isinstance(key, tuple):
            o, i = key
            return self.response[self.outputs.index(o), self.inputs.index(i)]
        if len(self.inputs) != 1:
            raise KeyError("several inputs: use fr[output, input]")
        return self.response[self.outputs.index(key), 0]

    def unit(self, output: str, input: str | None = None) -> str:
        """Unit of ``H`` for ``output`` (per ``input``)."""
        ou = self.output_units[self.outputs.index(output)] if self.output_units else "?"
        iu = (self.input_units[self.inputs.index(input or self.inputs[0])]
              if self.input_units else "?")
        ou = f"({ou})" if "/" in ou else ou
        return f"{ou}/{iu}"

    def to_dict(self) -> dict:
        """Plain data: frequency [Hz], magnitude and phase [deg] per output/input pair."""
        out = {"frequency_hz": self.frequency_hz.tolist(), "responses": []}
        for a, o in enumerate(self.outputs):
            for b, i in enumerate(self.inputs):
                out["responses"].append({
                    "output": o, "input": i, "unit": self.unit(o, i),
                    "magnitude": self.magnitude[a, b].tolist(),
                    "phase_deg": self.phase_deg[a, b].tolist()})
        return out


def _resolvent_response(A, Bc, Cc, Dc, omega):
    """``C (j w I - A)^-1 B(w) + D(w)`` with ``B, D`` callables of omega (or arrays)."""
    n = A.shape[0]
    eye = np.eye(n)
    out = np.empty((Cc.shape[0], Bc(0.0).shape[1], omega.size), dtype=complex)
    for k, w in enumerate(omega):
        X = np.linalg.solve(1j * w * eye - A, Bc(w))
        out[:, :, k] = Cc @ X + Dc(w)
    return out


def _units(sys, names, attr):
    units = getattr(sys, attr, None) or {}
    return [units.get(n, "?") for n in names]


def irregularity_frequency_response(sys, omega, outputs=None, inputs=None,
                                    output_units=None) -> FrequencyResponse:
    """Frequency response from irregularities ``r`` to outputs, with ``rdot = j omega r``.

    Parameters
    ----------
    sys : control.StateSpace
        From :func:`hldesign.linear.linearize` (with the ``irr_*`` inputs and their rates).
    omega : array_like
        Circular frequencies [rad/s].
    outputs : list of str, optional
        Output names (default all).
    inputs : list of str, optional
        Irregularity inputs ``irr_vertical_<set>`` / ``irr_lateral_<set>`` (default all).
    output_units : dict, optional
        ``{output: unit}`` (e.g. ``model.output_units``).

    Returns
    -------
    FrequencyResponse
        Inputs in [m].
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    ins = list(sys.input_labels)
    outs = list(sys.output_labels)
    if inputs is None:
        inputs = [n for n in ins if rate_input(n) in ins]
    inputs = [inputs] if isinstance(inputs, str) else list(inputs)
    if outputs is None:
        outputs = outs
    outputs = [outputs] if isinstance(outputs, str) else list(outputs)
    for n in inputs:
        if n not in ins or rate_input(n) not in ins:
            raise ParameterError(f"{n!r} is not an irregularity input (with its rate)")
    for n in outputs:
        if n not in outs:
            raise ParameterError(f"the system has no output {n!r}")
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    ir = [ins.index(n) for n in inputs]
    ird = [ins.index(rate_input(n)) for n in inputs]
    iy = [outs.index(n) for n in outputs]
    Br, Brd = B[:, ir], B[:, ird]
    Dr, Drd = D[np.ix_(iy, ir)], D[np.ix_(iy, ird)]
    H = _resolvent_response(A, lambda w: Br + 1j * w * Brd, C[iy, :],
                            lambda w: Dr + 1j * w * Drd, omega)
    ou = [(output_units or {}).get(n, "?") for n in outputs]
    return FrequencyResponse(omega, H, outputs, inputs, ou, ["m"] * len(inputs))


def magnet_inputs(model, direction: str = "vertical"):
    """``[(input name, offset [m], length [m])]`` of the magnets reading one track profile."""
    if direction not in ("vertical", "lateral"):
        raise ParameterError(f"direction = {direction!r} is not one of vertical, lateral")
    attr = "vertical_input" if direction == "vertical" else "lateral_input"
    out = [(getattr(c, attr), c.offset, c.length) for c in model.magnets if getattr(c, attr)]
    if not out:
        raise ParameterError(f"model {model.name!r} has no {direction} irregularity inputs")
    return out


def track_frequency_response(model, speed, frequencies_hz=None, outputs=None,
                             direction: str = "vertical", position=None, parameters=None,
                             sys=None, magnet_averaging: bool = True) -> FrequencyResponse:
    """Transmissibility from one track profile to the outputs at a given speed.

    Combines every magnet input of the profile with its delay
    ``tau_i = (x_ref - x_i) / v`` and (optionally) the magnet-averaging factor
    ``sinc(omega l / (2 v))`` (see the module docstring).

    Parameters
    ----------
    model : Model
        Capsule model.
    speed : float
        Vehicle speed [m/s] (> 0).
    frequencies_hz : array_like, optional
        Frequencies [Hz] (default :func:`default_frequencies`).
    outputs : list of str, optional
        Outputs (default all except ``energy``).
    direction : {"vertical", "lateral"}
        Vertical profile or lateral alignment.
    position, parameters
        As :func:`hldesign.linear.linearize`.
    sys : control.StateSpace, optional
        A linearisation of ``model`` to reuse (default: :func:`linearize` at
        ``speed``, which an SC-EDS model's circuits see).
    magnet_averaging : bool
        Include the magnet-length averaging (as the simulation's inputs do).

    Returns
    -------
    FrequencyResponse
        One input, ``track_<direction>`` [m], referred to the foremost magnet.
    """
    if not (np.isfinite(speed) and speed > 0):
        raise ParameterError(f"speed = {_plain(speed)} m/s must be > 0 for a track frequency "
                             "response")
    mags = magnet_inputs(model, direction)
    f = default_frequencies() if frequencies_hz is None else np.atleast_1d(
        np.asarray(frequencies_hz, dtype=float))
    omega = 2 * math.pi * f
    if sys is None:  # an SC-EDS model at this speed (its stiffness and damping follow v)
        sys = linearize(model, position=position, parameters=parameters, speed=speed)
    if outputs is None:
        outputs = [n for n in sys.output_labels if n != "energy"]
    fr = irregularity_frequency_response(sys, omega, outputs, [m[0] for m in mags],
                                         model.output_units)
    x_ref = max(m[1] for m in mags)
    weights = np.empty((len(mags), omega.size), dtype=complex)
    for i, (_, x_i, l_i) in enumerate(mags):
        tau = (x_ref - x_i) / speed
        avg = np.sinc(omega * l_i / (2 * math.pi * speed)) if magnet_averaging else 1.0
        weights[i] = np.exp(-1j * omega * tau) * avg
    H = np.einsum("oiw,iw->ow", fr.response, weights)[:, None, :]
    return FrequencyResponse(omega, H, list(outputs), [f"track_{direction}"],
                             fr.output_units, ["m"])


def _delay_slope(omega, h) -> float:
    """Delay [s] read from the phase of ``h``: minus the slope of its unwrapped phase over
    the top fifth of the (logarithmic) grid ``omega`` [rad/s], where a transport delay's
    ``-omega tau`` dominates the flattening phase of a rational transfer function."""
    phi = np.unwrap(np.angle(h))
    ok = np.isfinite(phi) & (np.abs(h) > 0)
    w, ph = omega[ok], phi[ok]
    if w.size < 5:
        return 0.0
    top = w >= w[0] * (w[-1] / w[0]) ** 0.8
    return float(-np.polyfit(w[top], ph[top], 1)[0]) if top.sum() >= 3 else 0.0


def transport_delays(omega, responses) -> list[float]:
    """The transport delay [s] of each response to remove from its phase.

    Outputs driven by one track profile differ by the time ``x / v`` the profile takes
    from the front magnet to theirs: each is the slope delay (:func:`_delay_slope`) less
    the smallest one of the set, so the least-delayed output keeps its own phase (a
    difference turning the phase by less than 45 degrees over the grid is kept too).  The
    smallest one is removed as well only when it alone turns the phase by more than 180
    degrees over the grid (a pure delay, not a rational roll-off).
    """
    raw = [_delay_slope(omega, h) for h in responses]
    if not raw:
        return []
    lo = min(raw)
    base = lo if lo * omega[-1] > np.pi else 0.0
    # a relative delay that turns the phase by less than 45 degrees is the rational part's
    # own slope, not a transport delay: kept in the phase
    return [(r - lo if (r - lo) * omega[-1] > np.pi / 4 else 0.0) + base for r in raw]


def _delay_free_phase(omega, h, tau: float):
    """Unwrapped phase [deg] of ``h`` with the delay ``tau`` [s] removed, shifted by whole
    turns so that its median lies in (-180, 180] degrees."""
    phi = np.unwrap(np.angle(h)) + omega * tau
    ok = np.isfinite(phi)
    med = np.nanmedian(phi[ok]) if ok.any() else 0.0
    return np.degrees(phi - 2 * np.pi * np.round(med / (2 * np.pi)))


def bode_figure(fr: FrequencyResponse, outputs=None, input=None, title=None, modes=None):
    """Bode diagram (magnitude and phase over frequency [Hz]) of some outputs.

    The phase is drawn without the transport delay of each output (a rear magnet meets
    the track profile ``x / v`` later than the front one: ``-omega tau`` would wind the
    phase down by thousands of degrees); the removed delay is in the legend.  Magnet
    outputs use the colour of their magnet set, left solid and right dashed, so that
    coinciding left and right lines stay visible (:mod:`hldesign.plotting.style`).

    Parameters
    ----------
    fr : FrequencyResponse
        Data.
    outputs : list of str, optional
        Outputs to draw (default all; they should share a unit).
    input : str, optional
        Input (default the first).
    title : str, optional
        Figure title.
    modes : list of Mode, optional
        Modes (:func:`~hldesign.linear.modes.modal_analysis`) to mark at their natural
        frequency [Hz]: vehicle modes labelled, guideway span modes as light lines.

    Returns
    -------
    matplotlib.figure.Figure
        Made with the object-oriented API (no pyplot state; Agg-safe).
    """
    from hldesign.plotting import style

    return style.styled(_bode)(fr, outputs, input, title, modes)


def _bode(fr, outputs, input, title, modes):
    from hldesign.channel_names import long_name
    from hldesign.plotting import style

    outputs = fr.outputs if outputs is None else ([outputs] if isinstance(outputs, str)
                                                  else list(outputs))
    inp = input or fr.inputs[0]
    b = fr.inputs.index(inp)
    fig, axes = style.new_figure(7.0, 2, sharex=True, right=0.70)
    fig.subplots_adjust(hspace=0.12)
    ax_m, ax_p = axes[:, 0]
    units = sorted({fr.unit(o, inp) for o in outputs})
    f = fr.frequency_hz
    rows = [fr.outputs.index(o) for o in outputs]
    delays = transport_delays(fr.omega, [fr.response[a, b] for a in rows])
    for k, (o, a, tau) in enumerate(zip(outputs, rows, delays)):
        st = style.magnet_style(o, k)
        # coinciding curves stay visible: wide solid front, narrower solid rear, dashed right
        mset = style.magnet_set(o) or ""
        lw = 1.0 if st["ls"] != "-" else 2.4 if mset.startswith("front") else 1.4
        phase = _delay_free_phase(fr.omega, fr.response[a, b], tau)
        name = long_name(o)
        ax_m.loglog(f, fr.magnitude[a, b], lw=lw, label=name, **st)
        ax_p.semilogx(f, phase, lw=lw, **st,
                      label=name + (f" (delay {1e3 * tau:.1f} ms removed)" if tau else ""))
    _mark_modes(ax_m, ax_p, modes, f[0], f[-1], style)
    ax_m.set_ylabel(style.label("|H|", ", ".join(units)))
    ax_p.set_ylabel(style.label("phase" + (" without transport delay" if any(delays) else ""),
                                "deg"))
    from matplotlib.ticker import MultipleLocator

    ax_p.yaxis.set_major_locator(MultipleLocator(90))
    ax_p.set_xlabel(style.label("frequency", "Hz"))
    style.log_frequency_axis(ax_p, f[0], f[-1])
    style.legend_outside(ax_m)
    style.legend_outside(ax_p)
    ax_m.set_title(title or f"frequency response from {inp} [m]")
    return fig


def _mark_modes(ax_m, ax_p, modes, fmin, fmax, style):
    """Vertical lines at the modes' natural frequencies (``gid="mode"``)."""
    seen: list[float] = []
    span_drawn = False
    for m in modes or []:
        fm = float(getattr(m, "frequency_hz", m))
        if not (fmin <= fm <= fmax) or not getattr(m, "oscillatory", True):
            continue
        if any(abs(fm - s) <= 0.01 * s for s in seen):   # symmetric pairs: one line
            continue
        seen.append(fm)
        dom = str(getattr(m, "dominant", ""))
        span = dom.startswith("beam_")
        for ax in (ax_m, ax_p):
            line = ax.axvline(fm, color="0.75" if span else "0.35", lw=0.7, ls=":",
                              zorder=0.5, label=("guideway span modes" if span and ax is ax_m
                                                 and not span_drawn else None))
            line.set_gid("mode")
        span_drawn = span_drawn or span
        if not span:
            ax_m.annotate(f"{dom.replace('_', ' ')} {fm:.2f} Hz", xy=(fm, 1.0),
                          xycoords=("data", "axes fraction"), xytext=(2, -3),
                          textcoords="offset points", rotation=90, va="top", ha="left",
                          fontsize=style.FONT["note"] - 1, color="0.3")
