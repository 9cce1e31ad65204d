"""Hardware-in-the-loop simulation of the reduced-scale rig, from the one rig model.

The rig is the CasADi model :func:`hldesign.model.rig.build_rig_model` composes
from the shared components (the capsule's car body and secondary units on
platform servos, the controller's virtual bogies, the load cells); this module
simulates it.  One controller period ``dt`` (1 ms) of the loop of
docs/rig.md ("Logs") (:mod:`hldesign.model.rig_loop`):

1. the controller reads the last measured load-cell forces ``F_meas`` and the
   commanded irregularity ``zg`` and advances each virtual bogie
   ``m_bogie zb'' = F_meas - k_primary (zb - zg)`` by one classical RK4 step
   with both held; the new bogie displacement is the platform command;
2. each platform follows its (held) command as a second-order system
   (``platform_omega``, ``platform_zeta``);
3. the car body (bounce + pitch, or sway + yaw) rides on two spring-dampers at
   ``+-unit_offset`` between the car-body point and the platform;
4. at the end of the period the sensors record platform displacement,
   load-cell force ``loadcell_gain * suspension force`` and car-body
   acceleration (row ``k`` of a log holds the readings after step ``k``).

Steps 2–3 are linear and time invariant and are advanced exactly over the
period: the zero-order-hold matrix exponential of the plant's Jacobians
(scaled Taylor series in CasADi), i.e. the continuous plant, as the spec's
example logs (regenerated December 2026) were made; truth parameters reproduce
all four example logs to the sensor noise.  The exponential is a CasADi
expression, differentiable with respect to every parameter, and the whole loop
is one linear map ``x+ = Phi x + Gam zg + Gn n_F``; a log is simulated with
``mapaccum``.  A plant with extra components (``simulate_hil(...,
components=...)``) is simulated the same way when it is affine, else by RK4
sub-steps.

State (12, :data:`LOOP_STATES`): ``zp1, zp2, vp1, vp2`` (platforms), ``zc, th,
vc, om`` (car body translation/rotation, ``th`` positive when the front unit
rises), ``zv1, vv1, zv2, vv2`` (virtual bogies).  Outputs (5): ``zb1, zb2, F1,
F2, ac``.  Vertical and lateral loops have the same equations (sway + yaw in
place of bounce + pitch), so the matrices are those of the vertical rig model.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from hldesign.errors import ParameterError
from hldesign.model.rig import build_rig_model
from hldesign.model.rig_loop import (
    EXACT_NORM_LIMIT,
    affine_loop,
    exact_step_norm,
    expm_taylor,
    is_affine,
    loop_state_names,
    tick_function,
)
from hldesign.rig.logs import RigLog
from hldesign.rig.parameters import CANONICAL_NAMES, RigParameters

__all__ = [
    "NOISE_SIGMA",
    "OUTPUTS",
    "LOOP_STATES",
    "HILModel",
    "loop_matrices",
    "simulate_hil",
    "simulate_sensitivities",
    "synthetic_log",
    "synthetic_irregularity",
    "peak_frequency",
    "three_mass_frequencies",
    "loop_modes",
    "frequency_response",
]

#: Measured outputs, in model order.
OUTPUTS = ("zb1", "zb2", "F1", "F2", "ac")
#: Sensor noise standard deviations of the spec [m, m, N, N, m/s^2].
NOISE_SIGMA = {"zb1": 1e-6, "zb2": 1e-6, "F1": 9.8e-3, "F2": 9.8e-3, "ac": 2e-3}
#: Loop state order of this module: ``(rig model state, sign)`` (the rig model's
#: ``carbody_pitch`` is positive nose down, ``th`` here nose up).
LOOP_STATES = (("platform_front", 1.0), ("platform_rear", 1.0),
               ("platform_front_rate", 1.0), ("platform_rear_rate", 1.0),
               ("carbody_vertical", 1.0), ("carbody_pitch", -1.0),
               ("carbody_vertical_rate", 1.0), ("carbody_pitch_rate", -1.0),
               ("bogie_front", 1.0), ("bogie_front_rate", 1.0),
               ("bogie_rear", 1.0), ("bogie_rear_rate", 1.0))
NX = len(LOOP_STATES)
#: Rig-model parameters that are fixed geometry/servo data here (RigParameters fields).
_FIXED = ("carbody_length", "platform_omega", "platform_zeta")

_expm_taylor = expm_taylor  # old name, kept for callers


def _geometry_key(g: RigParameters) -> tuple:
    return (g.unit_offset, g.carbody_length, g.platform_omega, g.platform_zeta,
            g.controller_period)


_LOOPS: dict[tuple, tuple] = {}


def _loop(geometry: RigParameters):
    """``(rig model, affine loop Function, T)``: ``T`` maps rig-model states to :data:`NX`."""
    key = _geometry_key(geometry)
    if key not in _LOOPS:
        rig = build_rig_model(geometry, "vertical")
        names = loop_state_names(rig)
        T = np.zeros((NX, len(names)))
        for i, (n, s) in enumerate(LOOP_STATES):
            T[i, names.index(n)] = s
        _LOOPS[key] = (rig, affine_loop(rig), T)
    return _LOOPS[key]


def _joint(rig, p, geometry: RigParameters):
    """Joint rig-model parameter vector from canonical ``p`` and the fixed geometry."""
    vals = [p[n] if n in p else getattr(geometry, n) for n in rig.parameter_names]
    if any(isinstance(v, (ca.SX, ca.MX)) for v in vals):
        return ca.vertcat(*vals)
    return np.array(vals, dtype=float)


def loop_matrices(p, geometry: RigParameters | None = None):
    """Return the one-period loop matrices ``(Phi, Gam, Gn, C)``.

    Derived from the rig model (:func:`hldesign.model.rig.build_rig_model`,
    :func:`hldesign.model.rig_loop.affine_loop`), states in :data:`LOOP_STATES` order.

    Parameters
    ----------
    p : dict
        Values (floats or CasADi expressions) of the six canonical parameters
        (:data:`hldesign.rig.parameters.CANONICAL_NAMES`, SI units).
    geometry : RigParameters, optional
        Source of the fixed geometry/platform/controller data (unit offset
        [m], plate length [m], platform frequency [rad/s] and damping [-],
        controller period [s]); design values if omitted.

    Returns
    -------
    Phi : casadi.SX or numpy.ndarray, (12, 12)
        State transition over one controller period.
    Gam : (12, 2)
        Input matrix of the commanded irregularity ``zg1, zg2`` [m].
    Gn : (12, 2)
        Input matrix of load-cell noise fed back to the controller [N].
    C : (5, 12)
        Output matrix for ``zb1, zb2, F1, F2, ac``.
    """
    g = geometry or RigParameters()
    rig, loop, T = _loop(g)
    pj = _joint(rig, {n: p[n] for n in CANONICAL_NAMES}, g)
    Phi, Gam, Gn, _, _, C, _, _ = loop(pj)
    if isinstance(pj, np.ndarray):
        Phi, Gam, Gn, C = (np.array(m) for m in (Phi, Gam, Gn, C))
        return T @ Phi @ T.T, T @ Gam, T @ Gn, C @ T.T
    Td = ca.DM(T)
    return (ca.mtimes([Td, Phi, Td.T]), ca.mtimes(Td, Gam), ca.mtimes(Td, Gn),
            ca.mtimes(C, Td.T))


class HILModel:
    """CasADi functions of the rig loop for a given geometry.

    Attributes
    ----------
    matrices : casadi.Function
        ``p (6) -> Phi, Gam, Gn, C``; ``p`` in :data:`CANONICAL_NAMES` order.
    step : casadi.Function
        ``(x, zg, n_F, Phi, Gam, Gn) -> x+``.
    sensitivities : casadi.Function
        ``p -> Phi, Gam, C, dPhi, dGam, dC``: the matrices and the Jacobians of
        their column-major ``vec`` with respect to ``p`` (used by
        :func:`simulate_sensitivities`).
    """

    def __init__(self, geometry: RigParameters | None = None):
        self.geometry = geometry or RigParameters()
        psym = ca.SX.sym("p", len(CANONICAL_NAMES))
        pdict = {n: psym[i] for i, n in enumerate(CANONICAL_NAMES)}
        Phi, Gam, Gn, C = loop_matrices(pdict, self.geometry)
        self.matrices = ca.Function("hil_matrices", [psym], [Phi, Gam, Gn, C],
                                    ["p"], ["Phi", "Gam", "Gn", "C"])
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("zg", 2)
        w = ca.SX.sym("nF", 2)
        Ph = ca.SX.sym("Phi", NX, NX)
        Ga = ca.SX.sym("Gam", NX, 2)
        Gw = ca.SX.sym("Gn", NX, 2)
        xn = ca.mtimes(Ph, x) + ca.mtimes(Ga, u) + ca.mtimes(Gw, w)
        self.step = ca.Function("hil_step", [x, u, w, Ph, Ga, Gw], [xn])
        jac = [ca.jacobian(ca.vec(m), psym) for m in (Phi, Gam, C)]
        self.sensitivities = ca.Function("hil_sens", [psym], [Phi, Gam, C] + jac,
                                         ["p"], ["Phi", "Gam", "C", "dPhi", "dGam", "dC"])
        self._sims: dict[int, ca.Function] = {}

    def simulator(self, n: int) -> ca.Function:
        """Return ``sim(p, ZG (2 x n), NF (2 x n)) -> Y (5 x n)`` (MX, differentiable)."""
        if n not in self._sims:
            acc = self.step.mapaccum("hil_acc", n)
            p = ca.MX.sym("p", len(CANONICAL_NAMES))
            U = ca.MX.sym("ZG", 2, n)
            W = ca.MX.sym("NF", 2, n)
            Phi, Gam, Gn, C = self.matrices(p)
            X = acc(ca.MX.zeros(NX, 1), U, W, Phi, Gam, Gn)
            Y = ca.mtimes(C, X)
            self._sims[n] = ca.Function(f"hil_sim_{n}", [p, U, W], [Y], ["p", "ZG", "NF"], ["Y"])
        return self._sims[n]


_MODELS: dict[tuple, HILModel] = {}


def model_for(geometry: RigParameters) -> HILModel:
    """Cached :class:`HILModel` for the geometry of ``geometry``."""
    key = _geometry_key(geometry)
    if key not in _MODELS:
        _MODELS[key] = HILModel(geometry)
    return _MODELS[key]


def _pvec(params: RigParameters) -> np.ndarray:
    return np.array([getattr(params, n) for n in CANONICAL_NAMES], dtype=float)


def _linear_run(Phi, Gam, Gn, U, W, d=None):
    x = np.zeros(Phi.shape[0])
    X = np.empty((U.shape[1], Phi.shape[0]))
    GU = (Gam @ U + Gn @ W).T
    if d is not None:
        GU = GU + d
    for k in range(U.shape[1]):  # plain loop: exact same recursion as the CasADi mapaccum
        x = Phi @ x + GU[k]
        X[k] = x
    return X


def _check_stiffness(rig, pj, caller: str = "simulate_hil") -> None:
    """Refuse a plant too stiff for the exact step over one controller period
    (the message names ``caller``)."""
    norm = exact_step_norm(rig, pj)
    if norm > EXACT_NORM_LIMIT:
        raise ParameterError(
            f"{caller}: the plant is too stiff for the exact step over one controller "
            f"period (spectral radius of A dt = {norm:.3g} > {EXACT_NORM_LIMIT:g}); use a "
            "shorter controller period")


def _simulate_components(params, U, W, components, extra_parameters, direction, substeps,
                         outputs):
    """The loop of the rig model with ``components`` added: exact when affine, else RK4."""
    rig = build_rig_model(params, direction, extra_components=components,
                          extra_parameters=extra_parameters)
    pj = rig.parameter_vector()
    n = U.shape[1]
    nw = len(rig.exogenous_inputs)
    xu = ca.vertcat(rig.plant.x, rig.plant.u)
    if is_affine(rig.plant.xdot, xu) and is_affine(
            ca.vertcat(*[rig.plant.outputs[c] for c in outputs]), xu):
        _check_stiffness(rig, pj)
        Phi, Gam, Gn, _, d, C, _, y0 = (np.array(m) for m in affine_loop(rig, outputs)(pj))
        X = _linear_run(Phi, Gam, Gn, U, W, d.ravel())
        return X @ C.T + y0.ravel()
    tick = tick_function(rig, "rk4", substeps, outputs)
    run = tick.mapaccum("rig_run", n, [0], [0])
    _, Y = run(np.zeros(rig.plant.nx + rig.controller.nx), U, W, np.zeros((nw, n)), pj)
    return np.array(Y).T


def simulate_hil(params: RigParameters, t, zg1, zg2, force_noise=None, components=(),
                 extra_parameters=None, direction: str = "vertical",
                 substeps: int = 10, outputs=(), decimation: int = 1) -> dict[str, np.ndarray]:
    """Simulate the rig loop for a commanded irregularity.

    Parameters
    ----------
    params : RigParameters
        Rig parameters (SI units); its ``controller_period`` must equal the
        sample period of ``t`` divided by ``decimation``.
    t : array_like
        Uniform sample times [s].
    zg1, zg2 : array_like
        Commanded irregularity under bogie 1 and 2 [m], one per sample.
    force_noise : array_like, optional
        ``(n, 2)`` load-cell noise [N] seen by the controller (fed back into
        the virtual bogies); zero if omitted.
    components : sequence of Component, optional
        Extra plant components (:func:`hldesign.model.rig.build_rig_model`), e.g.
        an actuator or friction between car body and platforms; the loop is then
        built from the rig model with them (exact if the plant stays affine,
        else ``substeps`` RK4 steps per period).
    extra_parameters : Mapping[str, float], optional
        Values of the parameters the extra components declare (SI units).
    direction : {"vertical", "lateral"}
        Layout of the rig model with extra components (the default loop's
        equations are the same in both directions).
    substeps : int
        RK4 steps per controller period for a non-affine plant.
    outputs : sequence of str, optional
        Further outputs of the rig model's plant to return (e.g.
        ``disp_carbody_vertical`` [m]), read like the channels.
    decimation : int
        Controller ticks per sample of ``t`` (a log whose ``controller_rate_hz`` is
        ``decimation`` times its ``sample_rate_hz``): ``zg`` and ``force_noise``
        are held over each sample, and row ``k`` holds the readings at the end of
        sample ``k``.

    Returns
    -------
    dict of str to numpy.ndarray
        Noise-free channels ``zb1, zb2`` [m], ``F1, F2`` [N], ``ac`` [m/s^2]
        (the load-cell channels include ``loadcell_gain``), and ``outputs``.
    """
    t = np.asarray(t, dtype=float)
    U = np.vstack([np.asarray(zg1, float), np.asarray(zg2, float)])
    n = U.shape[1]
    if t.size != n:
        raise ParameterError(f"simulate_hil: t has {t.size} samples, zg has {n}")
    D = decimation
    if isinstance(D, bool) or not isinstance(D, (int, np.integer)) or D < 1:
        raise ParameterError(f"simulate_hil: decimation {D!r} is not a positive integer")
    if n > 1 and not math.isclose(t[1] - t[0], D * params.controller_period, rel_tol=1e-6):
        raise ParameterError(
            f"simulate_hil: sample period {t[1] - t[0]!r} s differs from {D} x the "
            f"controller period {params.controller_period!r} s")
    W = np.zeros((2, n)) if force_noise is None else np.asarray(force_noise, float).T
    if D > 1:  # zero-order hold of the samples over the controller ticks
        U, W = np.repeat(U, D, axis=1), np.repeat(W, D, axis=1)
    names = list(OUTPUTS) + [o for o in outputs if o not in OUTPUTS]
    if components or len(names) > len(OUTPUTS):
        Y = _simulate_components(params, U, W, components, extra_parameters, direction,
                                 substeps, names)
    else:
        rig = _loop(params)[0]
        _check_stiffness(rig, _joint(rig, params.canonical(), params))
        Phi, Gam, Gn, C = (np.asarray(m) for m in model_for(params).matrices(_pvec(params)))
        Y = _linear_run(Phi, Gam, Gn, U, W) @ C.T
    Y = Y[D - 1::D]
    return {name: Y[:, j] for j, name in enumerate(names)}


def simulate_sensitivities(model: HILModel, pvec, U, free_idx):
    """Outputs and their parameter sensitivities for a commanded irregularity.

    The loop is linear in the state, so the forward sensitivities
    ``s_j = dx/dp_j`` obey the linear recursion
    ``s_j+ = Phi s_j + dPhi_j x + dGam_j zg`` and are propagated together with
    the state (one augmented linear system, forward mode, one pass).

    Parameters
    ----------
    model : HILModel
    pvec : array_like, (6,)
        Canonical parameters (SI units) in :data:`CANONICAL_NAMES` order.
    U : numpy.ndarray, (2, n)
        Commanded irregularity ``zg1, zg2`` [m].
    free_idx : sequence of int
        Indices (into ``pvec``) of the parameters to differentiate.

    Returns
    -------
    Y : numpy.ndarray, (5, n)
        Noise-free outputs ``zb1, zb2, F1, F2, ac``.
    dY : numpy.ndarray, (len(free_idx), 5, n)
        ``dY[j] = dY / dp[free_idx[j]]``.
    """
    out = model.sensitivities(np.asarray(pvec, float))
    Phi, Gam, C = (np.array(m) for m in out[:3])
    dPhi, dGam, dC = (np.array(m) for m in out[3:])
    nf = len(free_idx)
    na = NX * (1 + nf)
    Aa = np.zeros((na, na))
    Ba = np.zeros((na, 2))
    Aa[:NX, :NX] = Phi
    Ba[:NX] = Gam
    for j, i in enumerate(free_idx):
        b = slice(NX * (j + 1), NX * (j + 2))
        Aa[b, :NX] = dPhi[:, i].reshape(NX, NX, order="F")
        Aa[b, b] = Phi
        Ba[b] = dGam[:, i].reshape(NX, 2, order="F")
    U = np.asarray(U, float)
    n = U.shape[1]
    BU = Ba @ U
    X = np.empty((na, n))
    x = np.zeros(na)
    AaT = np.ascontiguousarray(Aa)
    for k in range(n):
        x = AaT @ x + BU[:, k]
        X[:, k] = x
    Xs = X[:NX]
    Y = C @ Xs
    dY = np.empty((nf, 5, n))
    for j, i in enumerate(free_idx):
        dY[j] = dC[:, i].reshape(5, NX, order="F") @ Xs + C @ X[NX * (j + 1):NX * (j + 2)]
    return Y, dY


def synthetic_irregularity(direction: str, duration: float, seed: int, gain: float = 1.0,
                           delayed: bool = False, scale: float = 0.1,
                           speed_kmh: float = 1000.0, dt: float = 1e-3,
                           n_components: int = 2000, ramp: float = 0.5,
                           bogie_spacing: float = 18.0):
    """Commanded rig irregularity as the spec's example logs were made.

    German high-speed low-interference spectrum (vertical profile or
    alignment), wavelengths 1–300 m at full scale, ``n_components``
    random-phase cosines, traversed at ``speed_kmh`` full scale, scaled to the
    rig (amplitude x ``scale``, time x sqrt(``scale``)), times ``gain``, with a
    linear ramp of ``ramp`` seconds at both ends.

    Returns
    -------
    t, zg1, zg2 : numpy.ndarray
        Times [s] and irregularity under bogie 1 and 2 [m].
    """
    from hldesign.irregularity import GermanHighSpeedPSD, synthesize

    comp = "vertical" if direction == "vertical" else "alignment"
    prof = synthesize(GermanHighSpeedPSD("low", comp), 1.0, 300.0, n_components, seed, gain)
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    v_full = speed_kmh / 3.6
    x_full = v_full * t / math.sqrt(scale)  # rig time -> full-scale time -> position
    env = np.clip(np.minimum(t, t[-1] - t) / ramp, 0.0, 1.0) if ramp > 0 else np.ones(n)
    zg1 = scale * np.asarray(prof(x_full)) * env
    if delayed:
        zg2 = scale * np.asarray(prof(x_full - bogie_spacing)) * env
    else:
        zg2 = zg1.copy()
    return t, zg1, zg2


def synthetic_log(params: RigParameters, direction: str, duration: float = 10.0,
                  seed: int = 0, irregularity_gain: float = 1.0, delayed: bool = False,
                  noise: dict[str, float] | None = None, feedback_noise: bool = False,
                  note: str = "synthetic") -> RigLog:
    """Generate a rig log as the spec describes.

    Parameters
    ----------
    params : RigParameters
        Parameters of the simulated rig (SI units).
    direction : {"vertical", "lateral"}
        Direction of the run.
    duration : float
        Length of the run [s].
    seed : int
        Seed of both the irregularity phases and the sensor noise.
    irregularity_gain : float
        Amplitude factor on the irregularity [-].
    delayed : bool
        Feed the rear bogie the front's irregularity delayed by 18 m full scale.
    noise : dict, optional
        Sensor noise standard deviations per channel (defaults
        :data:`NOISE_SIGMA`: 1 µm, 9.8 mN, 2 mm/s^2).
    feedback_noise : bool
        Whether the controller sees the noisy load-cell reading (as on the
        real rig) or the noise-free force.

    Returns
    -------
    RigLog
    """
    if direction not in ("vertical", "lateral"):
        raise ParameterError(f"synthetic_log: bad direction {direction!r}")
    sig = dict(NOISE_SIGMA, **(noise or {}))
    t, zg1, zg2 = synthetic_irregularity(direction, duration, seed, irregularity_gain,
                                         delayed=delayed, dt=params.controller_period)
    rng = np.random.default_rng(seed + 7919)
    n = t.size
    nF = np.column_stack([rng.normal(0, sig["F1"], n), rng.normal(0, sig["F2"], n)])
    # the noise on the reading of step k is what the controller uses at step k+1
    fb = np.vstack([np.zeros((1, 2)), nF[:-1]]) if feedback_noise else None
    y = simulate_hil(params, t, zg1, zg2, force_noise=fb)
    out = {}
    for name in OUTPUTS:
        e = nF[:, int(name[-1]) - 1] if name in ("F1", "F2") else rng.normal(0, sig[name], n)
        out[name] = y[name] + e
    meta = {"format": "hldesign-rig-log 1", "direction": direction, "scale": "0.1",
            "sample_rate_hz": f"{1.0 / params.controller_period:g}",
            "speed_kmh_full_scale": "1000", "note": note}
    return RigLog(t=t, zg1=zg1, zg2=zg2, direction=direction,
                  sample_rate_hz=1.0 / params.controller_period, metadata=meta, scale=0.1,
                  speed_kmh_full_scale=1000.0, note=note, **out)


def peak_frequency(x: np.ndarray, dt: float, fmin: float = 1.0, fmax: float = 20.0) -> float:
    """Frequency of the largest FFT amplitude of ``x`` in ``[fmin, fmax]`` [Hz].

    Refined by parabolic interpolation of the log amplitude around the peak bin.
    """
    x = np.asarray(x, float) - np.mean(x)
    X = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    f = np.fft.rfftfreq(x.size, dt)
    sel = np.nonzero((f >= fmin) & (f <= fmax))[0]
    k = sel[np.argmax(X[sel])]
    if 0 < k < X.size - 1:
        a, b, c = np.log(X[k - 1:k + 2] + 1e-300)
        delta = 0.5 * (a - c) / (a - 2 * b + c)
        return float(f[k] + delta * (f[1] - f[0]))
    return float(f[k])


def three_mass_frequencies(params: RigParameters, rigid_pitch: bool = False) -> np.ndarray:
    """Undamped natural frequencies of seed eq. 5 (corrected) [Hz].

    Car body ``m_c``, bogies ``m_b`` on ``k_primary``, secondary springs
    ``k_secondary`` (rear levitation term ``k_lev2 (z_b2 - z_g2)``).  With
    ``rigid_pitch`` the car body also pitches (units at +-``unit_offset``).
    """
    mc, mb, ks, kp = params.m_carbody, params.m_bogie, params.k_secondary, params.k_primary
    if not rigid_pitch:
        M = np.diag([mc, mb, mb])
        K = np.array([[2 * ks, -ks, -ks], [-ks, ks + kp, 0], [-ks, 0, ks + kp]])
    else:
        a = params.unit_offset
        M = np.diag([mc, params.inertia, mb, mb])
        K = np.array([[2 * ks, 0, -ks, -ks], [0, 2 * ks * a * a, -ks * a, ks * a],
                      [-ks, -ks * a, ks + kp, 0], [-ks, ks * a, 0, ks + kp]])
    lam = np.linalg.eigvals(np.linalg.solve(M, K)).real
    return np.sort(np.sqrt(lam)) / (2 * np.pi)


def loop_modes(params: RigParameters) -> list[tuple[float, float]]:
    """Natural frequencies [Hz] and damping ratios [-] of the sampled loop.

    From the eigenvalues ``mu`` of the one-period map ``Phi``:
    ``s = log(mu) / dt``, ``f = |Im s| / 2 pi``, ``zeta = -Re s / |s|``;
    sorted by frequency, one entry per complex pair.
    """
    Phi, _, _, _ = loop_matrices(params.canonical(), params)
    s = np.log(np.linalg.eigvals(Phi).astype(complex)) / params.controller_period
    s = s[s.imag > 1e-9]
    modes = sorted((float(abs(x.imag) / (2 * np.pi)), float(-x.real / abs(x))) for x in s)
    return modes


def frequency_response(params: RigParameters, f, delay: float = 0.0) -> dict[str, np.ndarray]:
    """Complex response of each output to the irregularity at frequencies ``f`` [Hz].

    Both bogies see the same irregularity, the rear one ``delay`` seconds later
    (0: simultaneous, as in the seed's runs).  Units: m/m, N/m, (m/s^2)/m.
    """
    Phi, Gam, _, C = loop_matrices(params.canonical(), params)
    dt = params.controller_period
    out = {c: np.empty(len(np.atleast_1d(f)), complex) for c in OUTPUTS}
    for i, fi in enumerate(np.atleast_1d(f)):
        zi = np.exp(1j * 2 * np.pi * fi * dt)
        u = np.array([1.0, np.exp(-1j * 2 * np.pi * fi * delay)])
        x = np.linalg.solve(zi * np.eye(NX) - Phi, Gam @ u)
        y = zi * (C @ x)  # readings after the step
        for j, c in enumerate(OUTPUTS):
            out[c][i] = y[j]
    return out
