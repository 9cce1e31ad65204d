"""Spectral clearance constraint: predicted extreme gap of a statistical load case.

A load case is *speed x track spectrum (class, band) x route length x guideway
variant*.  For it this module builds a CasADi Function ``g(p) -> peak [m]`` per
clearance channel (every ``gap_vertical_*`` / ``gap_lateral_*`` output), ``p``
the physical values of chosen model parameters, with exact derivatives:

1. **Random part.**  The capsule on a *rigid* guideway, linearised symbolically
   at its static equilibrium (``x = 0, u = 0``): ``A(p), B(p), C(p), D(p)`` are
   CasADi Jacobians of the model equations.  A track profile ``z(X)`` with
   one-sided spatial PSD ``S(Omega)`` reaches magnet ``i`` (centre ``x_i`` ahead
   of the car body, length ``l``) as ``exp(-j omega tau_i) sinc(Omega l / 2)`` times
   the profile at the foremost magnet, ``tau_i = (x_ref - x_i) / v``, and enters
   with its rate ``j omega`` (``B_r + j omega B_rd``).  Per frequency
   ``H(j omega) = C (j omega I - A)^-1 b(omega) + d(omega)`` is one real linear
   solve (second-order form ``(-omega^2 I - A_qq - j omega A_qv) q = ...`` when
   the state is ``[q, qdot]``), mapped over a log-spaced grid of ``Omega`` in the
   band; the spectral moments

   .. math:: \\lambda_k = \\int_{\\Omega_1}^{\\Omega_2} (v\\Omega)^k |H(j v\\Omega)|^2
             S(\\Omega)\\, d\\Omega ,\\qquad k = 0, 1, 2, 4

   are trapezoidal sums (vertical profile and lateral alignment are independent:
   their contributions add).  The trapezoidal rule on a log grid of relative
   spacing ``h`` converges like ``exp(-2 pi zeta / h)`` for a mode of damping
   ratio ``zeta`` (the integrand is analytic in a strip of half-width ``zeta``);
   the default 200 points over the 1-300 m band give ``h = 2.9 %`` (measured on
   the capsule against 6400 points: 1e-6 relative error of every moment at the
   nominal design, 1.6e-4 with the primary damping / 20 and secondary / 5; the
   remaining error is the O(h^2) of the band ends).
   Flexible guideway: the random magnet forces deflect the spans and the
   deflection enters the gaps like the track; the periodically time-varying
   moving-load coupling is made stationary by averaging the spans' impulse
   response over the vehicle's phase (:func:`guideway_receptance`) and closed in
   the loop per frequency.
2. **Span passing** (flexible variant).  The vehicle's own weight deflects each
   span; the deflection under every magnet, ``w_i(X)``, repeats with the span
   length ``L``.  It is taken once from a smooth-track simulation of the flexible
   model (at the model's nominal values: the vehicle-guideway interaction's
   dependence on ``p`` is the one neglected piece of the gradient), expanded in
   harmonics ``omega_n = 2 pi n v / L`` and passed through the same ``H(j
   omega_n; p)`` (it enters the gap exactly as a track input does).  Its peak over
   one period is a smooth KS upper bound of ``max_t |gap_det(t)|``.
3. **Extreme value** over the crossing time ``T = route_length / v``
   (:mod:`hldesign.design.extreme`): the level ``b_rand`` exceeded with
   probability ``p`` (default 1e-3 per crossing) by the random part, from
   ``sigma`` and the Rice rate ``nu_0`` (Poisson, default; or Vanmarcke with the
   bandwidth ``q``).  Combination (default, conservative):
   ``peak = max_t |det| + b_rand``; or ``"rice"``, the moving-mean crossing rate.

Neglected (measured in ``benchmarks/bench_spectral.py``, see ``docs/spectral.md``):
the modulation of the random part at the span-passing frequency (against Monte
Carlo the coupled random sigma is within 1.7 % except -6.6 % at the rear magnets
at 2000 km/h; without the receptance it was -10 / +12 %; on the rigid guideway
within 0.4 %), nonlinear EMS (linearised at the nominal gap), non-Gaussian
extremes (the linear response to a Gaussian profile is Gaussian; the
synthesised profiles are sums of cosines).
"""

from __future__ import annotations

import logging
import math
import weakref
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hldesign._cache import registered, trim
from hldesign.design.extreme import (
    bandwidth,
    exceedance_probability,
    mean_crossing_rate,
    mean_level,
    peak_factor,
    rice_rate,
)
from hldesign.errors import HLDesignError, ParameterError
from hldesign.irregularity import Spectrum, get_psd
from hldesign.model.eds import RUN_SPEED, reference_inputs, set_run_speed

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_PROBABILITY", "SpectralCase", "clearance_channels", "case_spectra",
           "rigid_counterpart", "LinearCore", "auto_points", "guideway_receptance",
           "spectral_moments_function", "SpanPassing",
           "span_passing", "span_passing_function", "spectral_peak_function",
           "predicted_peak", "spectral_details", "predicted_exceedance", "COMBINATIONS",
           "refresh_span_passing"]

#: Default exceedance probability of a clearance per crossing of the route.
DEFAULT_PROBABILITY = 1e-3
#: Default number of frequency points over the band.
DEFAULT_POINTS = 200
#: Default number of span-passing harmonics.
DEFAULT_HARMONICS = 32
#: Phase samples of the span-passing period for its peak.
_PHASES = 128
#: KS sharpness of the span-passing peak, relative to its nominal value.
_KS_RHO = 400.0
#: What this module derives from a model, per model: ``id(model) -> (weakref to it,
#: {key: value})`` with the keys ``"rigid"`` (:func:`rigid_counterpart`), ``("core", names,
#: outputs)`` (:class:`LinearCore`), ``("span_passing", v)`` (:class:`SpanPassing`, replaced
#: by :func:`refresh_span_passing`) and ``("peak", ...)`` (:func:`spectral_peak_function`).
#: The model itself stays as built (its ``_functions`` hold its own Functions only).  An
#: entry is dropped when its model is collected (``weakref.finalize``); one whose values
#: refer to its model (a rigid model's :class:`LinearCore`) lives until it is among the
#: oldest beyond :data:`_MODELS_KEPT` or ``hldesign.clear_caches()``.
_MODEL_CACHE: dict = registered("design.spectral._MODEL_CACHE")
#: Models whose derived data :data:`_MODEL_CACHE` keeps at most.
_MODELS_KEPT = 16


