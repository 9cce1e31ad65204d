"""Compiled (numba) kernels of the car-body model with smooth Coulomb friction.

Module-level functions so that numba can cache the machine code on disk
(``cache=True``: in ``__pycache__``, the user's cache folder or ``NUMBA_CACHE_DIR``); a new
process then loads them instead of compiling for seconds.  Where numba finds no writable
cache location (a read-only install without a writable home) the kernels are compiled
in memory in every process instead (:func:`_jit`).  Imported only when friction is
used (numba is an optional dependency).  The Python wrappers are in
:mod:`hldesign.identification.carbody` (``simulate`` with ``friction > 0`` and
``simulate_friction_sensitivity``).
"""

import math

import numba
import numpy as np

__all__ = ["friction_run", "sensitivity_run"]


def _jit(fn):
    """``numba.njit(cache=True)``, or without the disk cache where numba has no place to
    write it (it then refuses at decoration: "cannot cache function ...")."""
    try:
        return numba.njit(cache=True)(fn)
    except RuntimeError:
        return numba.njit(cache=False)(fn)


@_jit
def _fr_forces(x, zu, vu, a, k, c, fr, v0, out):
    for i in range(2):
        s = 1.0 if i == 0 else -1.0
        dz = x[0] + s * a * x[2] - zu[i]
        dv = x[1] + s * a * x[3] - vu[i]
        out[i] = k * dz + c * dv + fr * math.tanh(dv / v0)
        out[2 + i] = dv


@_jit
def _fr_rhs(x, zu, vu, a, k, c, fr, v0, mc, inertia, f, dx):
    _fr_forces(x, zu, vu, a, k, c, fr, v0, f)
    dx[0] = x[1]
    dx[1] = -(f[0] + f[1]) / mc
    dx[2] = x[3]
    dx[3] = -a * (f[0] - f[1]) / inertia


@_jit
def _herm(z0, v0, z1, v1, h, tau, zo, vo):
    s = tau / h
    for i in range(2):
        zo[i] = ((2 * s**3 - 3 * s**2 + 1) * z0[i] + (s**3 - 2 * s**2 + s) * h * v0[i]
                 + (-2 * s**3 + 3 * s**2) * z1[i] + (s**3 - s**2) * h * v1[i])
        vo[i] = ((6 * s**2 - 6 * s) / h * z0[i] + (3 * s**2 - 4 * s + 1) * v0[i]
                 + (-6 * s**2 + 6 * s) / h * z1[i] + (3 * s**2 - 2 * s) * v1[i])


@_jit
def _axpy(x, h, kk, out):
    for i in range(4):
        out[i] = x[i] + h * kk[i]


@_jit
def friction_run(Z, V, dt, a, mc, inertia, k, c, fr, v0, x0, substeps):
    n = Z.shape[1]
    x = x0.copy()
    xt = np.zeros(4)
    Fs = np.zeros((2, n))
    f = np.zeros(4)
    DV = np.zeros((2, n))
    k1 = np.zeros(4)
    k2 = np.zeros(4)
    k3 = np.zeros(4)
    k4 = np.zeros(4)
    za = np.zeros(2)
    va = np.zeros(2)
    zm = np.zeros(2)
    vm = np.zeros(2)
    ze = np.zeros(2)
    ve = np.zeros(2)
    h = dt / substeps
    _fr_forces(x, Z[:, 0], V[:, 0], a, k, c, fr, v0, f)
    Fs[0, 0] = f[0]
    Fs[1, 0] = f[1]
    DV[0, 0] = f[2]
    DV[1, 0] = f[3]
    for kk in range(n - 1):
        z0 = Z[:, kk]
        w0 = V[:, kk]
        z1 = Z[:, kk + 1]
        w1 = V[:, kk + 1]
        for j in range(substeps):
            _herm(z0, w0, z1, w1, dt, j * h, za, va)
            _herm(z0, w0, z1, w1, dt, j * h + 0.5 * h, zm, vm)
            _herm(z0, w0, z1, w1, dt, j * h + h, ze, ve)
            _fr_rhs(x, za, va, a, k, c, fr, v0, mc, inertia, f, k1)
            _axpy(x, 0.5 * h, k1, xt)
            _fr_rhs(xt, zm, vm, a, k, c, fr, v0, mc, inertia, f, k2)
            _axpy(x, 0.5 * h, k2, xt)
            _fr_rhs(xt, zm, vm, a, k, c, fr, v0, mc, inertia, f, k3)
            _axpy(x, h, k3, xt)
            _fr_rhs(xt, ze, ve, a, k, c, fr, v0, mc, inertia, f, k4)
            for i in range(4):
                x[i] += h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
        _fr_forces(x, z1, w1, a, k, c, fr, v0, f)
        Fs[0, kk + 1] = f[0]
        Fs[1, kk + 1] = f[1]
        DV[0, kk + 1] = f[2]
        DV[1, kk + 1] = f[3]
    return Fs, DV


