"""An independent generator of rig logs with the imperfections of a real rig.

This is a second, separate implementation of the hardware-in-the-loop rig of
docs/rig.md ("Logs"), written to *test* the identifier: it
shares no code with :mod:`hldesign.rig.hil` or :mod:`hldesign.identification.carbody`
(its own irregularity synthesis, its own integrator, its own platform model).

* Continuous plant (car body bounce + pitch/yaw on two secondary units at
  ``+-unit_offset``, the platforms) integrated by classical RK4 on a fine step
  (``substeps`` per controller period, default 20: 50 us at 1 kHz) with a
  smooth Coulomb friction ``friction * tanh(v_rel / friction_velocity)`` in
  each secondary unit (off by default).
* Platform: any cascade of second-order sections ``(f_n [Hz], zeta)`` and
  first-order lags ``tau [s]`` from command to displacement (unit DC gain),
  driven by the controller's command delayed by ``command_delay`` [s]
  (fractional delays allowed; the command is held between controller ticks).
* Controller at ``controller_rate_hz``: the virtual bogie
  ``m_bogie zv'' = F_c - k_primary (zv - zg)`` is advanced one period by its
  exact zero-order-hold transition (matrix exponential), with ``F_c`` the
  *noisy* measured load-cell force read ``force_delay`` [s] earlier (linear
  interpolation of the plant force between substeps, the noise of the
  reading at or before that time); its new displacement is the command.
* Sensors read every controller tick: platform displacement, load-cell force
  ``loadcell_gain * suspension force + offset``, car-body acceleration, each
  plus white Gaussian noise; the log keeps every ``decimation``-th reading
  (a logger slower than the controller).

The numerical core is one :func:`numba.njit` loop (compiled on first use).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from hldesign.errors import ParameterError

__all__ = ["RigTruth", "generate_log", "german_irregularity"]


@dataclass(frozen=True)
class RigTruth:
    """Properties of one simulated rig (SI units unless stated).

    Parameters
    ----------
    m_carbody, m_bogie : float
        Car-body mass and virtual-bogie mass [kg].
    k_secondary, c_secondary : float
        Stiffness [N/m] and damping [N s/m] of each secondary unit.
    k_primary : float
        Primary stiffness of the virtual bogie [N/m].
    loadcell_gain : float
        Measured / true suspension force [-].
    unit_offset, carbody_length : float
        Units at +-``unit_offset`` [m]; inertia of a uniform plate of this length [m].
    platform : tuple
        Cascade from command to platform displacement: ``(f_n_hz, zeta)`` pairs
        for second-order sections and single floats ``tau`` [s] for first-order lags.
    force_delay, command_delay : float
        Load cell -> controller and controller -> platform delays [s].
    controller_rate_hz : float
        Controller rate [Hz].
    decimation : int
        The log keeps every ``decimation``-th controller tick.
    substeps : int
        RK4 steps of the plant per controller period.
    noise : dict
        Sensor noise standard deviations ``zb`` [m], ``F`` [N], ``ac`` [m/s^2].
    feedback_noise : bool
        The controller integrates the noisy force reading (True, as on a real rig).
    friction, friction_velocity : float
        Smooth Coulomb friction level [N] and its velocity scale [m/s].
    offsets : tuple of float
        Load-cell offsets ``(F1, F2)`` [N].
    drift : tuple of float
        Linear sensor drift of the logged ``(F1, F2, ac)`` over the run
        [N/s, N/s, m/s^3] (a load cell and accelerometer warming up; zero by
        default).  It is added to the logged readings only; the controller's
        force reading is without it (a slow force drift would only move the
        platform, which is measured).
    """

    m_carbody: float = 10.0
    m_bogie: float = 9.0
    k_secondary: float = 12500.0
    c_secondary: float = 200.0
    k_primary: float = 5340.0
    loadcell_gain: float = 1.0
    unit_offset: float = 0.9
    carbody_length: float = 2.6
    platform: tuple = ((20.0, 0.7),)
    force_delay: float = 0.0
    command_delay: float = 0.0
    controller_rate_hz: float = 1000.0
    decimation: int = 1
    substeps: int = 20
    noise: dict = field(default_factory=lambda: {"zb": 1e-6, "F": 9.8e-3, "ac": 2e-3})
    feedback_noise: bool = True
    friction: float = 0.0
    friction_velocity: float = 1e-4
    offsets: tuple = (0.0, 0.0)
    drift: tuple = (0.0, 0.0, 0.0)

    def to_dict(self) -> dict:
        """Plain ``dict`` of every field (for ``truth.json`` and reports)."""
        d = asdict(self)
        d["platform"] = [list(s) if isinstance(s, (tuple, list)) else s for s in self.platform]
        return d


def _platform_ss(sections) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controllable state space of the platform cascade (unit DC gain)."""
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    for s in sections:
        if isinstance(s, (tuple, list)):
            f, z = float(s[0]), float(s[1])
            if not (f > 0 and z > 0):
                raise ParameterError(f"RigTruth.platform: bad section {s!r}")
            w = 2 * math.pi * f
            As = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
            Bs = np.array([[0.0], [w * w]])
            Cs = np.array([[1.0, 0.0]])
        else:
            tau = float(s)
            if not tau > 0:
                raise ParameterError(f"RigTruth.platform: bad lag {s!r}")
            As = np.array([[-1.0 / tau]])
            Bs = np.array([[1.0 / tau]])
            Cs = np.array([[1.0]])
        n0, n1 = A.shape[0], As.shape[0]
        An = np.zeros((n0 + n1, n0 + n1))
        An[:n0, :n0] = A
        An[n0:, n0:] = As
        An[n0:, :n0] = Bs @ C  # previous section's output drives this one
        Bn = np.zeros((n0 + n1, 1))
        if n0 == 0:
            Bn[:, :] = Bs
        else:
            Bn[:n0] = B  # the command enters the first section only
        Cn = np.zeros((1, n0 + n1))
        Cn[:, n0:] = Cs
        A, B, C = An, Bn, Cn
    return A, B, C


