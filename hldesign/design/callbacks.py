"""A CasADi function of the design variables whose value and exact Jacobian come from NumPy.

The tuning NLP evaluates its expensive pieces (trajectories of sensitivity runs,
sample quantiles) outside CasADi's graph; :class:`DenseCallback` wraps such a
piece so IPOPT sees a differentiable function ``z -> value`` with the Jacobian
the piece computes itself (forward sensitivities, not finite differences).
"""

from __future__ import annotations

import casadi as ca

__all__ = ["DenseCallback"]


class DenseCallback(ca.Callback):
    """``z (nz x 1) -> value (rows x cols)`` with an exact Jacobian.

    Subclasses call ``super().__init__(nz, rows, cols)``, set their own attributes,
    then ``self.construct(name, {})``, and implement :meth:`value_and_jacobian`.
    """

    def __init__(self, nz: int, rows: int, cols: int = 1):
        ca.Callback.__init__(self)
        self.nz, self.rows, self.cols = int(nz), int(rows), int(cols)
        self._jacobian_callback = None

    def value_and_jacobian(self, z):
        """Return ``(value (rows x cols), jacobian (rows * cols x nz))`` at ``z``."""
        raise NotImplementedError

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.nz, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.rows, self.cols)

    def eval(self, arg):
        return [self.value_and_jacobian(arg[0])[0]]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian_callback = _DenseJacobian(name, self, opts)
        return self._jacobian_callback


class _DenseJacobian(ca.Callback):
    """The Jacobian of a :class:`DenseCallback` (inputs ``z`` and the nominal output)."""

    def __init__(self, name, parent: DenseCallback, opts):
        ca.Callback.__init__(self)
        self.parent = parent
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        p = self.parent
        return ca.Sparsity.dense(p.nz, 1) if i == 0 else ca.Sparsity.dense(p.rows, p.cols)

    def get_sparsity_out(self, i):
        p = self.parent
        return ca.Sparsity.dense(p.rows * p.cols, p.nz)

    def eval(self, arg):
        return [self.parent.value_and_jacobian(arg[0])[1]]
