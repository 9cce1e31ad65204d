"""Compiled (numba) kernels of the independent rig-log generator (:mod:`hldesign.rig.generator`).

Module-level functions so that the generator's tick loop is split into one job per
function (plant derivative, sensor read, controller tick, RK4 step); imported only when a
log is generated (numba is an optional dependency).  Compiled in memory per process
(``cache=False``, as before the split).
"""

import math

import numba
import numpy as np

__all__ = ["run"]

_jit = numba.njit(cache=False)


@_jit
def _deriv(xcb, P, u, dx, dP, Ap, Bp, Cp, geo, fr, fv, ftr):
    """Car body (4 states) and platform cascades (``P``) derivatives; unit forces in ``ftr``."""
    mc, ks, cs, a, inertia = geo[0], geo[1], geo[2], geo[5], geo[6]
    npf = Ap.shape[0]
    fsum = 0.0
    msum = 0.0
    for i in range(2):
        xi = a if i == 0 else -a
        zp = 0.0
        vp = 0.0
        for j in range(npf):
            zp += Cp[j] * P[i, j]
        for j in range(npf):
            s = Bp[j] * u[i]
            for m in range(npf):
                s += Ap[j, m] * P[i, m]
            dP[i, j] = s
            vp += Cp[j] * s
        dz = xcb[0] + xi * xcb[2] - zp
        dv = xcb[1] + xi * xcb[3] - vp
        f = ks * dz + cs * dv
        if fr > 0.0:
            f += fr * math.tanh(dv / fv)
        ftr[i] = f
        fsum += f
        msum += xi * f
    dx[0] = xcb[1]
    dx[1] = -fsum / mc
    dx[2] = xcb[3]
    dx[3] = -msum / inertia


@_jit
def _sensors(k, xcb, P, u, Cp, gain, off, dx1, ftr, out_zb, out_F, out_ac):
    """The readings of tick ``k`` (``_deriv`` evaluated at the tick: ``dx1``, ``ftr``)."""
    npf = P.shape[1]
    for i in range(2):
        zp = 0.0
        for j in range(npf):
            zp += Cp[j] * P[i, j]
        out_zb[i, k] = zp
        out_F[i, k] = gain * ftr[i] + off[i]
    out_ac[k] = dx1[1]


@_jit
def _controller(k, tk, Tc, h, isub, gain, off, Ftrue, nF, use_fb, dF, Pv, Qv, zg, zv, cmd):
    """Virtual-bogie tick ``k`` on the force read ``dF`` [s] earlier; command into ``cmd``."""
    tr = tk - dF
    for i in range(2):
        fc = 0.0
        nidx = -1
        if tr >= 0.0:
            pos = tr / h
            j0 = int(math.floor(pos + 1e-9))
            w1 = pos - j0
            if j0 >= isub:
                j0 = isub
                w1 = 0.0
            j1 = min(j0 + 1, isub)
            fc = gain * ((1 - w1) * Ftrue[i, j0] + w1 * Ftrue[i, j1]) + off[i]
            nidx = int(math.floor(tr / Tc + 1e-9))
        if use_fb and nidx >= 0:
            fc += nF[i, nidx]
        z0 = zv[i, 0]
        v0 = zv[i, 1]
        zv[i, 0] = Pv[0, 0] * z0 + Pv[0, 1] * v0 + Qv[0, 0] * fc + Qv[0, 1] * zg[i, k]
        zv[i, 1] = Pv[1, 0] * z0 + Pv[1, 1] * v0 + Qv[1, 0] * fc + Qv[1, 1] * zg[i, k]
        cmd[i, k] = zv[i, 0]


@_jit
def _rk4(xcb, P, u, h, Ap, Bp, Cp, geo, fr, fv, ftr, dx, dP):
    """One classical RK4 step ``h`` [s]; returns the new ``(xcb, P)``."""
    dx1, dx2, dx3, dx4 = dx[0], dx[1], dx[2], dx[3]
    dP1, dP2, dP3, dP4 = dP[0], dP[1], dP[2], dP[3]
    _deriv(xcb, P, u, dx1, dP1, Ap, Bp, Cp, geo, fr, fv, ftr)
    _deriv(xcb + 0.5 * h * dx1, P + 0.5 * h * dP1, u, dx2, dP2, Ap, Bp, Cp, geo, fr, fv, ftr)
    _deriv(xcb + 0.5 * h * dx2, P + 0.5 * h * dP2, u, dx3, dP3, Ap, Bp, Cp, geo, fr, fv, ftr)
    _deriv(xcb + h * dx3, P + h * dP3, u, dx4, dP4, Ap, Bp, Cp, geo, fr, fv, ftr)
    xcb = xcb + h / 6.0 * (dx1 + 2 * dx2 + 2 * dx3 + dx4)
    P = P + h / 6.0 * (dP1 + 2 * dP2 + 2 * dP3 + dP4)
    return xcb, P


@_jit
def run(n_ticks, ns, Tc, geo, Ap, Bp, Cp, Pv, Qv, zg, nF, use_fb, dF, dC, fr, fv, off):
    """Simulate ``n_ticks`` controller ticks; returns the noise-free ``(zb, F, ac)``."""
    gain = geo[4]
    npf = Ap.shape[0]
    h = Tc / ns
    Ftrue = np.zeros((2, n_ticks * ns + 1))
    cmd = np.zeros((2, n_ticks))
    xcb = np.zeros(4)  # zc, vc, th, om
    P = np.zeros((2, npf))
    zv = np.zeros((2, 2))
    out_zb = np.zeros((2, n_ticks))
    out_F = np.zeros((2, n_ticks))
    out_ac = np.zeros(n_ticks)
    dx = np.zeros((4, 4))
    dP = np.zeros((4, 2, npf))
    ftr = np.zeros(2)
    u = np.zeros(2)
    isub = 0
    for k in range(n_ticks):
        tk = k * Tc
        # sensors at tick k (plant state at t_k)
        _deriv(xcb, P, u, dx[0], dP[0], Ap, Bp, Cp, geo, fr, fv, ftr)
        Ftrue[0, isub] = ftr[0]
        Ftrue[1, isub] = ftr[1]
        _sensors(k, xcb, P, u, Cp, gain, off, dx[0], ftr, out_zb, out_F, out_ac)
        _controller(k, tk, Tc, h, isub, gain, off, Ftrue, nF, use_fb, dF, Pv, Qv, zg, zv, cmd)
        # plant over [t_k, t_k+1): RK4 substeps with the delayed held command
        for s in range(ns):
            t0 = tk + s * h
            for i in range(2):
                kk = int(math.floor((t0 + 0.5 * h - dC) / Tc + 1e-9))
                u[i] = cmd[i, kk] if kk >= 0 else 0.0
            xcb, P = _rk4(xcb, P, u, h, Ap, Bp, Cp, geo, fr, fv, ftr, dx, dP)
            isub += 1
            _deriv(xcb, P, u, dx[0], dP[0], Ap, Bp, Cp, geo, fr, fv, ftr)
            Ftrue[0, isub] = ftr[0]
            Ftrue[1, isub] = ftr[1]
    return out_zb, out_F, out_ac
