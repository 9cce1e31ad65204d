"""LQG (H2) synthesis of the active secondary suspension on the linearised model.

The design plant is the capsule model with ``active="open-loop"`` (the actuator
commands ``actuator_command_<dir>_<frame>`` [N] are inputs, the actuators' force
lag and optional Padé delay are states) on a rigid guideway, linearised at its
static equilibrium (:func:`hldesign.linear.linearize`; the equilibrium is the zero
state).  Each magnet set's irregularity ``r`` [m] is a state of a first-order
track model driven by white noise ``w``:

.. math::

    \\dot r = -a r + w, \\qquad a = v\\,\\Omega_0, \\qquad
    E[w(t) w(s)] = W \\delta(t - s), \\quad W = \\pi v\\,\\Omega_m^2 S(\\Omega_m),

``Omega_0 = 2 pi / lambda_max`` the low end of the synthesised band and
``Omega_m = sqrt(Omega_r Omega_c)`` the middle of the German spectrum's
``1/Omega^2`` range, where the irregularity's rate is white with one-sided
density ``Omega^2 S v = W / pi`` [m^2/s^2 per rad/s].  The rate input
``irr_<dir>_rate_<set>`` is ``-a r + w``; sets are independent in the design
(the rear sees the front's track later: a preview is not used).

**Cost** (every term normalised by its reference):

.. math::

    J = E\\Big[ w_a \\sum (a_i / 1\\,\\mathrm{m/s^2})^2
          + w_s \\sum (s_i / s_{ref})^2 + w_g \\sum (g_i / g_{ref})^2
          + w_f \\sum (f_{cmd,i} / F_{max})^2 \\Big]

over the car-body accelerations above the frames ``acc_carbody_<dir>_<frame>``
(ride comfort), the secondary strokes ``stroke_actuator_<dir>_<frame>`` (working
space ``design.secondary_<dir>_stroke``, default 50 mm), the magnet gaps
``gap_<dir>_<set>`` (the nominal gap ``magnets.nominal_<dir>_gap``) and the
commands (``actuator.force_limit``).  The accelerations do not feel the command
directly (the actuator force is a state), so the LQR has no cross term.

**Measurements** (what the controller reads, model output names): the car-body
accelerations above each frame ``acc_carbody_<dir>_<frame>`` [m/s^2] and the
secondary relative displacements ``stroke_actuator_<dir>_<frame>`` (frame - car
body) [m], with white sensor noise of densities ``acc_noise`` [m/s^2/sqrt(Hz)]
and ``stroke_noise`` [m/sqrt(Hz)] (the filter's design knobs).

The controller is the Kalman filter on the augmented plant with the LQR state
feedback: ``xc' = (A - B K - L C) xc + L y``, ``u = -K xc`` (strictly proper);
:meth:`LQGDesign.discrete` gives its discretisation at the controller rate
(Tustin by default).  The design is a function of the weights
(:class:`LQGWeights`): a tuning chooses them by redesigning.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from hldesign.errors import ParameterError

__all__ = ["LQGWeights", "LQGDesign", "design_lqg", "DEFAULT_CONTROLLER_RATE",
           "loop_margins"]

#: Controller rate of the full-scale design [Hz] (the seeds state none; 1 kHz).
DEFAULT_CONTROLLER_RATE = 1000.0


@dataclass(frozen=True)
class LQGWeights:
    """Weights of the LQG cost (see the module notes); all dimensionless, >= 0.

    Attributes
    ----------
    comfort : float
        On the squared car-body accelerations above the frames, per (1 m/s^2)^2.
    stroke : float
        On the squared secondary strokes, per working space squared.
    gap : float
        On the squared magnet gaps, per nominal gap squared.
    force : float
        On the squared actuator commands, per force limit squared (> 0).
    """

    comfort: float = 1.0
    stroke: float = 0.1
    gap: float = 0.1
    force: float = 0.5

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ParameterError(f"LQG weight {name} = {value!r} must be a finite "
                                     "number >= 0")
        if self.force <= 0:
            raise ParameterError(f"LQG weight force = {self.force!r} must be > 0 (the LQR "
                                 "needs a positive-definite control weight)")


@dataclass
class LQGDesign:
    """An LQG controller of the active secondary and the problem it solves.

    Attributes
    ----------
    weights : LQGWeights
    speed : float
        Design speed [m/s] (track model).
    rate : float
        Controller rate [Hz] of :meth:`discrete`.
    measured : list of str
        Model outputs the controller reads (its inputs, in order).
    commands : list of str
        Model inputs it drives (``actuator_command_<tag>`` [N], its outputs).
    states : list of str
        Augmented plant states (model states, then ``track_<irr input>``).
    A, B, Bw, Cy, Cz, Dz : numpy.ndarray
        Augmented plant ``x' = A x + B u + Bw w``, ``y = Cy x``, ``z = Cz x + Dz u``.
    Q, R, W, V : numpy.ndarray
        LQR state and control weights, process and measurement noise intensities.
    K, L : numpy.ndarray
        LQR gain (``u = -K x``) and Kalman gain.
    P, S : numpy.ndarray
        Stabilising solutions of the control and filter Riccati equations.
    """

    weights: LQGWeights
    speed: float
    rate: float
    measured: list
    commands: list
    states: list
    A: np.ndarray
    B: np.ndarray
    Bw: np.ndarray
    Cy: np.ndarray
    Cz: np.ndarray
    Dz: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    W: np.ndarray
    V: np.ndarray
    K: np.ndarray
    L: np.ndarray
    P: np.ndarray
    S: np.ndarray

    def summary(self) -> dict:
        """JSON data naming the design: weights, speed [m/s], rate [Hz], sizes, a digest."""
        import hashlib

        h = hashlib.sha256()
        for M in (self.A, self.B, self.Cy, self.K, self.L):
            h.update(np.ascontiguousarray(M, dtype=float).tobytes())
        return {"kind": "lqg", "weights": asdict(self.weights), "speed_m_s": self.speed,
                "rate_hz": self.rate, "states": len(self.states),
                "measured": list(self.measured), "commands": list(self.commands),
                "digest": h.hexdigest()[:16]}

    @property
    def tags(self) -> list:
        """``<dir>_<frame>`` of each command."""
        return [c.removeprefix("actuator_command_") for c in self.commands]

    @property
    def controller_matrices(self):
        """``(Ac, Bc, Cc)`` of the continuous controller ``xc' = Ac xc + Bc y``, ``u = Cc xc``."""
        return self.A - self.B @ self.K - self.L @ self.Cy, self.L, -self.K

    def controller(self):
        """The continuous controller as a :class:`control.StateSpace` (y -> u)."""
        import control

        Ac, Bc, Cc = self.controller_matrices
        return control.ss(Ac, Bc, Cc, np.zeros((Cc.shape[0], Bc.shape[1])),
                          inputs=list(self.measured), outputs=list(self.commands),
                          name="lqg")

    def discrete(self, rate: float | None = None, method: str = "tustin"):
        """The controller discretised at ``rate`` [Hz] (default :attr:`rate`).

        Parameters
        ----------
        rate : float, optional
            Controller rate [Hz].
        method : str
            :func:`control.c2d` method (``"tustin"``, ``"zoh"``, ...).

        Returns
        -------
        control.StateSpace
            Discrete-time, ``dt = 1 / rate`` [s].
        """
        import control

        rate = float(self.rate if rate is None else rate)
        if not (math.isfinite(rate) and rate > 0):
            raise ParameterError(f"controller rate = {rate!r} Hz must be > 0")
        return control.c2d(self.controller(), 1.0 / rate, method=method)

    def plant(self):
        """The augmented design plant ``(u, w) -> (y, z)`` as a :class:`control.StateSpace`."""
        import control

        ny, nz = self.Cy.shape[0], self.Cz.shape[0]
        C = np.vstack([self.Cy, self.Cz])
        D = np.zeros((ny + nz, self.B.shape[1] + self.Bw.shape[1]))
        D[ny:, :self.B.shape[1]] = self.Dz
        return control.ss(self.A, np.hstack([self.B, self.Bw]), C, D)