@dataclass(frozen=True)
class SpectralCase:
    """A statistical load case (duck-type compatible with ``design.problem.LoadCase``).

    Attributes
    ----------
    speed_kmh : float
        Speed [km/h].
    level : str
        Track spectrum: ``"low"`` / ``"high"`` (German high-speed spectra) or
        ``"fra-1"`` .. ``"fra-6"`` (FRA classes); vertical profile and alignment.
    wavelength_min, wavelength_max : float
        Band of the track spectrum [m].
    route_length : float, optional
        Route length [m] over which the extreme is taken (default: the modelled
        run, ``default_run(model)``).
    label : str
        Case label.
    """

    speed_kmh: float
    level: str = "low"
    wavelength_min: float = 1.0
    wavelength_max: float = 300.0
    route_length: float | None = None

    @property
    def label(self) -> str:
        """Short name of the case: speed and level."""
        return f"v{self.speed_kmh:g}_{self.level}"


def case_spectra(level):
    """``(vertical, alignment)`` spatial spectra [m^2/(rad/m)] of a track level or class.

    ``level`` is ``"low"`` / ``"high"`` (German), ``"fra-1"`` .. ``"fra-6"``, a
    :class:`~hldesign.irregularity.Spectrum` (both directions) or a pair of them.
    """
    if isinstance(level, Spectrum):
        return level, level
    if isinstance(level, tuple) and all(isinstance(s, Spectrum) for s in level):
        return level
    key = str(level).strip().lower()
    base = key if key.startswith("fra-") else f"german-{key}"
    return get_psd(f"{base}-vertical"), get_psd(f"{base}-alignment")


def _case_data(case):
    """Checked ``(speed [m/s], (vertical, alignment) psd, band (Omega_1, Omega_2))``."""
    v = float(case.speed_kmh) / 3.6
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"load case speed_kmh = {case.speed_kmh!r} must be > 0")
    lo, hi = float(case.wavelength_min), float(case.wavelength_max)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ParameterError(f"load case band: need 0 < wavelength_min < wavelength_max, got "
                             f"{case.wavelength_min!r}, {case.wavelength_max!r}")
    return v, case_spectra(case.level), (2 * math.pi / hi, 2 * math.pi / lo)


def route_duration(model, case) -> float:
    """Crossing time ``T = route_length / v`` [s] (default route: ``default_run(model)``)."""
    from hldesign.simulation.simulate import default_run

    length = getattr(case, "route_length", None)
    if length is None:
        length = default_run(model)[1]
    if length is None or not (math.isfinite(length) and length > 0):
        raise ParameterError(f"route_length = {length!r} m must be > 0 (the model has no "
                             "guideway length: give the case a route_length)")
    return float(length) / (float(case.speed_kmh) / 3.6)


def clearance_channels(model) -> list:
    """Gap outputs with a clearance: ``gap_vertical_<set>`` and ``gap_lateral_<set>``."""
    return [n for n in model.output_names
            if n.startswith(("gap_vertical_", "gap_lateral_"))]


def _derived(model) -> dict:
    """``{key: value}`` this module keeps for ``model`` (:data:`_MODEL_CACHE`)."""
    entry = _MODEL_CACHE.get(id(model))
    if entry is None or entry[0]() is not model:
        # models are unhashable: keyed by id, dropped when the model is collected
        entry = (weakref.ref(model), {})
        _MODEL_CACHE[id(model)] = entry
        weakref.finalize(model, _MODEL_CACHE.pop, id(model), None)
        trim(_MODEL_CACHE, _MODELS_KEPT)
    return entry[1]


def rigid_counterpart(model):
    """The same capsule (layout, magnets, parameter set) on a rigid guideway (cached)."""
    if model.beam is None:
        return model
    derived = _derived(model)
    if "rigid" not in derived:
        from hldesign.model import build_capsule_model

        o = model.options
        derived["rigid"] = build_capsule_model(
            model.parameter_set, layout=o["layout"], guideway="rigid", magnets=o["magnets"])
    return derived["rigid"]


def _design_vector(model, names, values=None):
    """SX symbol ``pv`` of the named parameters and the full parameter vector in it (the
    others at ``values``, default the model's nominal parameters)."""
    idx = [model.parameter_index(n) for n in names]
    if len(set(idx)) != len(idx):
        raise ParameterError(f"design variable names repeat: {list(names)}")
    pv = ca.SX.sym("p", len(idx))
    values = model.parameter_values if values is None else values
    full = [ca.SX(float(v)) for v in values]
    for j, i in enumerate(idx):
        full[i] = pv[j]
    return pv, ca.vertcat(*full)