@_jit
def _sens_forces(y, zu, vu, a, k, c, fr, v0, F, dF):
    # F[i] and dF[i, j] (direction j) of unit i at the augmented state y
    for i in range(2):
        s = 1.0 if i == 0 else -1.0
        dz = y[0] + s * a * y[2] - zu[i]
        dv = y[1] + s * a * y[3] - vu[i]
        th = math.tanh(dv / v0)
        F[i] = k * dz + c * dv + fr * th
        kd = c + fr * (1.0 - th * th) / v0
        for j in range(7):
            b = 4 + 4 * j
            dF[i, j] = (k * (y[b] + s * a * y[b + 2])
                        + kd * (y[b + 1] + s * a * y[b + 3]))
        dF[i, 0] += dz
        dF[i, 1] += dv
        dF[i, 2] += th


@_jit
def _sens_rhs(y, zu, vu, p, F, dF, dy):
    a, k, c, fr, v0, mc, inertia = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    _sens_forces(y, zu, vu, a, k, c, fr, v0, F, dF)
    dy[0] = y[1]
    dy[1] = -(F[0] + F[1]) / mc
    dy[2] = y[3]
    dy[3] = -a * (F[0] - F[1]) / inertia
    for j in range(7):
        b = 4 + 4 * j
        dy[b] = y[b + 1]
        dy[b + 1] = -(dF[0, j] + dF[1, j]) / mc
        dy[b + 2] = y[b + 3]
        dy[b + 3] = -a * (dF[0, j] - dF[1, j]) / inertia


@_jit
def _sens_rk4(y, Z, V, kk, dt, tau, h, p, F, dF, K, yt, U):
    # one RK4 substep from tau in sample interval kk; K (4, m) stages, U (6, 2) inputs
    z0, w0, z1, w1 = Z[:, kk], V[:, kk], Z[:, kk + 1], V[:, kk + 1]
    _herm(z0, w0, z1, w1, dt, tau, U[0], U[1])
    _herm(z0, w0, z1, w1, dt, tau + 0.5 * h, U[2], U[3])
    _herm(z0, w0, z1, w1, dt, tau + h, U[4], U[5])
    m = y.size
    _sens_rhs(y, U[0], U[1], p, F, dF, K[0])
    for st in range(3):
        fac = h if st == 2 else 0.5 * h
        for r in range(m):
            yt[r] = y[r] + fac * K[st, r]
        u = 2 if st < 2 else 4
        _sens_rhs(yt, U[u], U[u + 1], p, F, dF, K[st + 1])
    for r in range(m):
        y[r] += h / 6.0 * (K[0, r] + 2 * K[1, r] + 2 * K[2, r] + K[3, r])


@_jit
def sensitivity_run(Z, V, dt, p, x0, substeps):
    n = Z.shape[1]
    y = np.zeros(32)
    for r in range(4):
        y[r] = x0[r]
        y[4 + 4 * (3 + r) + r] = 1.0
    yt = np.zeros(32)
    K = np.zeros((4, 32))
    U = np.zeros((6, 2))
    F = np.zeros(2)
    dF = np.zeros((2, 7))
    Fs = np.zeros((2, n))
    S = np.zeros((2, n, 7))
    h = dt / substeps
    for kk in range(n):
        if kk > 0:
            for jj in range(substeps):
                _sens_rk4(y, Z, V, kk - 1, dt, jj * h, h, p, F, dF, K, yt, U)
            for r in range(4, 32):  # a decayed sensitivity would go subnormal (100x slower)
                if abs(y[r]) < 1e-200:
                    y[r] = 0.0
        _sens_forces(y, Z[:, kk], V[:, kk], p[0], p[1], p[2], p[3], p[4], F, dF)
        Fs[:, kk] = F
        S[:, kk, :] = dF
    return Fs, S