def _noise_intensity(psd, speed, wavelength_max):
    """``(a [1/s], W [m^2/s])`` of the first-order track model (module notes)."""
    Om_r = getattr(psd, "omega_r", 0.0206)
    Om_c = getattr(psd, "omega_c", 0.8246)
    Om_m = math.sqrt(Om_r * Om_c)
    W = math.pi * speed * Om_m ** 2 * float(np.asarray(psd(np.array([Om_m])))[0])
    return speed * 2.0 * math.pi / wavelength_max, W


def design_lqg(parameters="kisilowski2020", layout: str = "vertical",
               weights: LQGWeights | None = None, *, speed: float = 1000.0 / 3.6,
               magnets: str = "linear", level: str = "low",
               controller_rate: float = DEFAULT_CONTROLLER_RATE,
               acc_noise: float = 0.01, stroke_noise: float = 1e-3,
               wavelength_max: float = 300.0, overrides: dict | None = None) -> LQGDesign:
    """Design the LQG controller of the active secondary (see the module notes).

    Parameters
    ----------
    parameters : str, path or ParameterSet
        Parameter set (needs an ``[actuator]`` section or its defaults).
    layout : {"vertical", "lateral", "3d"}
        Layout of the design plant (that of the model the controller goes into).
    weights : LQGWeights, optional
        Cost weights (default :class:`LQGWeights`).
    speed : float
        Design speed [m/s] of the track model (default 1000 km/h).
    magnets : {"linear", "ems", "eds"}
        Primary model of the design plant.
    level : {"low", "high"}
        German track spectrum of the process noise.
    controller_rate : float
        Rate [Hz] of the discrete controller (:meth:`LQGDesign.discrete`).
    acc_noise : float
        Accelerometer noise density [m/s^2/sqrt(Hz)] (> 0) of the filter design.
    stroke_noise : float
        Stroke-sensor noise density [m/sqrt(Hz)] (> 0) of the filter design.  Both
        are the Kalman filter's knobs rather than data-sheet values: 1 mm/sqrt(Hz)
        on the stroke makes the filter lean on the accelerometers, which gives the
        loop its margins (measured: disk margin 0.06 with 0.1 mm/sqrt(Hz), 0.8 with
        1 mm/sqrt(Hz), at the default weights and a similar ride).
    wavelength_max : float
        Longest track wavelength [m]: the track model's pole ``v 2 pi / lambda_max``.
    overrides : dict, optional
        Parameter overrides ``{dotted name: value}`` (SI).

    Returns
    -------
    LQGDesign
    """
    import control

    from hldesign.model import build_capsule_model
    from hldesign.parameters import load_parameter_set

    weights = LQGWeights() if weights is None else weights
    _check_positive(speed=speed, controller_rate=controller_rate, acc_noise=acc_noise,
                    stroke_noise=stroke_noise, wavelength_max=wavelength_max)
    ps = load_parameter_set(parameters)
    if overrides:
        ps = ps.updated(dict(overrides))
    plant_model = build_capsule_model(ps, layout=layout, guideway="rigid", magnets=magnets,
                                      active="open-loop")
    names = _plant_names(plant_model)
    A, B, Bw, Cy, Cz, Dz, Wr = _augmented_plant(plant_model, names, speed, magnets, level,
                                                wavelength_max)
    Wz = _weight_matrix(ps, weights, names, len(names["commands"]))
    Q = Cz.T @ Wz @ Cz
    Q = 0.5 * (Q + Q.T)
    R = Dz.T @ Wz @ Dz
    Nqr = Cz.T @ Wz @ Dz
    if np.any(np.abs(Nqr) > 1e-12 * max(1.0, np.abs(Q).max())):
        raise ParameterError("LQG design: the weighted outputs feel the command directly")
    K, P, _ = control.lqr(A, B, Q, R)
    Vn = np.diag([acc_noise ** 2] * len(names["acc"])
                 + [stroke_noise ** 2] * len(names["stroke"]))
    Wn = np.diag(Wr)
    L, S, _ = control.lqe(A, Bw, Cy, Wn, Vn)
    states = list(plant_model.state_names) + [f"track_{r}" for r in names["irr"]]
    return LQGDesign(weights=weights, speed=float(speed), rate=float(controller_rate),
                     measured=names["measured"], commands=names["commands"], states=states,
                     A=A, B=B, Bw=Bw, Cy=Cy, Cz=Cz, Dz=Dz, Q=Q, R=R, W=Wn, V=Vn,
                     K=np.asarray(K), L=np.asarray(L), P=np.asarray(P), S=np.asarray(S))