class LinearCore:
    """Symbolic linearisation of a rigid-guideway capsule and its frequency responses.

    Parameters
    ----------
    model : Model
        Rigid-guideway capsule (``model.beam is None``).
    names : list of str
        Parameters kept symbolic (the design variables).
    outputs : list of str
        Outputs of the responses.
    speed : float, optional
        Run speed [m/s]: an SC-EDS model is linearised at its equilibrium at this speed
        (``run.speed`` and the speed input; default its nominal ``run.speed``); other
        models ignore it.
    """

    def __init__(self, model, names, outputs, speed=None):
        if model.beam is not None:
            raise HLDesignError("LinearCore needs a rigid-guideway model (rigid_counterpart)")
        self.model, self.names, self.outputs = model, list(names), list(outputs)
        for o in self.outputs:
            if o not in model.outputs:
                raise ParameterError(f"model {model.name!r} has no output {o!r}")
        p_nom = (model.parameter_values if speed is None
                 else set_run_speed(model, model.parameter_values, speed))
        self.pv, p_full = _design_vector(model, self.names, p_nom)
        x0 = np.zeros(model.nx)
        u0 = reference_inputs(model, p_nom)  # an EDS model at run.speed
        rhs0 = np.asarray(model.function("rhs")(x0, u0, p_nom)).ravel()
        if np.max(np.abs(rhs0)) > 1e-9:
            raise HLDesignError(f"model {model.name!r}: x = 0, u = 0 is not its equilibrium; "
                                "the spectral formulation needs the deviation form")
        y = ca.vertcat(*[model.outputs[o] for o in self.outputs])
        jac = ca.Function("linear_jacobians", [model.x, model.u, model.p],
                          [ca.jacobian(model.xdot, model.x), ca.jacobian(model.xdot, model.u),
                           ca.jacobian(y, model.x), ca.jacobian(y, model.u)])
        self.A, self.B, self.C, self.D = jac(x0, u0, p_full)
        self.second_order = self._is_second_order()
        self._freq = None

    def _is_second_order(self) -> bool:
        """State ``[q, qdot]`` with ``d q / dt = qdot`` exactly (no extra states)."""
        n, nq = self.model.nx, self.model.n_q
        if n != 2 * nq:
            return False
        top = ca.Function("top", [self.pv], [self.A[:nq, :], self.B[:nq, :]])
        a, b = (np.asarray(m) for m in top(np.ones(len(self.names))))
        ref = np.hstack([np.zeros((nq, nq)), np.eye(nq)])
        return bool(np.array_equal(a, ref) and not np.any(b))

    def inputs(self, direction: str):
        """``[(input index, rate index, offset [m], length [m])]`` of one track direction."""
        attr = "vertical_input" if direction == "vertical" else "lateral_input"
        out = []
        for c in self.model.magnets:
            name = getattr(c, attr)
            if name:
                rate = name.replace(f"irr_{direction}_", f"irr_{direction}_rate_", 1)
                out.append((self.model.input_index(name), self.model.input_index(rate),
                            c.offset, c.length))
        return out

    def frequency_function(self, n_dir: int) -> ca.Function:
        """``(omega, wr, wi, pv) -> (yr, yi)``: the complex output for ``n_dir`` input combinations.

        Input combination ``d`` is ``u = sum_k (wr[k,d] + j wi[k,d]) (e_r,k + j omega e_rd,k)``
        over the irregularity inputs ``k`` (all vertical, then all lateral; the
        rate input of ``k`` gets ``j omega`` times its weight).
        """
        ins = self.inputs("vertical") + self.inputs("lateral")
        kr = [i[0] for i in ins]
        krd = [i[1] for i in ins]
        K = len(ins)
        w = ca.SX.sym("omega")
        wr, wi = ca.SX.sym("wr", K, n_dir), ca.SX.sym("wi", K, n_dir)
        Br, Brd = self.B[:, kr], self.B[:, krd]
        Dr, Drd = self.D[:, kr], self.D[:, krd]
        br = ca.mtimes(Br, wr) - w * ca.mtimes(Brd, wi)
        bi = ca.mtimes(Br, wi) + w * ca.mtimes(Brd, wr)
        xr, xi = self._solve(w, br, bi)
        yr = ca.mtimes(self.C, xr) + ca.mtimes(Dr, wr) - w * ca.mtimes(Drd, wi)
        yi = ca.mtimes(self.C, xi) + ca.mtimes(Dr, wi) + w * ca.mtimes(Drd, wr)
        return ca.Function("track_response", [w, wr, wi, self.pv], [yr, yi],
                           ["omega", "wr", "wi", "p"], ["yr", "yi"])

    def coupled_frequency_function(self, n_dir: int, force_rows) -> ca.Function:
        """As :meth:`frequency_function`, with the guideway's receptance in the loop.

        Extra inputs ``gr, gi`` ``(n_v, n_v)``: the (phase-averaged) receptance ``G`` from
        the force of vertical magnet set ``j`` to the deflection under set ``i`` [m/N].
        The deflection ``w`` enters like the track at the vertical inputs: with the
        responses ``H, F`` (outputs, set forces) to the track combination and ``H_v, F_v``
        to unit vertical inputs, ``w = -G (F + F_v w)``, i.e.
        ``w = -(I + G F_v)^-1 G F`` and ``y = H + H_v w`` (``force_rows``: rows of the set
        forces in the outputs).
        """
        ins = self.inputs("vertical") + self.inputs("lateral")
        K, nv = len(ins), len(self.inputs("vertical"))
        f = self.frequency_function(n_dir + nv)
        w = ca.SX.sym("omega")
        wr, wi = ca.SX.sym("wr", K, n_dir), ca.SX.sym("wi", K, n_dir)
        gr, gi = ca.SX.sym("gr", nv, nv), ca.SX.sym("gi", nv, nv)
        unit = ca.vertcat(ca.SX.eye(nv), ca.SX.zeros(K - nv, nv))
        Yr, Yi = f(w, ca.horzcat(wr, unit), ca.horzcat(wi, ca.SX.zeros(K, nv)), self.pv)
        Hr, Hi, Vr, Vi = Yr[:, :n_dir], Yi[:, :n_dir], Yr[:, n_dir:], Yi[:, n_dir:]
        Fr, Fi = Hr[force_rows, :], Hi[force_rows, :]
        FVr, FVi = Vr[force_rows, :], Vi[force_rows, :]
        Ar = ca.SX.eye(nv) + ca.mtimes(gr, FVr) - ca.mtimes(gi, FVi)
        Ai = ca.mtimes(gr, FVi) + ca.mtimes(gi, FVr)
        br = -(ca.mtimes(gr, Fr) - ca.mtimes(gi, Fi))
        bi = -(ca.mtimes(gr, Fi) + ca.mtimes(gi, Fr))
        x = ca.solve(ca.blockcat([[Ar, -Ai], [Ai, Ar]]), ca.vertcat(br, bi))
        xr, xi = x[:nv, :], x[nv:, :]
        yr = Hr + ca.mtimes(Vr, xr) - ca.mtimes(Vi, xi)
        yi = Hi + ca.mtimes(Vr, xi) + ca.mtimes(Vi, xr)
        return ca.Function("coupled_response", [w, wr, wi, gr, gi, self.pv], [yr, yi],
                           ["omega", "wr", "wi", "gr", "gi", "p"], ["yr", "yi"])

    def _solve(self, w, br, bi):
        """Real and imaginary parts of ``(j w I - A)^-1 (br + j bi)``."""
        n = self.model.nx
        A = self.A
        if not self.second_order:
            M = ca.blockcat([[-A, -w * ca.SX.eye(n)], [w * ca.SX.eye(n), -A]])
            x = ca.solve(M, ca.vertcat(br, bi))
            return x[:n, :], x[n:, :]
        nq = self.model.n_q
        # q-rows: j w q - qd = 0 -> qd = j w q;  qd-rows: j w qd - Aqq q - Aqv qd = b2
        Aqq, Aqv = A[nq:, :nq], A[nq:, nq:]
        Zr = -w**2 * ca.SX.eye(nq) - Aqq
        Zi = -w * Aqv
        M = ca.blockcat([[Zr, -Zi], [Zi, Zr]])
        q = ca.solve(M, ca.vertcat(br[nq:, :], bi[nq:, :]))
        qr, qi = q[:nq, :], q[nq:, :]
        return ca.vertcat(qr, -w * qi), ca.vertcat(qi, w * qr)


