"""Hand-written numba RK4 of the 3d capsule on flexible guideway spans (docs/model.md).

An independent second implementation of the equations of ``docs/model.md`` for
``build_capsule_model(layout="3d", guideway="flexible", magnets="linear")``,
written directly from the document, not from the CasADi builder:

* car body (bounce z_c, pitch theta, sway y_c, yaw psi, roll phi_c), front and
  rear frames at x_f = +-``frame_half_spacing`` (vertical z_f, lateral y_f, roll
  phi_f), four magnet sets (frame x side, sides at y = +-``magnets.half_track``);
* primary levitation ``f = k_pv/2 D + c_pv/2 dD/dt`` with
  ``D = w_bar + r_bar - (z_f +- h_m phi_f)``, guidance
  ``f = k_pl/2 D_l + c_pl/2 dD_l/dt`` with ``D_l = +-(y_f - r_lat)``;
* secondary vertical ``D = (z_f +- b_s phi_f) - (z_c - x_f theta +- b_s phi_c)``,
  lateral ``D = y_f - (y_c + x_f psi + h_cg phi_c)``;
* every element adds ``Q = -f dD/dq``; the weight ``F0 = g (m_c/2 + m_f)/2`` of
  each set presses on the beam through ``w_bar``;
* simply supported spans, modal mass ``m_g L / 2``, ``omega_k = (k pi/L)^2
  sqrt(EI/m_g)``, modal damping ``zeta``; only the 2-slot window of spans the
  magnets touch is integrated; after a step that moves the window on, slot 0
  takes slot 1's state and slot 1 starts at rest.

The moving-load shape functions (the mean of ``sin(k pi x / L)`` over the magnet
and its time derivative) are either computed inside the loop from the vehicle
position (``inline_shapes=True``, the independent check: the window index and
the shape functions are recomputed here) or read from hldesign's input schedule
(``inline_shapes=False``, the like-for-like timing: hldesign's compiled loop
also reads them from the schedule).  The track irregularity averages are always
read from the schedule (they are data, like the shape functions).

Numba is an optional dependency (the ``bench`` extra); importing this module
without it raises ``ImportError``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["HandwrittenCapsule", "N_Q", "N_STATES"]

N_Q = 17  # 5 car body + 2 x 3 frame + 2 slots x 3 modes
N_STATES = 2 * N_Q
N_SLOTS = 2
N_MODES = 3
N_IRR = 16  # per set (front_left, front_right, rear_left, rear_right): r_v, dr_v, r_l, dr_l
N_SHAPE = 2 * N_SLOTS * N_MODES  # per frame, slot, mode
N_IN = N_IRR + 2 * N_SHAPE  # irregularities, shapes, shape rates

# indices into the constant vector
(C_MC, C_JP, C_JY, C_JR, C_MF, C_JF, C_XF, C_HCG, C_KPV, C_CPV, C_KPL, C_CPL, C_KSV, C_CSV,
 C_KSL, C_CSL, C_BS, C_HM, C_LM, C_L, C_NSPAN, C_MG, C_EI, C_ZETA, C_G, C_X0, C_V, C_DT,
 C_REAR) = range(29)
N_CONST = 29

_SETS = ("front_left", "front_right", "rear_left", "rear_right")
_FRAMES = ("front", "rear")


@numba.njit(cache=True)
def _shapes(X, n0, c, out):
    """Shape functions and rates of frames x slots x modes at car-body position X."""
    L = c[C_L]
    lm = c[C_LM]
    v = c[C_V]
    nspan = int(c[C_NSPAN])
    for i in range(2):
        x_off = c[C_XF] if i == 0 else -c[C_XF]
        for s in range(N_SLOTS):
            for k in range(N_MODES):
                out[N_IRR + i * 6 + s * 3 + k] = 0.0
                out[N_IRR + N_SHAPE + i * 6 + s * 3 + k] = 0.0
            span = n0 + s
            if span < 0 or span >= nspan:
                continue
            local = X + x_off - span * L
            a = local - 0.5 * lm
            b = local + 0.5 * lm
            lo = min(max(a, 0.0), L)
            hi = min(max(b, 0.0), L)
            if hi <= lo:
                continue
            in_a = 1.0 if (a > 0.0 and a < L) else 0.0
            in_b = 1.0 if (b > 0.0 and b < L) else 0.0
            for k in range(N_MODES):
                wk = (k + 1) * math.pi / L
                out[N_IRR + i * 6 + s * 3 + k] = (math.cos(wk * lo) - math.cos(wk * hi)) / (wk * lm)
                out[N_IRR + N_SHAPE + i * 6 + s * 3 + k] = v * (
                    in_b * math.sin(wk * hi) - in_a * math.sin(wk * lo)) / lm


@numba.njit(cache=True)
def _deck_under_frame(i, q, qd, u):
    """Mean deflection under frame ``i``'s magnets and its rate (window slots 0, 1)."""
    w = 0.0
    wd = 0.0
    for j in range(N_SHAPE // 2):
        psi = u[N_IRR + i * 6 + j]
        psid = u[N_IRR + N_SHAPE + i * 6 + j]
        w += q[11 + j] * psi
        wd += qd[11 + j] * psi + q[11 + j] * psid
    return w, wd


@numba.njit(cache=True)
def _primary(i, side, w, wd, q, qd, u, c, Q):
    """Levitation and guidance forces of one magnet side of frame ``i`` into ``Q``."""
    hm = c[C_HM]
    iz = 5 + 3 * i
    iy = iz + 1
    ip = iz + 2
    sg = 1.0 if side == 0 else -1.0
    a = 4 * (2 * i + side)
    F0 = c[C_G] * (0.5 * c[C_MC] + c[C_MF]) / 2.0
    # primary levitation
    gap = w + u[a] - (q[iz] + sg * hm * q[ip])
    gapd = wd + u[a + 1] - (qd[iz] + sg * hm * qd[ip])
    f = 0.5 * c[C_KPV] * gap + 0.5 * c[C_CPV] * gapd
    Q[iz] += f
    Q[ip] += f * sg * hm
    for j in range(N_SHAPE // 2):
        Q[11 + j] -= (f + F0) * u[N_IRR + i * 6 + j]
    # primary guidance
    gl = sg * (q[iy] - u[a + 2])
    gld = sg * (qd[iy] - u[a + 3])
    fl = 0.5 * c[C_KPL] * gl + 0.5 * c[C_CPL] * gld
    Q[iy] -= fl * sg


@numba.njit(cache=True)
def _secondary(i, side, q, qd, c, Q):
    """Secondary vertical and lateral forces of one side of frame ``i`` into ``Q``."""
    bs = c[C_BS]
    hcg = c[C_HCG]
    x_off = c[C_XF] if i == 0 else -c[C_XF]
    iz = 5 + 3 * i
    iy = iz + 1
    ip = iz + 2
    sg = 1.0 if side == 0 else -1.0
    # secondary vertical
    d = (q[iz] + sg * bs * q[ip]) - (q[0] - x_off * q[1] + sg * bs * q[4])
    dd = (qd[iz] + sg * bs * qd[ip]) - (qd[0] - x_off * qd[1] + sg * bs * qd[4])
    fs = 0.5 * c[C_KSV] * d + 0.5 * c[C_CSV] * dd
    Q[iz] -= fs
    Q[ip] -= fs * sg * bs
    Q[0] += fs
    Q[1] -= fs * x_off
    Q[4] += fs * sg * bs
    # secondary lateral
    d = q[iy] - (q[2] + x_off * q[3] + hcg * q[4])
    dd = qd[iy] - (qd[2] + x_off * qd[3] + hcg * qd[4])
    fs = 0.5 * c[C_KSL] * d + 0.5 * c[C_CSL] * dd
    Q[iy] -= fs
    Q[2] += fs
    Q[3] += fs * x_off
    Q[4] += fs * hcg


@numba.njit(cache=True)
def _beam_modes(q, qd, c, Q):
    """Modal stiffness and damping of the window's span modes (modal mass m_g L / 2), and
    the division of their forces by that mass."""
    L = c[C_L]
    mm = 0.5 * c[C_MG] * L
    cw = math.sqrt(c[C_EI] / c[C_MG])
    zeta = c[C_ZETA]
    for s in range(N_SLOTS):
        for k in range(N_MODES):
            om = ((k + 1) * math.pi / L) ** 2 * cw
            j = 11 + 3 * s + k
            Q[j] -= mm * (om * om * q[j] + 2.0 * zeta * om * qd[j])
            Q[j] /= mm


@numba.njit(cache=True)
def _accelerations(Q, qd, c, xdot):
    """``xdot = [qd; M^-1 Q]`` (the rigid bodies' masses and inertias)."""
    Q[0] /= c[C_MC]
    Q[1] /= c[C_JP]
    Q[2] /= c[C_MC]
    Q[3] /= c[C_JY]
    Q[4] /= c[C_JR]
    for i in range(2):
        Q[5 + 3 * i] /= c[C_MF]
        Q[6 + 3 * i] /= c[C_MF]
        Q[7 + 3 * i] /= c[C_JF]
    for j in range(N_Q):
        xdot[j] = qd[j]
        xdot[N_Q + j] = Q[j]


@numba.njit(cache=True)
def _rhs(x, u, c, xdot):
    """x' = f(x, u): u = [irregularities (16), shapes (12), shape rates (12)]."""
    q = x[:N_Q]
    qd = x[N_Q:]
    Q = np.zeros(N_Q)
    for i in range(2):
        w, wd = _deck_under_frame(i, q, qd, u)
        for side in range(2):
            _primary(i, side, w, wd, q, qd, u, c, Q)
            _secondary(i, side, q, qd, c, Q)
    _beam_modes(q, qd, c, Q)
    _accelerations(Q, qd, c, xdot)


@numba.njit(cache=True)
def _window_start(X, c):
    return int(math.floor((X - c[C_REAR]) / c[C_L]))


@numba.njit(cache=True)
def _stage_input(k, stage, X, n0, c, inline, U0, Um, U1, u):
    src = U0 if stage == 0 else (Um if stage == 1 else U1)
    if inline:
        for j in range(N_IRR):
            u[j] = src[k, j]
        _shapes(X, n0, c, u)
    else:
        for j in range(N_IN):
            u[j] = src[k, j]


@numba.njit(cache=True)
def run_rk4(x0, c, n_steps, U0, Um, U1, inline):
    """Integrate ``n_steps`` RK4 steps; returns states (n_steps + 1, 34) and window starts."""
    dt = c[C_DT]
    X0 = c[C_X0]
    v = c[C_V]
    Xs = np.empty((n_steps + 1, N_STATES))
    n0s = np.empty(n_steps + 1, dtype=np.int64)
    x = x0.copy()
    Xs[0] = x
    k1 = np.empty(N_STATES)
    k2 = np.empty(N_STATES)
    k3 = np.empty(N_STATES)
    k4 = np.empty(N_STATES)
    xt = np.empty(N_STATES)
    u = np.empty(N_IN)
    n0 = _window_start(X0, c)
    n0s[0] = n0
    for k in range(n_steps):
        t = dt * k
        Xa = X0 + v * t
        Xm = X0 + v * (t + 0.5 * dt)
        Xb = X0 + v * (dt * (k + 1))
        _stage_input(k, 0, Xa, n0, c, inline, U0, Um, U1, u)
        _rhs(x, u, c, k1)
        _stage_input(k, 1, Xm, n0, c, inline, U0, Um, U1, u)
        for j in range(N_STATES):
            xt[j] = x[j] + 0.5 * dt * k1[j]
        _rhs(xt, u, c, k2)
        for j in range(N_STATES):
            xt[j] = x[j] + 0.5 * dt * k2[j]
        _rhs(xt, u, c, k3)
        _stage_input(k, 2, Xb, n0, c, inline, U0, Um, U1, u)
        for j in range(N_STATES):
            xt[j] = x[j] + dt * k3[j]
        _rhs(xt, u, c, k4)
        for j in range(N_STATES):
            x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        n1 = _window_start(Xb, c)
        if n1 > n0:  # the window moves on: slot 0 <- slot 1, slot 1 at rest
            for off in (0, N_Q):
                for m in range(N_MODES):
                    x[off + 11 + m] = x[off + 14 + m]
                    x[off + 14 + m] = 0.0
            n0 = n1
        Xs[k + 1] = x
        n0s[k + 1] = n0
    return Xs, n0s


@numba.njit(cache=True)
def outputs(Xs, n0s, c, U0, inline):
    """Vertical gaps (n, 4), lateral gaps (n, 4) and accelerations q'' (n, 17) at the states."""
    n = Xs.shape[0]
    gv = np.empty((n, 4))
    gl = np.empty((n, 4))
    acc = np.empty((n, N_Q))
    u = np.empty(N_IN)
    xdot = np.empty(N_STATES)
    hm = c[C_HM]
    for k in range(n):
        x = Xs[k]
        if inline:
            for j in range(N_IRR):
                u[j] = U0[k, j]
            _shapes(c[C_X0] + c[C_V] * (c[C_DT] * k), n0s[k], c, u)
        else:
            for j in range(N_IN):
                u[j] = U0[k, j]
        _rhs(x, u, c, xdot)
        for j in range(N_Q):
            acc[k, j] = xdot[N_Q + j]
        for i in range(2):
            w = 0.0
            for j in range(N_SHAPE // 2):
                w += x[11 + j] * u[N_IRR + i * 6 + j]
            for side in range(2):
                sg = 1.0 if side == 0 else -1.0
                a = 4 * (2 * i + side)
                gv[k, 2 * i + side] = w + u[a] - (x[5 + 3 * i] + sg * hm * x[7 + 3 * i])
                gl[k, 2 * i + side] = sg * (x[6 + 3 * i] - u[a + 2])
    return gv, gl, acc


class HandwrittenCapsule:
    """The numba loop set up for one hldesign model, parameter vector and input schedule.

    Parameters
    ----------
    model : hldesign.model.system.Model
        A ``layout="3d", guideway="flexible", magnets="linear", modes_per_span=3,
        transverse_modes_per_span=0`` model
        (only its parameter names/values and geometry are read, never its equations).
    schedule : hldesign.simulation.schedule.InputSchedule
        The schedule of the run (irregularity averages; shape functions when
        ``inline_shapes`` is false).
    speed : float
        Vehicle speed [m/s].
    dt : float
        Step [s].
    start_position : float
        Car-body centre at t = 0 [m].
    parameters : dict, optional
        Parameter overrides ``{dotted name: value}``.
    """

    def __init__(self, model, schedule, speed, dt, start_position, parameters=None):
        ps = model.parameter_set
        opts = model.options
        if (opts.get("layout"), opts.get("guideway"), opts.get("magnets"),
                opts.get("modes_per_span"), opts.get("transverse_modes_per_span", 0)) != (
                    "3d", "flexible", "linear", 3, 0):
            raise ValueError("the hand-written loop implements the 3d / flexible / linear / "
                             "3-mode model with laterally rigid spans only "
                             "(transverse_modes_per_span=0)")
        val = dict(zip(model.parameter_names, model.parameter_vector(parameters)))
        flat = ps.flat()

        def get(name):
            return val[name] if name in val else flat[name]

        c = np.zeros(N_CONST)
        c[C_MC] = get("vehicle.carbody_mass")
        c[C_JP] = get("vehicle.carbody_pitch_inertia")
        c[C_JY] = get("vehicle.carbody_yaw_inertia")
        c[C_JR] = get("vehicle.carbody_roll_inertia")
        c[C_MF] = get("vehicle.frame_mass")
        c[C_JF] = get("vehicle.frame_roll_inertia")
        c[C_XF] = get("vehicle.frame_half_spacing")
        c[C_HCG] = get("vehicle.carbody_cg_height")
        c[C_KPV] = get("primary.vertical_stiffness")
        c[C_CPV] = get("primary.vertical_damping")
        c[C_KPL] = get("primary.lateral_stiffness")
        c[C_CPL] = get("primary.lateral_damping")
        c[C_KSV] = get("secondary.vertical_stiffness")
        c[C_CSV] = get("secondary.vertical_damping")
        c[C_KSL] = get("secondary.lateral_stiffness")
        c[C_CSL] = get("secondary.lateral_damping")
        c[C_BS] = get("secondary.half_track")
        c[C_HM] = get("magnets.half_track")
        c[C_LM] = get("magnets.length")
        c[C_L] = get("guideway.span_length")
        c[C_NSPAN] = get("guideway.span_count")
        c[C_MG] = get("guideway.mass_per_length")
        c[C_EI] = get("guideway.youngs_modulus") * get("guideway.second_moment_of_area")
        c[C_ZETA] = get("guideway.damping_ratio")
        c[C_G] = get("environment.gravity")
        c[C_X0] = start_position
        c[C_V] = speed
        c[C_DT] = dt
        c[C_REAR] = c[C_XF] + 0.5 * c[C_LM]  # rear end of the rear magnet behind the centre
        self.c = c
        self.n_steps = schedule.n_steps
        idx = {n: i for i, n in enumerate(model.input_names)}
        rows = []
        for s in _SETS:
            rows += [idx[f"irr_vertical_{s}"], idx[f"irr_vertical_rate_{s}"],
                     idx[f"irr_lateral_{s}"], idx[f"irr_lateral_rate_{s}"]]
        for suffix in ("", "_rate"):
            for f in _FRAMES:
                for sl in range(N_SLOTS):
                    for m in range(N_MODES):
                        rows.append(idx[f"shape_{f}_s{sl}_m{m + 1}{suffix}"])
        rows = np.array(rows)
        self.U0 = np.ascontiguousarray(schedule.u_start[rows].T)
        self.Um = np.ascontiguousarray(schedule.u_mid[rows].T)
        self.U1 = np.ascontiguousarray(schedule.u_end[rows].T)
        self.x0 = np.zeros(N_STATES)

    def run(self, inline_shapes: bool = True):
        """Integrate; returns states ``(n_steps + 1, 34)`` and window starts ``(n_steps + 1,)``."""
        return run_rk4(self.x0, self.c, self.n_steps, self.U0, self.Um, self.U1,
                       inline_shapes)

    def outputs(self, Xs, n0s, inline_shapes: bool = True) -> dict:
        """hldesign-named channels (gaps, car-body and frame accelerations) of a run."""
        gv, gl, acc = outputs(Xs, n0s, self.c, self.U0, inline_shapes)
        xf = self.c[C_XF]
        ch = {}
        for j, s in enumerate(_SETS):
            ch[f"gap_vertical_{s}"] = gv[:, j]
            ch[f"gap_lateral_{s}"] = gl[:, j]
        for j, n in enumerate(("carbody_vertical", "carbody_pitch", "carbody_lateral",
                               "carbody_yaw", "carbody_roll")):
            ch[f"acc_{n}"] = acc[:, j]
        for i, f in enumerate(_FRAMES):
            for j, kind in enumerate(("vertical", "lateral", "roll")):
                ch[f"acc_frame_{kind}_{f}"] = acc[:, 5 + 3 * i + j]
        ch["acc_carbody_vertical_front"] = acc[:, 0] - xf * acc[:, 1]
        ch["acc_carbody_vertical_rear"] = acc[:, 0] + xf * acc[:, 1]
        ch["acc_carbody_lateral_front"] = acc[:, 2] + xf * acc[:, 3]
        ch["acc_carbody_lateral_rear"] = acc[:, 2] - xf * acc[:, 3]
        return ch