def _check_positive(**values) -> None:
    """Refuse a design input that is not a finite number > 0 (one line naming it)."""
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ParameterError(f"LQG design {name} = {value!r} must be > 0")


def _plant_names(plant_model) -> dict:
    """Commands, irregularity inputs and the measured / weighted outputs of the plant."""
    from hldesign.linear.linearize import rate_input

    outs = plant_model.output_names
    commands = [n for n in plant_model.input_names if n.startswith("actuator_command_")]
    tags = [c.removeprefix("actuator_command_") for c in commands]
    irr = [n for n in plant_model.input_names
           if rate_input(n) is not None and rate_input(n) in plant_model.input_names]
    acc = [f"acc_carbody_{t}" for t in tags]
    stroke = [f"stroke_actuator_{t}" for t in tags]
    gaps = [n for n in outs if n.startswith(("gap_vertical_", "gap_lateral_"))]
    return {"commands": commands, "irr": irr, "acc": acc, "stroke": stroke, "gaps": gaps,
            "measured": acc + stroke, "perf": acc + stroke + gaps}


def _track_rates(irr, speed, level, wavelength_max):
    """Per irregularity input the track model's pole ``a`` [1/s] and intensity ``W``."""
    from hldesign.irregularity import GermanHighSpeedPSD

    a, W = {}, {}
    for kind, spec in (("vertical", "vertical"), ("lateral", "alignment")):
        a[kind], W[kind] = _noise_intensity(GermanHighSpeedPSD(level, spec), speed,
                                            wavelength_max)
    ar = np.array([a["lateral" if n.startswith("irr_lateral_") else "vertical"] for n in irr])
    Wr = np.array([W["lateral" if n.startswith("irr_lateral_") else "vertical"] for n in irr])
    return ar, Wr


