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


def bode_figure(fr: FrequencyResponse, outputs=None, input=None, title=None):
    """Bode diagram (magnitude and phase over frequency [Hz]) of some outputs.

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

    Returns
    -------
    matplotlib.figure.Figure
        Made with the object-oriented API (no pyplot state; Agg-safe).
    """
    from matplotlib.figure import Figure

    outputs = fr.outputs if outputs is None else ([outputs] if isinstance(outputs, str)
                                                  else list(outputs))
    inp = input or fr.inputs[0]
    b = fr.inputs.index(inp)
    fig = Figure(figsize=(8, 6.5), layout="constrained")
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    units = sorted({fr.unit(o, inp) for o in outputs})
    for o in outputs:
        a = fr.outputs.index(o)
        ax_m.loglog(fr.frequency_hz, fr.magnitude[a, b], label=o)
        ax_p.semilogx(fr.frequency_hz, fr.phase_deg[a, b], label=o)
    ax_m.set_ylabel(f"|H| [{', '.join(units)}]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    ax_m.legend(fontsize="small")
    ax_m.set_title(title or f"frequency response from {inp} [m]")
    return fig