def _log_grid(band, n_points):
    """Log-spaced ``Omega`` [rad/m] and weights [rad/m] over ``band``.

    The trapezoidal rule in ``u = ln Omega`` (``d Omega = Omega du``), which converges
    exponentially for an integrand analytic in a strip around the real ``u`` axis.
    """
    n = int(n_points)
    if n < 2:
        raise ParameterError(f"n_points = {n_points!r} must be >= 2")
    Om = np.geomspace(band[0], band[1], n)
    h = math.log(band[1] / band[0]) / (n - 1)
    wq = h * Om
    wq[[0, -1]] *= 0.5
    return Om, wq


def auto_points(core, speed, band, minimum: int = DEFAULT_POINTS, maximum: int = 4000) -> int:
    """Grid size with log spacing ``h <= zeta_min / 3`` (error ~ 2 exp(-6 pi) ~ 1e-8).

    ``zeta_min`` is the smallest damping ratio of the modes of ``A`` at the model's
    nominal design whose frequency lies within a factor 2 of the temporal band
    ``speed * band`` [rad/s].
    """
    A = np.asarray(ca.Function("A0", [core.pv], [core.A])(_nominal(core.model, core.names)))
    ev = np.linalg.eigvals(A)
    wn = np.abs(ev)
    lo, hi = 0.5 * speed * band[0], 2.0 * speed * band[1]
    sel = (wn > lo) & (wn < hi) & (np.abs(ev.imag) > 0)
    zeta = float(np.min(-ev.real[sel] / wn[sel])) if np.any(sel) else 1.0
    span = math.log(band[1] / band[0])
    n = int(math.ceil(span / (max(zeta, 1e-4) / 3.0))) + 1
    return int(min(max(n, minimum), maximum))


def _track_weights(core, v, Om):
    """Per grid point the complex weights ``(K, 2)`` of the vertical and lateral profiles."""
    dirs = [core.inputs("vertical"), core.inputs("lateral")]
    K = len(dirs[0]) + len(dirs[1])
    wr = np.zeros((Om.size, K, 2))
    wi = np.zeros((Om.size, K, 2))
    k = 0
    for d, ins in enumerate(dirs):
        if not ins:
            continue
        x_ref = max(i[2] for i in ins)
        for _, _, x_i, l_i in ins:
            avg = np.sinc(Om * l_i / (2 * math.pi))
            phase = Om * (x_ref - x_i)  # omega tau = Omega v (x_ref - x_i) / v
            wr[:, k, d] = avg * np.cos(phase)
            wi[:, k, d] = -avg * np.sin(phase)
            k += 1
    return wr, wi


def guideway_receptance(model, speed, omega, n_tau: int = 3000, n_s: int = 240):
    """Phase-averaged receptance of the spans between the vertical magnet sets [m/N].

    A unit impulse of force from set ``j`` (centre ``s`` on a span, length ``l``) excites
    the span's modes ``k`` (modal mass ``m L / 2``, ``omega_k``, damping ratio ``zeta``);
    set ``i`` reads the span's mean deflection under it a time ``tau`` later, at
    ``s + x_i - x_j + v tau``.  Averaged over the position ``s`` of the impulse (the
    vehicle's phase over the span):

    ``h_ij(tau) = (1/L) int ds sum_k psi_k(s) psi_k(s + x_i - x_j + v tau)
    exp(-zeta omega_k tau) sin(omega_dk tau) / (m_k omega_dk)``

    (``psi_k`` the magnet-averaged mode shape), ``G_ij(omega) = int h_ij e^{-j omega tau}``.
    This makes the periodically time-varying moving-load coupling stationary (it keeps
    the memory of the span: the front sets' forces reach the rear sets; it drops the
    modulation at the span-passing frequency).

    Returns
    -------
    numpy.ndarray
        ``(n_v, n_v, n_omega)`` complex, sets in ``model.magnets`` order.
    """
    from hldesign.model.guideway import magnet_mode_shape, span_frequencies

    beam = model.beam
    L, nm = beam.span_length, int(beam.columns("vertical").size)  # vertical modes only
    val = {n: model.parameter_values[model.parameter_index(n)] for n in (
        "guideway.mass_per_length", "guideway.youngs_modulus",
        "guideway.second_moment_of_area", "guideway.damping_ratio")}
    om = np.array(span_frequencies(L, val["guideway.mass_per_length"],
                                   val["guideway.youngs_modulus"],
                                   val["guideway.second_moment_of_area"], nm))
    zeta, Mk = val["guideway.damping_ratio"], 0.5 * val["guideway.mass_per_length"] * L
    sets = [c for c in model.magnets if c.vertical_input]
    length = max(c.length for c in sets)
    reach = L + length + max(c.offset for c in sets) - min(c.offset for c in sets)
    tau = np.linspace(0.0, reach / speed, int(n_tau))
    s = np.linspace(-0.5 * length, L + 0.5 * length, int(n_s))
    wd = om * np.sqrt(1.0 - zeta**2)
    g = np.exp(-zeta * om * tau[:, None]) * np.sin(wd * tau[:, None]) / (Mk * wd)
    kern = np.exp(-1j * np.outer(tau, omega)) * (tau[1] - tau[0])
    kern[[0, -1]] *= 0.5
    G = np.zeros((len(sets), len(sets), np.size(omega)), dtype=complex)
    done = {}  # sets at the same offset (left / right) share the kernel
    for i, ci in enumerate(sets):
        for j, cj in enumerate(sets):
            key = (ci.offset - cj.offset, ci.length, cj.length)
            if key not in done:
                h = np.zeros(tau.size)
                for k in range(nm):
                    pj = magnet_mode_shape(s, cj.length, L, k + 1)
                    pi = magnet_mode_shape(s[None, :] + key[0] + speed * tau[:, None],
                                           ci.length, L, k + 1)
                    h += np.trapezoid(pi * pj, s, axis=1) / L * g[:, k]
                done[key] = h @ kern
            G[i, j] = done[key]
    return G