def _augmented_plant(plant_model, names, speed, magnets, level, wavelength_max):
    """The linearised plant with the track states: ``(A, B, Bw, Cy, Cz, Dz, W)``."""
    from hldesign.linear.linearize import linearize, rate_input

    commands, irr, measured = names["commands"], names["irr"], names["measured"]
    sysl = linearize(plant_model, inputs=commands + irr + [rate_input(n) for n in irr],
                     outputs=names["perf"], speed=speed if magnets == "eds" else None)
    A0, B0, C0, D0 = (np.asarray(M, dtype=float) for M in (sysl.A, sysl.B, sysl.C, sysl.D))
    nx, nu, nr = A0.shape[0], len(commands), len(irr)
    Bu, Br, Brd = B0[:, :nu], B0[:, nu:nu + nr], B0[:, nu + nr:]
    Du, Dr, Drd = D0[:, :nu], D0[:, nu:nu + nr], D0[:, nu + nr:]
    if np.any(np.abs(Drd) > 0) or np.any(np.abs(Du[:len(measured)]) > 0):
        raise ParameterError("LQG design: a measured or weighted output feels the "
                             "irregularity rate or the command directly")
    ar, Wr = _track_rates(irr, speed, level, wavelength_max)
    n = nx + nr
    A = np.zeros((n, n))
    A[:nx, :nx] = A0
    A[:nx, nx:] = Br - Brd * ar[None, :]        # rdot = -a r + w
    A[nx:, nx:] = -np.diag(ar)
    B = np.vstack([Bu, np.zeros((nr, nu))])
    Bw = np.vstack([Brd, np.eye(nr)])
    C = np.hstack([C0, Dr])
    ny = len(measured)
    return A, B, Bw, C[:ny], np.vstack([C, np.zeros((nu, n))]), np.vstack([Du, np.eye(nu)]), Wr


def _weight_matrix(ps, weights, names, nu: int) -> np.ndarray:
    """Diagonal weights of ``[acc, stroke, gap, command]``, each over its reference."""
    f_max = float(ps["actuator.force_limit"]) if "actuator.force_limit" in ps else 1e4

    def ref(name):
        d = "lateral" if "lateral" in name else "vertical"
        if name.startswith("stroke_"):
            key = f"design.secondary_{d}_stroke"
            return float(ps[key]) if key in ps else 0.05
        key = f"magnets.nominal_{d}_gap"
        return float(ps[key]) if key in ps else 0.01

    wz = ([weights.comfort] * len(names["acc"])
          + [weights.stroke / ref(s) ** 2 for s in names["stroke"]]
          + [weights.gap / ref(g) ** 2 for g in names["gaps"]] + [weights.force / f_max ** 2] * nu)
    return np.diag(wz)


