"""Optimal experiment design for the rig: which irregularity identifies ``c_secondary`` best.

A planned rig run is a commanded irregularity ``zg1(t), zg2(t)``.  Under the
output-error model of :mod:`hldesign.identification.identify` (the command drives the
loop exactly; ``zb1, zb2, F1, F2, ac`` carry white Gaussian sensor noise of the
spec, 1 µm, 9.8 mN, 2 mm/s^2) the Fisher information of the free parameters is

    F = J^T W J,   W = diag(1 / sigma_channel^2),

with ``J`` the sensitivities of the predicted channels to the parameters, from
:func:`hldesign.rig.hil.simulate_sensitivities` (the same recursion the
Gauss–Newton solver of :func:`hldesign.identification.identify.identify` uses).  The
Cramér–Rao bound is ``var(c_hat) >= (F^-1)_cc``.

The loop is linear in ``zg``, so ``J`` is linear in the input and ``F`` is a
quadratic form in the input amplitudes: scaling an excitation by ``g`` scales
``F`` by ``g^2`` and the standard errors by ``1/g``.  The unconstrained
optimum is therefore "as large as possible"; what decides the design are the
platform limits (:mod:`hldesign.rig.stewart`, seed 001 Table 2: workspace
±5 mm, stroke ±10 mm, actuator force 70 N r.m.s. / 210 N peak) and the
platform bandwidth (~20 Hz; the excitation is kept below ``f_max``).

Excitation families
-------------------
* :func:`german_excitation` — the seed's: German low-interference spectrum at
  1000 km/h full scale, scaled to the rig (x0.1 amplitude, x sqrt(0.1) time),
  times a gain (gain 1 = the seed's excitation); one design variable.
* :func:`multisine_excitation` — ``sum_k a_k cos(2 pi f_k t + phi_k)`` on a
  frequency grid (default 0.5–20 Hz every 0.5 Hz, Schroeder phases), same
  0.5 s end ramps; the amplitudes are the design variables.

For a multisine the channels and sensitivities are linear in ``a``: one
sensitivity simulation per grid frequency gives ``Y = sum a_k Y_k`` and
``dY = sum a_k dY_k`` exactly (transients, ramps and all), hence
``F(a) = sum_kl a_k a_l G_kl`` with ``G_kl = dY_k^T W dY_l``, and the platform
quantities are affine in ``a`` (displacement, stroke and actuator force
linearised about the home pose: leg force = ``M (static + axis force)``),
the r.m.s. force quadratic.

:func:`optimise_multisine` minimises ``log (F^-1)_cc`` (A-optimal for one
parameter, ``criterion="A"``) or ``-log det F`` (D-optimal on all free
parameters, ``criterion="D"``) over ``a >= 0`` with those constraints, by
IPOPT through CasADi (exact Hessian of a 40-variable problem with a few
thousand linear rows; a cutting-plane loop adds the samples where the
full-rate trajectory violates a limit), and finally scales the design down,
if necessary, until :func:`hldesign.rig.stewart.check_trajectory` (exact
kinematics and statics, every sample) passes.  See ``docs/experiment_design.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hldesign.errors import ParameterError, SolverError
from hldesign.identification.result import DEFAULT_FREE
from hldesign.rig.hil import (
    NOISE_SIGMA,
    OUTPUTS,
    model_for,
    simulate_hil,
    simulate_sensitivities,
    synthetic_irregularity,
)
from hldesign.rig.logs import RigLog
from hldesign.rig.parameters import CANONICAL_NAMES, RigParameters, gravity
from hldesign.rig.stewart import (
    PlatformLimits,
    StewartGeometry,
    actuator_forces,
    check_trajectory,
    jacobian,
)

__all__ = [
    "Excitation",
    "DesignResult",
    "fisher_information",
    "standard_errors",
    "german_excitation",
    "multisine_excitation",
    "schroeder_phases",
    "platform_reports",
    "platform_ok",
    "largest_scale",
    "optimise_multisine",
    "noisy_log",
    "monte_carlo",
]


# ----------------------------------------------------------------------------
# Excitations
# ----------------------------------------------------------------------------
@dataclass
class Excitation:
    """A planned rig run: commanded irregularity under both bogies.

    Attributes
    ----------
    name : str
        Label.
    t, zg1, zg2 : numpy.ndarray
        Sample times [s] and commanded irregularity [m].
    info : dict
        How it was made (family, gain, frequencies, amplitudes, ...).
    """

    name: str
    t: np.ndarray
    zg1: np.ndarray
    zg2: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def U(self) -> np.ndarray:
        """``(2, n)`` input array."""
        return np.vstack([self.zg1, self.zg2])

    def scaled(self, s: float, name: str | None = None) -> Excitation:
        """The same excitation with every amplitude multiplied by ``s``."""
        info = dict(self.info)
        info["scale"] = info.get("scale", 1.0) * s
        if "gain" in info:
            info["gain"] = info["gain"] * s
        if "amplitudes" in info:
            info["amplitudes"] = [a * s for a in info["amplitudes"]]
        return Excitation(name or self.name, self.t, s * self.zg1, s * self.zg2, info)


def _envelope(t: np.ndarray, ramp: float) -> np.ndarray:
    if ramp <= 0:
        return np.ones_like(t)
    return np.clip(np.minimum(t, t[-1] - t) / ramp, 0.0, 1.0)


def german_excitation(gain: float = 1.0, duration: float = 10.0, seed: int = 0,
                      direction: str = "vertical", dt: float = 1e-3) -> Excitation:
    """The seed's excitation: German low-interference spectrum x ``gain``.

    Same as the spec's example logs (:func:`hldesign.rig.hil.synthetic_irregularity`):
    1000 km/h full scale, amplitude x0.1 and time x sqrt(0.1), wavelengths
    1–300 m full scale, 0.5 s end ramps, both bogies at once.
    """
    t, z1, z2 = synthetic_irregularity(direction, duration, seed, gain, dt=dt)
    return Excitation(f"German low x{gain:g}", t, z1, z2,
                      {"family": "german-low", "gain": float(gain), "seed": int(seed),
                       "duration_s": float(duration), "direction": direction})


def schroeder_phases(n: int) -> np.ndarray:
    """Schroeder phases ``-pi k (k - 1) / n`` (low crest factor for a flat multisine)."""
    k = np.arange(1, n + 1)
    return -np.pi * k * (k - 1) / n


def multisine_excitation(freqs, amplitudes, phases=None, duration: float = 10.0,
                         dt: float = 1e-3, ramp: float = 0.5, name: str = "multisine"
                         ) -> Excitation:
    """``zg1 = zg2 = env(t) sum_k a_k cos(2 pi f_k t + phi_k)`` [m].

    ``env`` is the 0.5 s linear ramp at both ends used for the seed's runs.
    """
    freqs = np.asarray(freqs, float)
    amps = np.asarray(amplitudes, float)
    if freqs.shape != amps.shape:
        raise ParameterError("multisine_excitation: freqs and amplitudes differ in length")
    ph = schroeder_phases(freqs.size) if phases is None else np.asarray(phases, float)
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    z = _envelope(t, ramp) * (amps[None, :] * np.cos(2 * np.pi * t[:, None] * freqs[None, :]
                                                    + ph[None, :])).sum(axis=1)
    return Excitation(name, t, z, z.copy(),
                      {"family": "multisine", "frequencies_hz": freqs.tolist(),
                       "amplitudes": amps.tolist(), "phases": ph.tolist(),
                       "duration_s": float(duration), "ramp_s": float(ramp)})


# ----------------------------------------------------------------------------
# Fisher information
# ----------------------------------------------------------------------------
def _weights(sigma) -> np.ndarray:
    sig = dict(NOISE_SIGMA, **(sigma or {}))
    return np.array([1.0 / sig[c] for c in OUTPUTS])


def _free_idx(free) -> list[int]:
    unknown = [n for n in free if n not in CANONICAL_NAMES]
    if unknown:
        raise ParameterError(f"experiment design: unknown parameter(s) {unknown}")
    return [CANONICAL_NAMES.index(n) for n in free]


def _sens(params: RigParameters, U: np.ndarray, free):
    pv = np.array([getattr(params, n) for n in CANONICAL_NAMES], float)
    return simulate_sensitivities(model_for(params), pv, U, _free_idx(free))


def fisher_information(params: RigParameters, excitation: Excitation, free=DEFAULT_FREE,
                       sigma: dict | None = None, return_outputs: bool = False):
    """Fisher information ``J^T W J`` of ``free`` for a planned run.

    Parameters
    ----------
    params : RigParameters
        Parameter values at which the (local) design is evaluated.
    excitation : Excitation
        Commanded irregularity.
    free : sequence of str
        Free parameters (canonical names), in matrix order.
    sigma : dict, optional
        Sensor noise per channel (default the spec's).
    return_outputs : bool
        Also return the noise-free channels ``Y`` (5, n).

    Returns
    -------
    numpy.ndarray, (p, p)
        Fisher information in SI units of the parameters.
    """
    Y, dY = _sens(params, excitation.U, free)
    w = _weights(sigma)[:, None]
    J = np.stack([(dY[j] * w).ravel() for j in range(len(free))], axis=1)
    F = J.T @ J
    return (F, Y) if return_outputs else F


def standard_errors(F: np.ndarray, free=DEFAULT_FREE) -> dict[str, float]:
    """Cramér–Rao standard errors ``sqrt(diag F^-1)`` per parameter."""
    C = np.linalg.inv(F)
    return {n: float(math.sqrt(C[i, i])) for i, n in enumerate(free)}


# ----------------------------------------------------------------------------
# Platform limits
# ----------------------------------------------------------------------------
def _axis(direction: str) -> int:
    return 2 if direction == "vertical" else 1


def platform_reports(params: RigParameters, excitation: Excitation, direction: str = "vertical",
                     limits: PlatformLimits | None = None,
                     geometry: StewartGeometry | None = None, static_load: float | None = None,
                     moving_mass: float = 0.0, Y: np.ndarray | None = None):
    """:func:`check_trajectory` of both platforms for the simulated (noise-free) run.

    Pose: the simulated platform displacement ``zb`` along the run's axis.
    Wrench, as ``hldesign rig check`` builds it: the static share of the
    car-body weight ``g m_c / 2`` in z, minus the load-cell (suspension)
    force, plus ``moving_mass`` times the platform acceleration along the axis.
    """
    if Y is None:
        sim = simulate_hil(params, excitation.t, excitation.zg1, excitation.zg2)
        Y = np.vstack([sim[c] for c in OUTPUTS])
    t = excitation.t
    axis = _axis(direction)
    static = 0.5 * gravity() * params.m_carbody if static_load is None else static_load
    reports = []
    for k in range(2):
        zb, force = Y[k], Y[2 + k] / params.loadcell_gain  # true suspension force
        poses = np.zeros((t.size, 6))
        poses[:, axis] = zb
        wrench = np.zeros((t.size, 6))
        wrench[:, 2] = static
        wrench[:, axis] += -force
        if moving_mass:
            dt = t[1] - t[0]
            wrench[:, axis] += moving_mass * np.gradient(np.gradient(zb, dt), dt)
        reports.append(check_trajectory(t, poses, geometry=geometry, wrench_trajectory=wrench,
                                        limits=limits))
    return reports


def platform_ok(reports) -> bool:
    """Whether every platform report is free of violations."""
    return all(r.ok for r in reports)


def largest_scale(params: RigParameters, excitation: Excitation, direction: str = "vertical",
                  limits: PlatformLimits | None = None, geometry: StewartGeometry | None = None,
                  static_load: float | None = None, moving_mass: float = 0.0,
                  rel_tol: float = 1e-4) -> float:
    """Largest factor ``s`` such that ``s * excitation`` passes every platform check.

    The channels are linear in the input, so one simulation suffices; the
    checks (exact kinematics and statics) are bisected on ``s``.
    """
    sim = simulate_hil(params, excitation.t, excitation.zg1, excitation.zg2)
    Y = np.vstack([sim[c] for c in OUTPUTS])

    def ok(s):
        return platform_ok(platform_reports(params, excitation, direction, limits, geometry,
                                            static_load, moving_mass, Y=s * Y))
    if not ok(0.0):
        raise ParameterError("largest_scale: the static load alone violates a platform limit")
    lo, hi = 0.0, 1.0
    while ok(hi):
        lo, hi = hi, 2 * hi
        if hi > 1e9:
            raise ParameterError("largest_scale: no platform limit binds")
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


# ----------------------------------------------------------------------------
# Optimisation over multisine amplitudes
# ----------------------------------------------------------------------------
@dataclass
class DesignResult:
    """Outcome of :func:`optimise_multisine`.

    Attributes
    ----------
    excitation : Excitation
        Optimised (and limit-checked) excitation.
    fisher : numpy.ndarray
        Its Fisher information (SI units of ``free``).
    stderr : dict
        Cramér–Rao standard errors.
    criterion, target : str
        ``"A"`` (variance of ``target``) or ``"D"``.
    frequencies, amplitudes : numpy.ndarray
        Grid [Hz] and optimised command amplitudes [m].
    platform_amplitudes : numpy.ndarray
        Steady-state platform (zb) amplitude of each component [m].
    scale_back : float
        Factor applied after IPOPT to pass the exact check (1 if not needed).
    status : str
        IPOPT return status of the last round.
    rounds : int
        Cutting-plane rounds.
    reports : list
        :class:`hldesign.rig.stewart.PlatformCheckReport` of both platforms.
    """

    excitation: Excitation
    fisher: np.ndarray
    stderr: dict
    criterion: str
    target: str
    frequencies: np.ndarray
    amplitudes: np.ndarray
    platform_amplitudes: np.ndarray
    scale_back: float
    status: str
    rounds: int
    reports: list


def _basis(params, freqs, phases, duration, dt, ramp, free):
    """Unit-amplitude responses of each grid component: ``Y_k`` (K,5,n), ``dY_k`` (K,p,5,n)."""
    Ys, dYs = [], []
    for f, ph in zip(freqs, phases, strict=True):
        ex = multisine_excitation([f], [1.0], [ph], duration, dt, ramp)
        Y, dY = _sens(params, ex.U, free)
        Ys.append(Y)
        dYs.append(dY)
    return np.array(Ys), np.array(dYs)


def optimise_multisine(params: RigParameters, free=DEFAULT_FREE, criterion: str = "A",
                       target: str = "c_secondary", direction: str = "vertical",
                       f_min: float = 0.5, f_max: float = 20.0, df: float = 0.25,
                       duration: float = 10.0, ramp: float = 0.5, sigma: dict | None = None,
                       limits: PlatformLimits | None = None,
                       geometry: StewartGeometry | None = None,
                       static_load: float | None = None, margin: float = 0.99,
                       subsample: int = 20, max_rounds: int = 8, n_components: int = 12,
                       print_level: int = 0
                       ) -> DesignResult:
    """Optimal multisine amplitudes for the rig within the platform limits.

    Parameters
    ----------
    params : RigParameters
        Nominal parameters (a local design: the Fisher matrix depends on them).
    free : sequence of str
        Free parameters of the planned fit.
    criterion : {"A", "D"}
        ``"A"``: minimise ``(F^-1)_tt`` of ``target``; ``"D"``: maximise ``det F``.
    f_min, f_max, df : float
        Frequency grid [Hz]; ``f_max`` stands for the platform bandwidth (20 Hz).
    duration, ramp : float
        Run length and end-ramp length [s].
    limits, geometry : optional
        Platform limits and Stewart geometry (defaults: seed Table 2 and
        :class:`StewartGeometry`).
    static_load : float, optional
        Static force per platform [N] (default ``g m_c / 2``).
    margin : float
        Fraction of each limit the optimiser may use (the exact check and the
        scale-back take care of the rest).
    subsample : int
        Constraint sampling (every ``subsample``-th sample) of the first round.

    Returns
    -------
    DesignResult
    """
    free = _check_design_request(criterion, free, target, f_min, f_max)
    limits = limits or PlatformLimits()
    geometry = geometry or StewartGeometry()
    dt = params.controller_period
    freqs = np.arange(f_min, f_max + 1e-9, df)
    phases = schroeder_phases(freqs.size)
    Yk, zb_amp, Gm = _normalised_basis(params, free, freqs, phases, duration, dt, ramp, sigma)
    K, p = freqs.size, len(free)
    n = Yk.shape[-1]
    rows = _LimitRows(params, Yk, limits, geometry, direction, static_load, margin)
    ti = free.index(target)
    # single-sine scan with the linearised limits: the best component starts IPOPT
    # (the problem is not convex in a; the scan picks the basin)
    A_all, lb_all, ub_all = rows(np.arange(n))
    crit1 = _single_sine_scan(A_all, lb_all, ub_all, Gm, ti, criterion)
    kbest = int(np.argmin(crit1))
    # IPOPT works on the n_components best single-sine frequencies of the scan
    keep = np.sort(np.argsort(crit1)[:min(n_components, K)])
    a, obj = _design_objective(Gm, keep, p, ti, criterion)
    rms_g = rows.rms_constraints(keep, a, n)
    A_all = A_all[:, keep]
    a0 = _start_amplitudes(A_all, lb_all, ub_all, keep, kbest)
    aopt, status, rounds = _solve_rounds(rows, a, obj, rms_g, A_all, lb_all, ub_all, keep, a0,
                                         n, subsample, max_rounds, print_level)
    afull = np.zeros(K)
    afull[keep] = aopt
    aopt = afull
    amps = aopt / zb_amp  # command amplitudes [m]
    ex = multisine_excitation(freqs, amps, phases, duration, dt, ramp,
                              name=f"{criterion}-optimal multisine")
    s = largest_scale(params, ex, direction, limits, geometry, static_load)
    scale_back = min(1.0, s)
    if scale_back < 1.0:
        ex = ex.scaled(scale_back)
    ex.info.update({"criterion": criterion, "target": target, "free": list(free),
                    "f_max_hz": f_max, "scale_back": scale_back,
                    "headroom": s})
    F, Y = fisher_information(params, ex, free, sigma, return_outputs=True)
    reps = platform_reports(params, ex, direction, limits, geometry, static_load, Y=Y)
    if not platform_ok(reps):  # pragma: no cover - largest_scale guarantees it
        raise SolverError("optimise_multisine: design violates a platform limit")
    return DesignResult(ex, F, standard_errors(F, free), criterion, target, freqs,
                        np.array(ex.info["amplitudes"]), aopt * scale_back, scale_back,
                        status, rounds, reps)


def _check_design_request(criterion, free, target, f_min, f_max) -> tuple:
    """Checked ``free`` (a tuple) of :func:`optimise_multisine`."""
    if criterion not in ("A", "D"):
        raise ParameterError(f"optimise_multisine: criterion must be 'A' or 'D', got {criterion!r}")
    free = tuple(free)
    if target not in free:
        raise ParameterError(f"optimise_multisine: target {target!r} not among free {free}")
    if not 0 < f_min < f_max:
        raise ParameterError("optimise_multisine: need 0 < f_min < f_max")
    return free


def _normalised_basis(params, free, freqs, phases, duration, dt, ramp, sigma):
    """Grid responses normalised to unit steady-state platform amplitude: ``(Yk, the
    amplitudes divided out [m per unit command], Gm)`` with ``F_ij = a^T Gm[i, j] a``."""
    Yk, dYk = _basis(params, freqs, phases, duration, dt, ramp, free)
    K, p = freqs.size, len(free)
    n = Yk.shape[-1]
    zb_amp = np.array([np.max(np.abs(Yk[k, 0, n // 4: 3 * n // 4])) for k in range(K)])
    Yk /= zb_amp[:, None, None]
    dYk /= zb_amp[:, None, None, None]
    theta = np.array([getattr(params, nm) for nm in free])
    w = _weights(sigma)
    D = (dYk * w[None, None, :, None]).reshape(K, p, -1) * theta[None, :, None]
    Gm = np.einsum("kim,ljm->ijkl", D, D)  # (p, p, K, K): F_ij = a^T Gm[i, j] a
    return Yk, zb_amp, Gm


class _LimitRows:
    """The platform limits as rows linear in the amplitudes ``a`` (workspace, leg stroke,
    leg peak force per sample) and the r.m.s. leg forces, quadratic in ``a``."""

    def __init__(self, params, Yk, limits, geometry, direction, static_load, margin):
        axis = _axis(direction)
        static = 0.5 * gravity() * params.m_carbody if static_load is None else static_load
        M = actuator_forces(geometry, np.zeros(6), np.eye(6))  # M[j]: leg forces per wrench j
        Jac0 = jacobian(geometry, np.zeros(6))
        leg_static = static * M[2]
        leg_axis = M[axis]          # per unit actuator force along the axis
        ext_axis = Jac0[:, axis]    # leg extension per unit platform displacement
        # unique legs (the symmetric platform has equal legs in z)
        self.legs_f = np.unique(np.round(np.column_stack([leg_static, leg_axis]), 12), axis=0)
        legs_e = np.unique(np.round(np.abs(ext_axis), 12))
        # a leg's extension never exceeds the platform displacement along one axis: with
        # |e| * workspace <= stroke the stroke rows are implied by the workspace rows
        self.legs_e = legs_e[legs_e * limits.workspace > limits.stroke]
        # per-platform linear maps in a: zb_k(t), F_k(t) (true force)
        self.Z = [Yk[:, i, :].T for i in range(2)]                       # (n, K)
        self.Fz = [Yk[:, 2 + i, :].T / params.loadcell_gain for i in range(2)]
        Z, Fz = self.Z, self.Fz
        self.platforms = [0, 1]
        if np.allclose(Z[0], Z[1], rtol=0, atol=1e-12 * np.abs(Z[0]).max()) and \
                np.allclose(Fz[0], Fz[1], rtol=0, atol=1e-12 * np.abs(Fz[0]).max()):
            self.platforms = [0]  # same command under both bogies: identical platforms
        self.wl, self.sl = limits.workspace * margin, limits.stroke * margin
        self.pl, self.cl = limits.force_peak * margin, limits.force_continuous * margin
        # r.m.s. (mean over samples) per platform and unique leg: quadratic in a
        self.rms_ub = [self.cl**2] * (len(self.platforms) * len(self.legs_f))

    def __call__(self, samples):
        """``(A, lb, ub)``: ``lb <= A a <= ub`` at ``samples``."""
        g_rows, lb, ub = [], [], []
        for i in self.platforms:
            Zs, Fs = self.Z[i][samples], self.Fz[i][samples]
            g_rows.append(Zs)
            lb.append(np.full(len(samples), -self.wl))
            ub.append(np.full(len(samples), self.wl))
            for e_ in self.legs_e:
                g_rows.append(e_ * Zs)
                lb.append(np.full(len(samples), -self.sl))
                ub.append(np.full(len(samples), self.sl))
            for s0, m1 in self.legs_f:  # leg force = s0 + m1 * (-F)
                g_rows.append(-m1 * Fs)
                lb.append(np.full(len(samples), -self.pl - s0))
                ub.append(np.full(len(samples), self.pl - s0))
        return np.vstack(g_rows), np.concatenate(lb), np.concatenate(ub)

    def rms_constraints(self, keep, a, n):
        """Mean-square leg force per platform and unique leg [N^2], CasADi in ``a``."""
        rms_g = []
        for i in self.platforms:
            Q = self.Fz[i][:, keep].T @ self.Fz[i][:, keep] / n
            mF = self.Fz[i][:, keep].mean(axis=0)
            for s0, m1 in self.legs_f:
                rms_g.append(s0**2 - 2 * s0 * m1 * ca.dot(ca.DM(mF), a)
                             + m1**2 * ca.bilin(ca.DM(Q), a, a))
        return rms_g


def _largest_single(col, lb_all, ub_all) -> float:
    """Largest amplitude of one component within the linearised limits ``col a``."""
    with np.errstate(divide="ignore"):
        return float(np.min(np.where(col > 0, ub_all / col,
                                     np.where(col < 0, lb_all / col, np.inf))))


def _single_sine_scan(A_all, lb_all, ub_all, Gm, ti, criterion) -> np.ndarray:
    """Criterion of each grid component alone at its largest admissible amplitude."""
    K = Gm.shape[2]
    crit1 = np.full(K, np.inf)
    for k in range(K):
        sk = _largest_single(A_all[:, k], lb_all, ub_all)
        Fk = Gm[:, :, k, k] * sk**2
        try:
            crit1[k] = (np.linalg.inv(Fk)[ti, ti] if criterion == "A"
                        else -np.linalg.slogdet(Fk)[1])
        except np.linalg.LinAlgError:
            continue
        if criterion == "A" and not crit1[k] > 0:
            crit1[k] = np.inf
    return crit1


def _design_objective(Gm, keep, p, ti, criterion):
    """``(a, objective)``: the CasADi amplitudes of the ``keep`` components and the A
    (log variance of the target) or D (-log det) criterion of their Fisher matrix."""
    a = ca.MX.sym("a", keep.size)
    Gk = Gm[:, :, keep][:, :, :, keep]
    Fq = ca.vertcat(*[ca.horzcat(*[ca.bilin(ca.DM(Gk[i, j]), a, a) for j in range(p)])
                      for i in range(p)])
    if criterion == "A":
        e = np.zeros(p)
        e[ti] = 1.0
        return a, ca.log(ca.mtimes(ca.DM(e).T, ca.solve(Fq, ca.DM(e))))
    return a, -ca.log(ca.det(Fq))


def _start_amplitudes(A_all, lb_all, ub_all, keep, kbest) -> np.ndarray:
    """IPOPT's start: the scan's best component at 0.9 of its limit, the others tiny."""
    sb = _largest_single(A_all[:, int(np.flatnonzero(keep == kbest)[0])], lb_all, ub_all)
    a0 = np.full(keep.size, 1e-3 * sb)
    a0[keep == kbest] = 0.9 * sb
    return a0


def _violating_peaks(A_all, aopt, lb_all, ub_all, n) -> list:
    """The worst sample of each contiguous run of full-rate limit violations."""
    v = (A_all @ aopt).reshape(-1, n)
    over = ((v > ub_all.reshape(-1, n) * (1 + 1e-7) + 1e-15)
            | (v < lb_all.reshape(-1, n) * (1 + 1e-7) - 1e-15))
    excess = np.maximum(v - ub_all.reshape(-1, n), lb_all.reshape(-1, n) - v)
    new = []
    for r in range(over.shape[0]):
        idx = np.flatnonzero(over[r])
        if idx.size == 0:
            continue
        runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        new.extend(int(run[np.argmax(excess[r, run])]) for run in runs)
    return new


def _solve_rounds(rows, a, obj, rms_g, A_all, lb_all, ub_all, keep, a0, n, subsample,
                  max_rounds, print_level):
    """IPOPT on the limits at sampled instants, adding the violated peaks of the full-rate
    check and re-solving until none is left; returns ``(amplitudes, status, rounds)``."""
    samples = np.arange(0, n, subsample)
    status, rounds = "", 0
    aopt = a0
    for _ in range(max_rounds):
        rounds += 1
        A, lb, ub = rows(samples)
        g = ca.vertcat(ca.mtimes(ca.DM(A[:, keep]), a), *rms_g)
        nlp = {"x": a, "f": obj, "g": g}
        solver = ca.nlpsol("oed", "ipopt", nlp, {
            "ipopt.print_level": print_level, "print_time": False, "ipopt.tol": 1e-9,
            "ipopt.max_iter": 500, "ipopt.sb": "yes"})
        sol = solver(x0=aopt, lbx=0, ubx=np.inf,
                     lbg=np.concatenate([lb, np.full(len(rows.rms_ub), -np.inf)]),
                     ubg=np.concatenate([ub, rows.rms_ub]))
        status = solver.stats()["return_status"]
        if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            raise SolverError(f"optimise_multisine: IPOPT {status}")
        aopt = np.maximum(np.array(sol["x"]).ravel(), 0.0)
        # full-rate violations of the linearised limits: add the worst sample of each
        # contiguous run of violating samples (the local peaks), then re-solve
        new = np.setdiff1d(np.unique(_violating_peaks(A_all, aopt, lb_all, ub_all, n)),
                           samples)
        if new.size == 0:
            break
        samples = np.union1d(samples, new)
    return aopt, status, rounds


# ----------------------------------------------------------------------------
# Monte Carlo check
# ----------------------------------------------------------------------------
def noisy_log(params: RigParameters, excitation: Excitation, seed: int,
              direction: str = "vertical", sigma: dict | None = None) -> RigLog:
    """Synthetic log of a planned run: simulated channels plus white sensor noise.

    As :func:`hldesign.rig.hil.synthetic_log` (no fed-back noise), but for an
    arbitrary commanded irregularity.
    """
    sig = dict(NOISE_SIGMA, **(sigma or {}))
    y = simulate_hil(params, excitation.t, excitation.zg1, excitation.zg2)
    rng = np.random.default_rng(seed)
    out = {c: y[c] + rng.normal(0.0, sig[c], excitation.t.size) for c in OUTPUTS}
    dt = excitation.t[1] - excitation.t[0]
    meta = {"format": "hldesign-rig-log 1", "direction": direction,
            "sample_rate_hz": f"{1.0 / dt:g}", "note": f"experiment design {excitation.name}"}
    return RigLog(t=excitation.t, zg1=excitation.zg1, zg2=excitation.zg2, direction=direction,
                  sample_rate_hz=1.0 / dt, metadata=meta, note=meta["note"], **out)


def monte_carlo(params: RigParameters, excitation: Excitation, n_runs: int = 20,
                free=DEFAULT_FREE, seed: int = 0, direction: str = "vertical",
                solver: str = "gauss-newton", initial_offset: float = 0.02) -> np.ndarray:
    """Fit ``n_runs`` fresh-noise logs of ``excitation`` with :func:`identify` (loop model).

    The Fisher information of this module is that of the loop model of
    :mod:`hldesign.rig.hil`, so the fits use ``model="loop"``.

    Each fit starts ``initial_offset`` (relative) away from the truth.  Returns
    the estimates, shape ``(n_runs, len(free))``; their spread is to be compared
    with :func:`standard_errors` of :func:`fisher_information`.  Default solver
    ``"gauss-newton"`` (the faster one here); ``"ipopt"`` gives the same estimates
    (with the optimised designs, relative stderr ~3e-7, IPOPT may end with
    ``Search_Direction_Becomes_Too_Small``, which :func:`identify` accepts after
    checking that a Gauss-Newton step from there is negligible).
    """
    from hldesign.identification.identify import identify

    est = np.empty((n_runs, len(free)))
    for r in range(n_runs):
        log = noisy_log(params, excitation, seed + r, direction)
        init = {nm: getattr(params, nm) * (1 + initial_offset) for nm in free}
        res = identify([log], free=free, fixed=params, initial=init, solver=solver,
                       model="loop")
        est[r] = [res.estimates[nm] for nm in free]
    return est