def german_irregularity(direction: str, n: int, dt: float, seed: int, gain: float = 1.0,
                        delayed: bool = False, scale: float = 0.1, speed_kmh: float = 1000.0,
                        n_components: int = 1500, ramp: float = 0.5,
                        spacing: float = 18.0) -> tuple[np.ndarray, np.ndarray]:
    """Rig irregularity from the German high-speed (low) spectrum, own synthesis.

    ``S(W) = A Wc^2 / ((W^2 + Wr^2)(W^2 + Wc^2))`` [m^2/(rad/m)] with
    ``A = 4.032e-7`` (vertical) or ``2.119e-7`` (alignment), ``Wc = 0.8246``,
    ``Wr = 0.0206`` rad/m, wavelengths 1–300 m, random-phase cosines with
    log-spaced wavenumbers, scaled to the rig (amplitude x ``scale``, time x
    sqrt(``scale``)) and multiplied by ``gain``; a linear ramp at both ends.

    Returns
    -------
    zg1, zg2 : numpy.ndarray
        Irregularity under bogie 1 and 2 at ``n`` instants ``k dt`` [m].
    """
    a = 4.032e-7 if direction == "vertical" else 2.119e-7
    wc, wr = 0.8246, 0.0206
    rng = np.random.default_rng(seed)
    edges = np.geomspace(2 * math.pi / 300.0, 2 * math.pi / 1.0, n_components + 1)
    om = np.sqrt(edges[1:] * edges[:-1])
    amp = np.sqrt(2 * a * wc**2 / ((om**2 + wr**2) * (om**2 + wc**2)) * np.diff(edges))
    ph = rng.uniform(0, 2 * math.pi, n_components)
    t = np.arange(n) * dt
    x = speed_kmh / 3.6 * t / math.sqrt(scale)
    env = np.clip(np.minimum(t, t[-1] - t) / ramp, 0.0, 1.0) if ramp > 0 else np.ones(n)

    def prof(xx):
        out = np.zeros_like(xx)
        for j0 in range(0, n_components, 100):  # bounded memory
            sl = slice(j0, j0 + 100)
            out += (amp[sl, None] * np.cos(om[sl, None] * xx[None, :] + ph[sl, None])).sum(0)
        return out

    zg1 = gain * scale * prof(x) * env
    zg2 = gain * scale * prof(x - spacing) * env if delayed else zg1.copy()
    return zg1, zg2


def _kernel():
    """The compiled tick loop (:func:`hldesign.rig.generator_kernels.run`; numba, lazily),
    with a one-line error naming the extra without numba."""
    try:
        from hldesign.rig.generator_kernels import run
    except ImportError as exc:
        if getattr(exc, "name", None) != "numba":
            raise
        from hldesign.errors import ParameterError

        raise ParameterError("the rig-log generator needs numba, not installed: install "
                             "hldesign[rig] (pip install 'hldesign[rig]')") from None
    return run


