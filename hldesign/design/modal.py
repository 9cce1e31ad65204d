"""Car-body damping ratios from the modes of the linearised model, with exact gradients.

The designer limit ``design.carbody_damping_min`` asks every car-body rigid mode (bounce,
pitch, yaw and the coupled sway-roll pair) for a damping ratio of at least that value.
:class:`CarbodyDamping` evaluates it on the exact linear model, the one ``hldesign
linear`` analyses (:func:`hldesign.linear.linearize.linearize` at the default position,
then the eigenvalues of ``A`` as in :func:`hldesign.linear.modes.modal_analysis`), so the
constraint value *is* the modal damping ratio ``zeta = -Re(lambda) / |lambda|`` of the
full model (frames, magnets and guideway modes coupled), not a frames-held-still closed
form.

Gradient (exact): the eigenvalue sensitivity of a simple eigenvalue,

.. math::

    \\frac{\\partial \\lambda}{\\partial p_j} =
    \\frac{w^H (\\mathrm{d}A/\\mathrm{d}p_j)\\, v}{w^H v},
    \\qquad \\frac{\\mathrm{d}A}{\\mathrm{d}p_j} = \\frac{\\partial A}{\\partial p_j}
    + \\sum_k \\frac{\\partial A}{\\partial x_k} \\frac{\\mathrm{d}x_{0,k}}{\\mathrm{d}p_j},

with ``v`` / ``w`` the right / left eigenvectors, ``w^H (dA/dp) v`` from a CasADi Function
of the model's symbolic ``A(x, u, p)`` (the bilinear form's gradient, no ``dA/dp``
tensor is formed), the equilibrium's shift ``dx0/dp = -A^{-1} df/dp`` when ``A`` depends
on the state (nonlinear magnets; zero for the linear models), and
``dzeta = omega (sigma d omega - omega d sigma) / |lambda|^3`` for ``lambda = sigma + i
omega``.  The frozen inputs of the operating point are taken as independent of the design
variables (they are the loads' positions and shape functions).

Mode tracking: at the start design the modes dominated by a car-body coordinate (largest
participation, as :func:`~hldesign.linear.modes.modal_analysis` names them), lowest
first, one per car-body coordinate, are the tracked modes.  At every later design each
tracked mode is the oscillatory mode whose car-body shape overlaps it most:
``S = |q_ref^H q|^2 / (|q_ref|^2 |q|^2) x (car-body participation share of the mode)``
with ``q_i = sqrt(|w_i v_i|) exp(i arg v_i)`` over the car-body position coordinates (the
mass-weighted shape of a lightly damped mechanical system, unit-free), assigned one to
one (maximum total overlap); the references then follow the matched shapes, so a row
stays with the same physical mode when frequencies cross or the sway-roll coupling
changes.  A tracked mode that is no longer oscillatory (over-damped) has ``zeta = 1``.
"""

from __future__ import annotations

import logging

import numpy as np

from hldesign.design.callbacks import DenseCallback, _DenseJacobian

__all__ = ["CarbodyDamping", "MODE_NAMES"]

log = logging.getLogger(__name__)

#: Row names of the car-body modes by their dominant coordinate at the start design.
MODE_NAMES = {"carbody_vertical": "bounce", "carbody_pitch": "pitch", "carbody_yaw": "yaw",
              "carbody_lateral": "sway-roll (lower)", "carbody_roll": "roll-sway (upper)"}

#: A tracked mode whose best overlap is below this is reported (log) as ambiguous.
WEAK_OVERLAP = 0.3


