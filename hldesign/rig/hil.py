"""Hardware-in-the-loop model of the reduced-scale rig, in CasADi.

One controller period ``dt`` (1 ms) of the loop of docs/rig.md ("Logs"):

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
period: the zero-order-hold matrix exponential of the augmented matrix
``[[A, B], [0, 0]] dt`` (scaled Taylor series in CasADi), i.e. the continuous
plant, as the spec's example logs (regenerated December 2026) were made; truth
parameters reproduce all four example logs to the sensor noise.  (The earlier
example logs used 0.1 ms semi-implicit Euler substeps, an integration error of
that generator that no real rig has; that scheme is no longer offered.)  The
exponential is a CasADi expression, differentiable with respect to every
parameter, and the whole loop is one linear map
``x+ = Phi x + Gam zg + Gn n_F``; a log is simulated with ``mapaccum``.

State (12): ``zp1, zp2, vp1, vp2`` (platforms), ``zc, th, vc, om`` (car body
translation/rotation), ``zv1, vv1, zv2, vv2`` (virtual bogies).
Outputs (5): ``zb1, zb2, F1, F2, ac``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from hldesign.errors import ParameterError
from hldesign.rig.logs import RigLog
from hldesign.rig.parameters import CANONICAL_NAMES, RigParameters

__all__ = [
    "NOISE_SIGMA",
    "OUTPUTS",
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
NX = 12


def _expm_taylor(M, order: int = 14, squarings: int = 4):
    """Matrix exponential by a scaled-and-squared Taylor series (CasADi ops)."""
    n = M.shape[0]
    Ms = M / (2.0**squarings)
    E = ca.DM.eye(n) + 0 * Ms
    term = ca.DM.eye(n) + 0 * Ms
    for k in range(1, order + 1):
        term = ca.mtimes(term, Ms) / k
        E = E + term
    for _ in range(squarings):
        E = ca.mtimes(E, E)
    return E


def loop_matrices(p, geometry: RigParameters | None = None):
    """Return the one-period loop matrices ``(Phi, Gam, Gn, C)``.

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
    Phi : casadi.SX or DM, (12, 12)
        State transition over one controller period.
    Gam : (12, 2)
        Input matrix of the commanded irregularity ``zg1, zg2`` [m].
    Gn : (12, 2)
        Input matrix of load-cell noise fed back to the controller [N].
    C : (5, 12)
        Output matrix for ``zb1, zb2, F1, F2, ac``.
    """
    g = geometry or RigParameters()
    mc, mb = p["m_carbody"], p["m_bogie"]
    ks, cs, kp, gain = p["k_secondary"], p["c_secondary"], p["k_primary"], p["loadcell_gain"]
    w, z, dt, a = g.platform_omega, g.platform_zeta, g.controller_period, g.unit_offset
    inertia = mc * g.carbody_length**2 / 12.0
    xs = (a, -a)

    A = ca.SX.zeros(8, 8)
    B = ca.SX.zeros(8, 2)
    A[0, 2] = 1
    A[1, 3] = 1
    A[4, 6] = 1
    A[5, 7] = 1
    for i in range(2):
        A[2 + i, i] = -w * w
        A[2 + i, 2 + i] = -2 * z * w
        B[2 + i, i] = w * w
    Cf = ca.SX.zeros(2, 8)  # suspension force on bogie i (towards the car body)
    for i in range(2):
        Cf[i, 4] = ks
        Cf[i, 5] = ks * xs[i]
        Cf[i, i] = -ks
        Cf[i, 6] = cs
        Cf[i, 7] = cs * xs[i]
        Cf[i, 2 + i] = -cs
    A[6, :] = -(Cf[0, :] + Cf[1, :]) / mc
    A[7, :] = -(xs[0] * Cf[0, :] + xs[1] * Cf[1, :]) / inertia
    # platform + car body over the period with the command held: exact (ZOH)
    M = ca.SX.zeros(10, 10)
    M[:8, :8] = A * dt
    M[:8, 8:] = B * dt
    E = _expm_taylor(M)
    Ad, Bd = E[:8, :8], E[:8, 8:]

    # RK4 of the virtual bogie with force and zg held: exact polynomial map.
    Mv = ca.SX.zeros(2, 2)
    Mv[0, 1] = 1
    Mv[1, 0] = -kp / mb
    Nv = ca.SX.zeros(2, 2)
    Nv[1, 0] = 1 / mb
    Nv[1, 1] = kp / mb
    h = dt
    I2 = ca.SX.eye(2)
    Mv2 = ca.mtimes(Mv, Mv)
    Mv3 = ca.mtimes(Mv2, Mv)
    P = I2 + h * Mv + h**2 * Mv2 / 2 + h**3 * Mv3 / 6 + h**4 * ca.mtimes(Mv3, Mv) / 24
    Q = h * ca.mtimes(I2 + h * Mv / 2 + h**2 * Mv2 / 6 + h**3 * Mv3 / 24, Nv)

    Phi = ca.SX.zeros(NX, NX)
    Gam = ca.SX.zeros(NX, 2)
    Gn = ca.SX.zeros(NX, 2)
    for i in range(2):
        s = 8 + 2 * i
        Phi[s:s + 2, s:s + 2] = P
        Phi[s:s + 2, :8] = ca.mtimes(Q[:, 0], gain * Cf[i, :])
        Gam[s:s + 2, i] = Q[:, 1]
        Gn[s:s + 2, i] = Q[:, 0]
    Phi[:8, :8] = Ad
    for i in range(2):  # the new bogie displacement is the command over the period
        s = 8 + 2 * i
        Phi[:8, :] = Phi[:8, :] + ca.mtimes(Bd[:, i], Phi[s, :])
        Gam[:8, :] = Gam[:8, :] + ca.mtimes(Bd[:, i], Gam[s, :])
        Gn[:8, :] = Gn[:8, :] + ca.mtimes(Bd[:, i], Gn[s, :])
    C = ca.SX.zeros(5, NX)
    C[0, 0] = 1
    C[1, 1] = 1
    C[2, :8] = gain * Cf[0, :]
    C[3, :8] = gain * Cf[1, :]
    C[4, :8] = A[6, :]
    if not _is_sym(p):
        return tuple(np.array(ca.evalf(m)) for m in (Phi, Gam, Gn, C))
    return Phi, Gam, Gn, C


def _is_sym(p) -> bool:
    return any(isinstance(v, (ca.SX, ca.MX)) for v in p.values())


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
    key = (geometry.unit_offset, geometry.carbody_length, geometry.platform_omega,
           geometry.platform_zeta, geometry.controller_period)
    if key not in _MODELS:
        _MODELS[key] = HILModel(geometry)
    return _MODELS[key]


def _pvec(params: RigParameters) -> np.ndarray:
    return np.array([getattr(params, n) for n in CANONICAL_NAMES], dtype=float)


def simulate_hil(params: RigParameters, t, zg1, zg2, force_noise=None) -> dict[str, np.ndarray]:
    """Simulate the rig loop for a commanded irregularity.

    Parameters
    ----------
    params : RigParameters
        Rig parameters (SI units); its ``controller_period`` must equal the
        sample period of ``t``.
    t : array_like
        Uniform sample times [s].
    zg1, zg2 : array_like
        Commanded irregularity under bogie 1 and 2 [m], one per sample.
    force_noise : array_like, optional
        ``(n, 2)`` load-cell noise [N] seen by the controller (fed back into
        the virtual bogies); zero if omitted.

    Returns
    -------
    dict of str to numpy.ndarray
        Noise-free channels ``zb1, zb2`` [m], ``F1, F2`` [N], ``ac`` [m/s^2]
        (the load-cell channels include ``loadcell_gain``).
    """
    t = np.asarray(t, dtype=float)
    U = np.vstack([np.asarray(zg1, float), np.asarray(zg2, float)])
    n = U.shape[1]
    if t.size != n:
        raise ParameterError(f"simulate_hil: t has {t.size} samples, zg has {n}")
    if n > 1 and not math.isclose(t[1] - t[0], params.controller_period, rel_tol=1e-6):
        raise ParameterError(
            f"simulate_hil: sample period {t[1] - t[0]!r} s differs from the controller "
            f"period {params.controller_period!r} s")
    W = np.zeros((2, n)) if force_noise is None else np.asarray(force_noise, float).T
    Phi, Gam, Gn, C = (np.asarray(m) for m in model_for(params).matrices(_pvec(params)))
    x = np.zeros(NX)
    Y = np.empty((n, 5))
    for k in range(n):  # plain loop: exact same recursion as the CasADi mapaccum
        x = Phi @ x + Gam @ U[:, k] + Gn @ W[:, k]
        Y[k] = C @ x
    return {name: Y[:, j] for j, name in enumerate(OUTPUTS)}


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