def spectral_moments_function(model, case, names, outputs=None,
                              n_points: int | None = None,
                              coupling: bool | None = None) -> ca.Function:
    """``lambda(p)``: spectral moments of the random response of ``outputs``.

    Parameters
    ----------
    model : Model
        Capsule.  Flexible models use their :func:`rigid_counterpart` with, by default,
        the spans' phase-averaged receptance in the loop (:func:`guideway_receptance`).
    case : SpectralCase or LoadCase
        Speed, track level and band.
    names : list of str
        Design parameters (dotted names); ``p`` holds their SI values.
    outputs : list of str, optional
        Default :func:`clearance_channels`.
    n_points : int, optional
        Frequency points over the band (log-spaced in ``Omega``); default
        :func:`auto_points` (log spacing <= zeta_min / 3 of the modes at the model's
        nominal design, at least 200).
    coupling : bool, optional
        Flexible guideway: include the receptance of the spans (default True); False:
        the rigid-guideway response.

    Returns
    -------
    casadi.Function
        ``p (n,1) -> lam (n_out, 4)``: columns ``lambda_0`` [u^2], ``lambda_1`` [u^2/s],
        ``lambda_2`` [u^2/s^2], ``lambda_4`` [u^2/s^4] (u the output unit), one-sided,
        vertical profile and alignment summed.
    """
    rigid = rigid_counterpart(model)
    outputs = clearance_channels(rigid) if outputs is None else list(outputs)
    v, (psd_v, psd_a), band = _case_data(case)
    coupling = (model.beam is not None) if coupling is None else bool(coupling)
    if coupling and model.beam is None:
        raise ParameterError("coupling=True needs a flexible-guideway model")
    forces = ([f"force_vertical_{c.name}" for c in rigid.magnets if c.vertical_input]
              if coupling else [])
    core = _core(rigid, names, outputs + forces, v)
    if n_points is None:
        n_points = auto_points(core, v, band)
    Om, wq = _log_grid(band, n_points)
    wr, wi = _track_weights(core, v, Om)
    N = Om.size
    omega = v * Om
    p = ca.MX.sym("p", len(core.names))  # MX: the map stays one call node (no SX expansion)
    args = [omega[None, :], np.hstack(list(wr)), np.hstack(list(wi))]
    if coupling:
        G = guideway_receptance(model, v, omega)
        f = core.coupled_frequency_function(2, list(range(len(outputs), len(core.outputs))))
        args += [np.hstack(list(np.moveaxis(G.real, 2, 0))),
                 np.hstack(list(np.moveaxis(G.imag, 2, 0)))]
    else:
        f = core.frequency_function(2)
    fm = f.map(N, [False] * len(args) + [True], [False, False])
    yr, yi = fm(*args, p)
    yr, yi = yr[:len(outputs), :], yi[:len(outputs), :]
    h2 = yr**2 + yi**2  # (n_out, 2 N): columns (point j, direction d) -> 2 j + d
    S = np.stack([psd_v(Om), psd_a(Om)], axis=1)  # (N, 2)
    base = (wq[:, None] * S).reshape(-1)
    om2 = np.repeat(omega, 2)
    W = np.stack([base, base * om2, base * om2**2, base * om2**4], axis=1)
    lam = ca.mtimes(h2, W)
    return ca.Function("spectral_moments", [p], [lam], ["p"], ["lam"])


def _core(rigid, names, outputs, speed=None):
    """The cached :class:`LinearCore`; one per speed for an SC-EDS model (its linearisation
    depends on the speed), one for all speeds otherwise."""
    speed = float(speed) if speed is not None and RUN_SPEED in rigid.parameter_names else None
    derived = _derived(rigid)
    key = ("core", tuple(names), tuple(outputs), speed)
    if key not in derived:
        derived[key] = LinearCore(rigid, names, outputs, speed)
    return derived[key]


# ---------------------------------------------------------------------------
# Span passing: periodic response to the guideway's deflection under the vehicle
# ---------------------------------------------------------------------------


@dataclass
class SpanPassing:
    """Deflection of the guideway under every magnet set, one span period, as harmonics.

    Attributes
    ----------
    speed : float
        [m/s].
    span_length : float
        Period in the guideway coordinate [m].
    harmonics : numpy.ndarray
        ``(n_sets, n_h + 1)`` complex amplitudes ``c_n`` [m] of
        ``w_i(t) = Re sum_n c_n exp(j 2 pi n v t / L)`` (``n = 0`` the mean).
    inputs : list of str
        The vertical irregularity input of each set (``irr_vertical_<set>``).
    spread : float
        Largest difference between the span windows of the simulation and their
        mean, relative to the largest deflection (periodicity check).
    truncation : float
        Largest error of the harmonic sum on the samples, relative likewise.
    design : dict
        Parameter values of the simulation that produced it.
    run_peak : dict
        ``{gap channel: max_t |gap|}`` [m] over the whole simulated run, including the
        entry onto the first span and the exit from the last.
    """

    speed: float
    span_length: float
    harmonics: np.ndarray
    inputs: list
    spread: float
    truncation: float
    design: dict
    run_peak: dict