class CarbodyDamping:
    """Damping ratios of the car-body modes of ``model`` linearised at a design.

    Parameters
    ----------
    model : Model
        The capsule model (linearised at its default position).
    names : list of str
        Design variables (model parameters) the ratios are differentiated by.
    start : dict, optional
        ``{name: value [SI]}`` of the start design, where the tracked modes are chosen
        (default: the model's nominal parameters).
    """

    def __init__(self, model, names, start=None):
        import casadi as ca

        from hldesign.linear.modes import coordinate_names

        self.model, self.names = model, list(names)
        self.index = [model.parameter_index(n) for n in self.names]
        states = list(model.state_names)
        coords = coordinate_names(states)
        self.groups = list(dict.fromkeys(coords))
        self.gidx = np.array([self.groups.index(c) for c in coords])
        self.cb_coords = [g for g in self.groups if g.startswith("carbody")]
        self.cb_pos = np.array([states.index(c) for c in self.cb_coords], dtype=int)
        self.cb_all = np.array([i for i, c in enumerate(coords) if c.startswith("carbody")],
                               dtype=int)
        x, u, p = model.x, model.u, model.p
        nx = x.shape[0]
        A = ca.jacobian(model.xdot, x)
        sym = ca.SX.sym if isinstance(model.xdot, ca.SX) else ca.MX.sym
        ar, ai, vr, vi = (sym(n, nx) for n in ("ar", "ai", "vr", "vi"))
        Avr, Avi = ca.mtimes(A, vr), ca.mtimes(A, vi)
        bil = ca.vertcat(ca.dot(ar, Avr) - ca.dot(ai, Avi), ca.dot(ar, Avi) + ca.dot(ai, Avr))
        self.depends_on_state = bool(ca.depends_on(A, x))
        outs = [ca.jacobian(bil, p)] + ([ca.jacobian(bil, x)] if self.depends_on_state else [])
        self._bilinear = ca.Function("carbody_modal_bilinear", [x, u, p, ar, ai, vr, vi], outs)
        self._fp = (ca.Function("carbody_modal_fp", [x, u, p], [ca.jacobian(model.xdot, p)])
                    if self.depends_on_state else None)
        self.refs, self.labels, self.dominant = None, [], []
        self._op = None
        self._key, self._val = None, None
        self._choose(start or {})

    # ---- the linear model at a design -------------------------------------------------
    def _eig(self, values):
        import scipy.linalg

        from hldesign.linear.linearize import OperatingPoint, linear_matrices, operating_point

        if self.depends_on_state or self._op is None:
            op = operating_point(self.model, parameters=dict(values))
            self._op = op
        else:  # A(u, p) only: the equilibrium's shift does not change it (linear models)
            op0 = self._op
            op = OperatingPoint(op0.x, op0.u, self.model.parameter_vector(dict(values)),
                                op0.position)
        A = linear_matrices(self.model, op)[0]
        lam, W, V = scipy.linalg.eig(A, left=True, right=True)  # as modal_analysis
        return op, A, lam, W, V

    def _modes(self, lam, W, V):
        """Per oscillatory mode (one of each pair): index, normalised left vector, car-body
        share, unit shape, dominant coordinate."""
        scale = np.abs(lam).max() if lam.size else 1.0
        out = []
        for k in range(lam.size):
            if lam[k].imag <= 1e-9 * max(scale, 1.0):
                continue
            v = V[:, k]
            w = W[:, k].conj()
            w = w / (w @ v)
            part = np.abs(w * v)
            tot = part.sum()
            share = float(part[self.cb_all].sum() / tot) if tot > 0 else 0.0
            q = np.sqrt(part[self.cb_pos]) * np.exp(1j * np.angle(v[self.cb_pos]))
            nq = np.linalg.norm(q)
            gshare = np.bincount(self.gidx, weights=part, minlength=len(self.groups))
            out.append({"k": k, "w": w, "share": share,
                        "q": q / nq if nq > 0 else q,
                        "dominant": self.groups[int(np.argmax(gshare))]})
        return out

    def _choose(self, start):
        _op, _A, lam, W, V = self._eig(start)
        modes = [m for m in self._modes(lam, W, V) if m["dominant"].startswith("carbody")]
        modes.sort(key=lambda m: (abs(lam[m["k"]]), lam[m["k"]].imag))
        modes = modes[:len(self.cb_coords)]
        self.refs = [m["q"] for m in modes]
        self.dominant = [m["dominant"] for m in modes]
        seen = {}
        for d in self.dominant:
            seen[d] = seen.get(d, 0) + 1
            name = MODE_NAMES.get(d, d)
            self.labels.append(name if seen[d] == 1 else f"{name} ({seen[d]})")

    def _assign(self, modes):
        from scipy.optimize import linear_sum_assignment

        if not modes or not self.refs:
            return [None] * len(self.refs)
        S = np.array([[abs(np.vdot(r, m["q"])) ** 2 * m["share"] for m in modes]
                      for r in self.refs])
        rows, cols = linear_sum_assignment(-S)
        out = [None] * len(self.refs)
        for r, c in zip(rows, cols):
            out[r] = c
            if S[r, c] < WEAK_OVERLAP:
                log.info("car-body mode %s: weak overlap %.2f with its best match",
                         self.labels[r], S[r, c])
        return out

    # ---- value and gradient -------------------------------------------------------------
    def evaluate(self, pvals):
        """``(zeta (n_modes,), dzeta/dp (n_modes x n_names))`` at the design ``pvals``
        (values of :attr:`names` [SI]); the tracked modes follow the matched shapes."""
        from hldesign.interrupts import check_interrupt

        check_interrupt()  # an interrupt ends the solve here too (the Hessian's evaluations)
        pvals = np.asarray(pvals, dtype=float).ravel()
        key = pvals.tobytes()
        if key == self._key:
            return self._val
        values = dict(zip(self.names, pvals))
        op, A, lam, W, V = self._eig(values)
        modes = self._modes(lam, W, V)
        match = self._assign(modes)
        n, nv = len(self.refs), len(self.names)
        zeta, jac = np.ones(n), np.zeros((n, nv))
        dx0 = None
        if self.depends_on_state:
            fp = np.asarray(self._fp(op.x, op.u, op.p))[:, self.index]
            try:
                dx0 = -np.linalg.solve(A, fp)
            except np.linalg.LinAlgError:
                dx0 = -np.linalg.lstsq(A, fp, rcond=None)[0]
        for r, c in enumerate(match):
            if c is None:
                continue
            m = modes[c]
            self.refs[r] = m["q"]
            lk, v, w = lam[m["k"]], V[:, m["k"]], m["w"]
            outs = self._bilinear.call([op.x, op.u, op.p, w.real, w.imag, v.real, v.imag])
            dlam = np.asarray(outs[0])[:, self.index]
            if dx0 is not None:
                dlam = dlam + np.asarray(outs[1]) @ dx0
            dlam = dlam[0] + 1j * dlam[1]  # w^T v = 1 after the normalisation
            sig, om, mag = lk.real, lk.imag, abs(lk)
            zeta[r] = -sig / mag
            jac[r] = om * (sig * dlam.imag - om * dlam.real) / mag**3
        self._key, self._val = key, (zeta, jac)
        return zeta, jac

    def callback(self, name: str = "carbody_damping", reference=None):
        """A CasADi callback ``s -> zeta`` of the relative design ``s_j = p_j / ref_j``
        (``reference``: default the model's nominal values), exact Jacobian; its own
        derivative (the constraint curvature) by finite differences of that Jacobian."""
        ref = np.array([float(self.model.parameter_values[i]) for i in self.index]) \
            if reference is None else np.asarray(reference, dtype=float)
        ref = np.where(ref != 0.0, np.abs(ref), 1.0)
        return _ModalCallback(name, self, ref)


class _ModalCallback(DenseCallback):
    """``s (relative design) -> zeta`` of a :class:`CarbodyDamping`."""

    def __init__(self, name, modal: CarbodyDamping, ref):
        super().__init__(len(modal.names), len(modal.refs), 1)
        self.modal, self.ref = modal, np.asarray(ref, dtype=float)
        self.construct(name, {})

    def value_and_jacobian(self, s):
        zeta, jac = self.modal.evaluate(np.asarray(s, dtype=float).ravel() * self.ref)
        return zeta.reshape(-1, 1), jac * self.ref[None, :]

    def get_jacobian(self, name, inames, onames, opts):
        # the curvature of the rows (IPOPT's exact-Hessian part of the designer limits):
        # forward differences of the exact Jacobian in the relative design (step 1e-6)
        opts = dict(opts, enable_fd=True, fd_method="forward", fd_options={"h": 1e-6})
        self._jacobian_callback = _DenseJacobian(name, self, opts)
        return self._jacobian_callback

