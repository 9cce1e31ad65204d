"""Progress of an IPOPT solve: one line per iteration (throttled) with objective and violation.

:class:`IterationProgress` is a CasADi ``iteration_callback``: IPOPT calls it after
every iteration with the current iterate; it prints ``IPOPT iteration k: objective
J, constraint violation v`` through the tuning's ``progress(line)`` callable, at
most once per :data:`MIN_INTERVAL_S` (and always for the first iteration).  An
interrupt raised in it stops IPOPT (CasADi reports ``User_Requested_Stop``; the
caller's :func:`hldesign.interrupts.check_interrupt` turns that into the interrupt).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

__all__ = ["IterationProgress", "MIN_INTERVAL_S", "crossings_eta"]

#: Shortest time between two progress lines of one solve [s].
MIN_INTERVAL_S = 2.0


class IterationProgress(ca.Callback):
    """IPOPT ``iteration_callback`` printing the objective and the worst constraint violation.

    Parameters
    ----------
    say : callable
        ``say(line)``.
    nx, ng : int
        Decision variables and constraint rows of the NLP.
    lbg, ubg : array_like
        Constraint bounds (the violation is ``max(g - ubg, lbg - g, 0)``).
    scale : float
        The objective is printed as ``f * scale`` (undo the NLP's normalisation).
    label : str
        What is solved (``"round 1"``, ``"phase 1"``).
    """

    def __init__(self, say, nx: int, ng: int, lbg, ubg, scale: float = 1.0,
                 label: str = "IPOPT"):
        ca.Callback.__init__(self)
        self._say = say
        self._sizes = {"x": nx, "f": 1, "g": ng, "lam_x": nx, "lam_g": ng, "lam_p": 0}
        self._lbg = np.asarray(lbg, dtype=float).reshape(-1)
        self._ubg = np.asarray(ubg, dtype=float).reshape(-1)
        self._scale = float(scale)
        self._label = label
        self._iteration = 0
        self._last = -np.inf
        self.construct("iteration_progress", {})

    def get_n_in(self):  # noqa: D102 - CasADi API
        return ca.nlpsol_n_out()

    def get_n_out(self):  # noqa: D102
        return 1

    def get_name_in(self, i):  # noqa: D102
        return ca.nlpsol_out(i)

    def get_name_out(self, i):  # noqa: D102
        return "ret"

    def get_sparsity_in(self, i):  # noqa: D102
        n = self._sizes.get(ca.nlpsol_out(i), 0)
        return ca.Sparsity.dense(n, 1) if n else ca.Sparsity(0, 0)

    def eval(self, arg):  # noqa: D102
        from hldesign.interrupts import check_interrupt

        check_interrupt()
        self._iteration += 1
        now = time.monotonic()
        if self._iteration == 1 or now - self._last >= MIN_INTERVAL_S:
            self._last = now
            f = float(arg[1]) * self._scale
            g = np.asarray(arg[2], dtype=float).reshape(-1)
            viol = float(np.max(np.maximum(np.maximum(g - self._ubg, self._lbg - g), 0.0),
                                initial=0.0)) if g.size else 0.0
            self._say(f"  {self._label}: IPOPT iteration {self._iteration}: objective "
                      f"{f:.5g}, constraint violation {viol:.3g}")
        return [0]


def crossings_eta(say, what: str, min_interval: float = MIN_INTERVAL_S):
    """``progress(done, total)`` for :meth:`hldesign.execution.Executor.map`: throttled lines
    ``"  <what>: 37/200 crossings, 12 s, ETA 54 s"`` through ``say`` (None if ``say`` is None).

    Parameters
    ----------
    say : callable or None
        ``say(line)``.
    what : str
        The phase, e.g. ``"verify 1000 km/h"``.
    min_interval : float
        Shortest time between two lines [s] (the last crossing is always reported).
    """
    if say is None:
        return None
    t0 = time.monotonic()
    last = [-float("inf")]   # the first crossing is reported (with a first ETA)

    def progress(done: int, total: int) -> None:
        now = time.monotonic()
        if done < total and now - last[0] < min_interval:
            return
        last[0] = now
        elapsed = now - t0
        eta = elapsed / done * (total - done) if done else float("inf")
        say(f"  {what}: {done}/{total} crossings, {elapsed:.0f} s, ETA {eta:.0f} s")

    return progress