def _deflection_under_magnets(model, res, rigid):
    """``w_i(t) = gap_i - (vehicle part of the gap)``, per vertical magnet set [m]."""
    names = [c.vertical_input for c in model.magnets if c.vertical_input]
    q_rigid = rigid.x[:rigid.n_q]
    states = list(res.state_names)
    rows = []
    for name in names:
        gap = rigid.outputs[name.replace("irr_vertical_", "gap_vertical_", 1)]
        coef = ca.Function("gap_coef", [rigid.x, rigid.u, rigid.p],
                           [ca.jacobian(gap, q_rigid)])(0, 0, rigid.parameter_values)
        coef = np.asarray(coef).ravel()
        vehicle = sum(c * res.states[states.index(rigid.state_names[k])]
                      for k, c in enumerate(coef) if c != 0.0)
        rows.append(res[name.replace("irr_vertical_", "gap_vertical_", 1)] - vehicle)
    return names, np.array(rows)


def span_passing(model, speed, parameters=None, n_harmonics: int = DEFAULT_HARMONICS,
                 samples_per_span: int = 256) -> SpanPassing:
    """Guideway deflection under the magnets from one smooth-track run of the flexible model.

    Parameters
    ----------
    model : Model
        Flexible-guideway capsule.
    speed : float
        [m/s].
    parameters : dict, optional
        Parameter overrides of the run (default: the model's values).
    n_harmonics : int
        Harmonics kept (``n = 1 .. n_harmonics`` of ``v / L``).
    samples_per_span : int
        Time samples per span period (sets the step ``dt = L / (v n)``).

    Returns
    -------
    SpanPassing
    """
    from hldesign.simulation import simulate

    if model.beam is None:
        raise HLDesignError("span passing needs a flexible-guideway model")
    L, n_spans = model.beam.span_length, model.beam.span_count
    if n_spans < 7:
        raise ParameterError(f"span passing needs >= 7 spans for a periodic window, the model "
                             f"has guideway.span_count = {n_spans}")
    Ns = int(samples_per_span)
    if n_harmonics >= Ns // 2:
        raise ParameterError(f"n_harmonics = {n_harmonics} needs samples_per_span > "
                             f"{2 * n_harmonics}")
    res = simulate(model, speed, None, dt=L / (speed * Ns), parameters=parameters,
                   keep_states=True)
    names, w = _deflection_under_magnets(model, res, rigid_counterpart(model))
    windows = np.stack([w[:, k * Ns:(k + 1) * Ns] for k in range(3, n_spans - 3)])
    mean = windows.mean(axis=0)
    scale = max(float(np.max(np.abs(mean))), 1e-300)
    spread = float(np.max(np.abs(windows - mean))) / scale
    X = np.fft.rfft(mean, axis=1) / Ns
    c = np.concatenate([X[:, :1].real, 2.0 * X[:, 1:n_harmonics + 1]], axis=1)
    t = np.arange(Ns) * L / (speed * Ns)
    rec = _harmonic_sum(c, speed, L, t)
    trunc = float(np.max(np.abs(rec - mean))) / scale
    log.info("span passing at %.1f m/s: period spread %.2g, truncation %.2g", speed, spread,
             trunc)
    run_peak = {o: float(np.max(np.abs(res[o]))) for o in clearance_channels(model)}
    return SpanPassing(float(speed), L, c, names, spread, trunc, dict(parameters or {}),
                       run_peak)


def _harmonic_sum(c, speed, L, t):
    n = np.arange(c.shape[1])
    ph = 2 * math.pi * np.outer(n, t) * speed / L
    return c.real @ np.cos(ph) - c.imag @ np.sin(ph)


def span_passing_function(model, case, names, outputs=None, sp: SpanPassing | None = None,
                          n_phases: int = _PHASES) -> tuple:
    """``det(p)``: periodic span-passing response of ``outputs`` and its peak.

    Parameters
    ----------
    model : Model
        Flexible-guideway capsule.
    case : SpectralCase or LoadCase
        Speed (the rest is not used).
    names : list of str
        Design parameters (SI values in ``p``).
    outputs : list of str, optional
        Default :func:`clearance_channels`.
    sp : SpanPassing, optional
        Deflection harmonics (default :func:`span_passing` at the model's values).
    n_phases : int
        Samples of one period for the peak.

    Returns
    -------
    casadi.Function
        ``p -> (peak (n_out, 1) [m], gap (n_out, n_phases) [m], gap_rate [m/s], entry [-])``;
        ``gap`` is the periodic steady state over one span period (and ``gap_rate`` its
        time derivative), ``peak`` the KS upper bound
        (relative bias <= ln(2 n_phases) / 400) of its ``max_t |gap(t)|`` times the
        entry factor ``max(1, run peak / periodic peak)`` at the simulated design
        (the entry onto the first span and the exit from the last excite more than
        the periodic passage: x1.04 front / x1.03 rear at 1000 km/h, x1.24 / x1.40 at
        2000 km/h, kisilowski2020), zero for channels without span passing.
    SpanPassing
        The deflection data used.
    """
    rigid = rigid_counterpart(model)
    outputs = clearance_channels(rigid) if outputs is None else list(outputs)
    v = float(case.speed_kmh) / 3.6
    if sp is None:
        sp = span_passing(model, v)
    core = _core(rigid, names, outputs, v)
    ins = core.inputs("vertical") + core.inputs("lateral")
    n_h = sp.harmonics.shape[1]
    wr = np.zeros((len(ins), n_h))
    wi = np.zeros((len(ins), n_h))
    for s, name in enumerate(sp.inputs):
        k = [i[0] for i in ins].index(rigid.input_index(name))
        wr[k], wi[k] = sp.harmonics[s].real, sp.harmonics[s].imag
    omega = 2 * math.pi * np.arange(n_h) * v / sp.span_length
    f = core.frequency_function(1).map(n_h, [False, False, False, True], [False, False])
    p = ca.MX.sym("p", len(core.names))
    yr, yi = f(omega[None, :], wr, wi, p)
    t = np.arange(n_phases) * sp.span_length / (v * n_phases)
    ph = np.outer(omega, t)
    gap = ca.mtimes(yr, np.cos(ph)) - ca.mtimes(yi, np.sin(ph))
    rate = -ca.mtimes(yr, omega[:, None] * np.sin(ph)) - ca.mtimes(yi, omega[:, None] * np.cos(ph))
    at = {k: v for k, v in sp.design.items() if k in names}
    simulated = np.asarray(ca.Function("g0", [p], [gap])(_design_values(rigid, names, at)))
    scale = np.max(np.abs(simulated), axis=1)
    peaks, entry = [], np.ones(len(outputs))
    for o in range(len(outputs)):
        if scale[o] <= 1e-12:  # no span passing in this channel (lateral gaps)
            peaks.append(ca.MX(0.0))
            continue
        g = gap[o, :].T / scale[o]
        entry[o] = max(1.0, sp.run_peak.get(outputs[o], 0.0) / scale[o])
        peaks.append(entry[o] * scale[o] * ca.logsumexp(_KS_RHO * ca.vertcat(g, -g)) / _KS_RHO)
    fn = ca.Function("span_passing", [p], [ca.vertcat(*peaks), gap, rate, ca.DM(entry)],
                     ["p"], ["peak", "gap", "gap_rate", "entry"])
    return fn, sp