_KERNEL = []


def generate_log(truth: RigTruth, direction: str = "vertical", duration: float = 10.0,
                 seed: int = 0, irregularity_gain: float | None = None, delayed: bool = False,
                 note: str = "independent generator (hldesign.rig.generator)"):
    """Simulate one run of ``truth`` and return it as a :class:`~hldesign.rig.logs.RigLog`.

    Parameters
    ----------
    truth : RigTruth
        The simulated rig.
    direction : {"vertical", "lateral"}
        Direction of the run (sets the irregularity spectrum and the log metadata).
    duration : float
        Length of the log [s].
    seed : int
        Seed of the irregularity phases and of the sensor noise.
    irregularity_gain : float, optional
        Amplitude factor (default 0.06 vertical, 0.5 lateral, as the example logs).
    delayed : bool
        Rear bogie sees the front's irregularity 18 m (full scale) later.

    Returns
    -------
    RigLog
        ``controller_rate_hz`` in its metadata; ``sample_rate_hz`` =
        controller rate / decimation.
    """
    from hldesign.rig.logs import RigLog

    if direction not in ("vertical", "lateral"):
        raise ParameterError(f"generate_log: direction {direction!r}")
    gain_irr = irregularity_gain if irregularity_gain is not None else (
        0.06 if direction == "vertical" else 0.5)
    fc = float(truth.controller_rate_hz)
    Tc = 1.0 / fc
    D = int(truth.decimation)
    n_log = int(round(duration * fc / D))
    n_ticks = n_log * D
    zg1, zg2 = german_irregularity(direction, n_ticks, Tc, seed, gain_irr, delayed)
    rng = np.random.default_rng(seed + 104729)
    sig = dict(truth.noise)
    nF = rng.normal(0.0, sig["F"], (2, n_ticks))
    Ap, Bp, Cp = _platform_ss(truth.platform)
    from scipy.linalg import expm

    M = np.zeros((4, 4))
    M[0, 1] = 1.0
    M[1, 0] = -truth.k_primary / truth.m_bogie
    M[1, 2] = 1.0 / truth.m_bogie
    M[1, 3] = truth.k_primary / truth.m_bogie
    E = expm(M * Tc)
    Pv, Qv = E[:2, :2].copy(), E[:2, 2:].copy()
    inertia = truth.m_carbody * truth.carbody_length**2 / 12.0
    geo = np.array([truth.m_carbody, truth.k_secondary, truth.c_secondary, truth.k_primary,
                    truth.loadcell_gain, truth.unit_offset, inertia])
    if not _KERNEL:
        _KERNEL.append(_kernel())
    zb, F, ac = _KERNEL[0](n_ticks, int(truth.substeps), Tc, geo, Ap, Bp[:, 0].copy(),
                           Cp[0].copy(), Pv, Qv, np.vstack([zg1, zg2]), nF,
                           bool(truth.feedback_noise), float(truth.force_delay),
                           float(truth.command_delay), float(truth.friction),
                           float(truth.friction_velocity), np.asarray(truth.offsets, float))
    sel = slice(0, n_ticks, D)
    out = {
        "zb1": zb[0, sel] + rng.normal(0, sig["zb"], n_log),
        "zb2": zb[1, sel] + rng.normal(0, sig["zb"], n_log),
        "F1": F[0, sel] + nF[0, sel],
        "F2": F[1, sel] + nF[1, sel],
        "ac": ac[sel] + rng.normal(0, sig["ac"], n_log),
    }
    t = np.arange(n_log) / (fc / D)
    for col, rate_d in zip(("F1", "F2", "ac"), truth.drift):
        if rate_d:
            out[col] = out[col] + float(rate_d) * t
    rate = fc / D
    meta = {"format": "hldesign-rig-log 1", "direction": direction, "scale": "0.1",
            "sample_rate_hz": f"{rate:g}", "controller_rate_hz": f"{fc:g}",
            "speed_kmh_full_scale": "1000", "note": note}
    return RigLog(t=t, zg1=zg1[sel], zg2=zg2[sel], direction=direction, sample_rate_hz=rate,
                  metadata=meta, scale=0.1, speed_kmh_full_scale=1000.0, note=note, **out)