def loop_margins(design: LQGDesign, plant=None, omega=None) -> dict:
    """Stability margins of the loop broken at the actuator commands.

    ``L(s) = -K_c(s) G(s)`` with ``G`` the plant from the commands to the measured
    outputs (default the design plant) and ``K_c`` the continuous controller.

    Parameters
    ----------
    design : LQGDesign
    plant : control.StateSpace, optional
        Commands -> measured outputs (e.g. a linearisation at other parameters).
    omega : array_like, optional
        Frequencies [rad/s] (default 1e-2 .. 1e4, 2000 points).

    Returns
    -------
    dict
        ``"disk"``: min over frequency of the smallest singular value of ``I + L``
        (alpha); ``"gain_margin"``: the guaranteed ``(1/(1+alpha), 1/(1-alpha))``
        loop-gain range [-]; ``"phase_margin_deg"``: ``2 asin(alpha/2)`` [deg];
        ``"gain_range"``: the exact range ``(k_lo, k_hi)`` of a common factor on
        all commands that keeps the closed loop stable (eigenvalues, bisection to
        1e-4; ``k_lo = 0`` when the plant is stable without control, ``k_hi = 100``
        stands for "at least 100"); ``"stable"``: closed loop stable;
        ``"max_real_pole"`` [1/s].
    """

    omega = np.geomspace(1e-2, 1e4, 2000) if omega is None else np.asarray(omega)
    if plant is None:
        A, B, C = design.A, design.B, design.Cy
    else:
        A, B, C = (np.asarray(M) for M in (plant.A, plant.B, plant.C))
    Ac, Bc, Cc = design.controller_matrices
    nu = B.shape[1]
    ev = np.linalg.eigvals(np.block([[A, B @ Cc], [Bc @ C, Ac]]))
    alpha = np.inf
    eye_p = np.eye(A.shape[0])
    eye_c = np.eye(Ac.shape[0])
    for w in omega:
        G = C @ np.linalg.solve(1j * w * eye_p - A, B)
        Kc = Cc @ np.linalg.solve(1j * w * eye_c - Ac, Bc)
        Lw = -Kc @ G
        alpha = min(alpha, float(np.linalg.svd(np.eye(nu) + Lw, compute_uv=False)[-1]))
    gm = (1.0 / (1.0 + alpha), 1.0 / (1.0 - alpha) if alpha < 1 else math.inf)
    lo, hi = _gain_range(A, B, C, Ac, Bc, Cc)
    return {"disk": alpha, "gain_margin": gm,
            "phase_margin_deg": math.degrees(2 * math.asin(min(alpha, 2.0) / 2)),
            "gain_range": (lo, hi), "stable": bool(np.all(ev.real < 0)),
            "max_real_pole": float(np.max(ev.real))}


def _closed_loop_stable(A, B, C, Ac, Bc, Cc, k: float) -> bool:
    """Whether plant and controller with its output scaled by ``k`` are stable."""
    M = np.block([[A, k * B @ Cc], [Bc @ C, Ac]])
    return bool(np.max(np.linalg.eigvals(M).real) < 0)


def _gain_range(A, B, C, Ac, Bc, Cc, k_max: float = 100.0, tol: float = 1e-4):
    """Common factor range ``(k_lo, k_hi)`` on all commands around 1 keeping the loop stable."""
    def edge(inside, outside):
        if _closed_loop_stable(A, B, C, Ac, Bc, Cc, outside):
            return outside
        while abs(outside - inside) > tol * max(1.0, abs(inside)):
            mid = 0.5 * (inside + outside)
            if _closed_loop_stable(A, B, C, Ac, Bc, Cc, mid):
                inside = mid
            else:
                outside = mid
        return inside

    if not _closed_loop_stable(A, B, C, Ac, Bc, Cc, 1.0):
        return (math.nan, math.nan)
    return edge(1.0, 0.0), edge(1.0, k_max)