def _nominal(model, names):
    return np.array([model.parameter_values[model.parameter_index(n)] for n in names])


# ---------------------------------------------------------------------------
# The constraint: predicted extreme peak per clearance channel
# ---------------------------------------------------------------------------


def _span_data(model, v):
    derived = _derived(model)
    key = ("span_passing", round(v, 9))
    if key not in derived:
        derived[key] = span_passing(model, v)
    return derived[key]


def refresh_span_passing(model, case, design=None) -> SpanPassing:
    """Redo the smooth-track run of ``case`` at ``design`` (``{dotted name: value}``).

    The span-passing deflection is held fixed in the gradient (it is taken from one
    simulation); call this between optimisation rounds, then rebuild the Function
    (:func:`spectral_peak_function` uses the refreshed data from then on).  The data
    is this module's, kept per model (:data:`_MODEL_CACHE`); the model is not changed.
    """
    if model.beam is None:
        raise HLDesignError("span passing needs a flexible-guideway model")
    v = float(case.speed_kmh) / 3.6
    sp = span_passing(model, v, parameters=design)
    derived = _derived(model)
    derived[("span_passing", round(v, 9))] = sp
    for k in [k for k in derived if k[0] == "peak"]:
        del derived[k]
    return sp


#: How the span-passing and the random part are combined.
COMBINATIONS = ("sum", "rice")


def _rice_combined(parts, span, i, T, probability, weight_entry):
    """Level with ``P = probability`` for the random part around the periodic mean of row ``i``."""
    gap, rate, entry = span["gap"][i, :].T, span["gap_rate"][i, :].T, span["entry"][i]
    M = gap.numel()
    w = np.concatenate([np.full(M, (1 - weight_entry) / M), np.full(M, weight_entry / M)])
    return mean_level(probability, parts["sigma"][i], parts["sigma_dot"][i], T,
                      ca.vertcat(gap, entry * gap), ca.vertcat(rate, entry * rate), w)


def _peak_parts(model, case, names, probability, method, n_points, combination="sum"):
    """MX symbol ``p`` and the expressions of every part of the peak, per channel."""
    if combination not in COMBINATIONS:
        raise ParameterError(f"combination = {combination!r} is not one of "
                             f"{', '.join(COMBINATIONS)}")
    rigid = rigid_counterpart(model)
    channels = clearance_channels(rigid)
    p = ca.MX.sym("p", len(names))
    lam = spectral_moments_function(model, case, names, channels, n_points)(p)
    sigma = ca.sqrt(lam[:, 0])
    nu0 = rice_rate(lam[:, 0], lam[:, 2])
    q = bandwidth(lam[:, 0], lam[:, 1], lam[:, 2])
    T = route_duration(model, case)
    r = ca.vertcat(*[peak_factor(probability, nu0[i] * T, q[i], method)
                     for i in range(len(channels))])
    parts = {"sigma": sigma, "sigma_dot": ca.sqrt(lam[:, 2]), "nu0": nu0, "bandwidth": q,
             "peak_factor": r, "random_peak": sigma * r,
             "span_passing_peak": ca.MX.zeros(len(channels), 1), "peak": sigma * r}
    if model.beam is None:
        return p, parts, channels, T
    sp = _span_data(model, float(case.speed_kmh) / 3.6)
    fn = span_passing_function(model, case, names, channels, sp)[0]
    span = dict(zip(("peak", "gap", "gap_rate", "entry"), fn(p)))
    span["entry"] = np.asarray(fn(_nominal(rigid, names))[3]).ravel()
    parts["span_passing_peak"] = span["peak"]
    peaks = []
    w_entry = min(1.0, 2.0 * sp.span_length / (T * sp.speed))  # entry: first two spans
    for i in range(len(channels)):
        if combination == "sum" or float(fn(_nominal(rigid, names))[0][i]) == 0.0:
            peaks.append(span["peak"][i] + parts["random_peak"][i])
        else:
            peaks.append(_rice_combined(parts, span, i, T, probability, w_entry))
    parts["peak"] = ca.vertcat(*peaks)
    return p, parts, channels, T


def spectral_peak_function(model, case, names, *, probability: float = DEFAULT_PROBABILITY,
                           method: str = "poisson", n_points: int | None = None,
                           combination: str = "sum"):
    """``g(p)``: predicted extreme gap [m] per clearance channel of one load case.

    Parameters
    ----------
    model : Model
        Capsule (rigid or flexible guideway; linear or EMS magnets).
    case : SpectralCase or hldesign.design.problem.LoadCase
        Uses ``speed_kmh``, ``level``, ``wavelength_min``, ``wavelength_max``,
        ``route_length`` (None: ``default_run(model)``).
    names : list of str
        Design parameters (dotted names of model parameters); ``p`` are their SI values,
        every other parameter keeps the model's value.
    probability : float
        Probability per crossing of the route that the gap exceeds the returned peak.
    method : {"poisson", "vanmarcke"}
        Extreme-value approximation (:mod:`hldesign.design.extreme`); Poisson matched
        the Monte Carlo exceedance frequencies at all 40 tested levels.
    n_points : int, optional
        Frequency points over the band (default :func:`auto_points`).
    combination : {"sum", "rice"}
        Span passing and random part: ``"sum"`` (default, conservative; on the flexible
        guideway it also covers the under-predicted rear random sigma)
        ``max_t |det| + b_random``;
        ``"rice"``: the level whose mean crossing rate by the random part around the
        periodic span-passing mean (Rice's formula for a moving level,
        :func:`~hldesign.design.extreme.mean_crossing_rate`, Poisson) gives
        ``probability`` (the entry onto the guideway, first two spans, with the mean
        scaled by the entry factor).  Channels without span passing: identical.

    Returns
    -------
    casadi.Function
        ``peak = g(p)``, ``p`` (n, 1), ``peak`` (n_channels, 1) [m].
    list of str
        The channel names (rows of ``peak``).
    """
    key = ("peak", float(case.speed_kmh), str(case.level),
           float(case.wavelength_min), float(case.wavelength_max),
           getattr(case, "route_length", None), tuple(names), float(probability), method,
           n_points, combination)
    derived = _derived(model)
    if key not in derived:
        p, parts, channels, _ = _peak_parts(model, case, names, probability, method, n_points,
                                            combination)
        fn = ca.Function("spectral_peak", [p], [parts["peak"]], ["p"], ["peak"])
        derived[key] = (fn, channels)
    return derived[key]


#: The name the design brief uses.
predicted_peak = spectral_peak_function


def _design_values(model, names, design):
    design = dict(design or {})
    for n in design:
        model.parameter_index(n)
    return np.array([design.get(n, model.parameter_values[model.parameter_index(n)])
                     for n in names])


def spectral_details(model, case, design=None, *, probability: float = DEFAULT_PROBABILITY,
                     method: str = "poisson", n_points: int | None = None,
                     combination: str = "sum") -> dict:
    """Every part of the prediction at ``design`` (``{dotted name: value}``), per channel.

    Returns
    -------
    dict
        ``{channel: {"sigma" [m], "sigma_dot" [m/s], "nu0" [1/s], "bandwidth" [-],
        "peak_factor" [-], "random_peak" [m], "span_passing_peak" [m], "peak" [m]}}`` plus
        ``"duration"`` [s] (crossing time) and ``"probability"``.
    """
    names = sorted(design or {})
    p, parts, channels, T = _peak_parts(model, case, names, probability, method, n_points,
                                        combination)
    fn = ca.Function("spectral_details", [p], list(parts.values()))
    vals = [np.asarray(v).ravel() for v in fn(_design_values(model, names, design))]
    out = {ch: {k: float(v[i]) for k, v in zip(parts, vals)} for i, ch in enumerate(channels)}
    out["duration"] = T
    out["probability"] = float(probability)
    return out


def _span_mean(model, case, design, channel):
    """Periodic span-passing gap and rate of ``channel`` at ``design``, entry factor, weight."""
    rigid = rigid_counterpart(model)
    channels = clearance_channels(rigid)
    sp = _span_data(model, float(case.speed_kmh) / 3.6)
    names = sorted(design or {})
    fn = span_passing_function(model, case, names, channels, sp)[0]
    _, gap, rate, entry = (np.asarray(v) for v in fn(_design_values(model, names, design)))
    i = channels.index(channel)
    T = route_duration(model, case)
    return gap[i], rate[i], float(entry.ravel()[i]), min(1.0, 2.0 * sp.span_length / (T * sp.speed))


def predicted_exceedance(model, case, design, channel: str, levels, *,
                         method: str = "poisson", n_points: int | None = None,
                         combination: str = "sum"):
    """``P(max_T |gap| > b)`` per crossing for each level ``b`` [m] at ``design``.

    ``"sum"``: the random part must exceed ``b`` minus the span-passing peak,
    ``P = P_random(max |x| > b - det)`` (1 where ``b <= det``); ``"rice"``:
    ``1 - exp(-T nu(b))`` with the moving-mean crossing rate (see
    :func:`spectral_peak_function`).
    """
    d = spectral_details(model, case, design, method=method, n_points=n_points)
    if channel not in d:
        raise ParameterError(f"{channel!r} is not a clearance channel; channels: "
                             + ", ".join(clearance_channels(rigid_counterpart(model))))
    c = d[channel]
    levels = np.asarray(levels, dtype=float)
    if combination == "rice" and c["span_passing_peak"] > 0:
        m, md, e, we = _span_mean(model, case, design, channel)
        M = m.size
        w = np.concatenate([np.full(M, (1 - we) / M), np.full(M, we / M)])
        rate = np.array([mean_crossing_rate(b, c["sigma"], c["sigma_dot"],
                                            np.concatenate([m, e * m]),
                                            np.concatenate([md, e * md]), w) for b in levels])
        return 1.0 - np.exp(-d["duration"] * rate)
    b = levels - c["span_passing_peak"]
    with np.errstate(divide="ignore", invalid="ignore"):
        P = exceedance_probability(np.maximum(b, 1e-300), c["sigma"], c["nu0"], d["duration"],
                                   c["bandwidth"], method)
    return np.where(b > 0, np.clip(P, 0.0, 1.0), 1.0)
