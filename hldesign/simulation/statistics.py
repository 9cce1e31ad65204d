"""Running per-channel statistics of a run, accumulated chunk by chunk."""

from __future__ import annotations

import numpy as np

__all__ = ["ChannelStatistics"]


class ChannelStatistics:
    """Peaks, mean and r.m.s. of every output channel over a run.

    Parameters
    ----------
    names : sequence of str
        Channel names (rows of the output blocks passed to :meth:`add`).
    """

    def __init__(self, names) -> None:
        self.names = list(names)
        n = len(self.names)
        self.max = np.full(n, -np.inf)
        self.min = np.full(n, np.inf)
        self.t_max = np.zeros(n)
        self.t_min = np.zeros(n)
        self.sum = np.zeros(n)
        self.sumsq = np.zeros(n)
        self.count = 0

    def add(self, t, Y) -> None:
        """Add output samples ``Y`` ``(n_channels, m)`` at times ``t`` ``(m,)`` [s]."""
        if Y.shape[1] == 0:
            return
        rows = np.arange(Y.shape[0])
        i_max, i_min = np.argmax(Y, axis=1), np.argmin(Y, axis=1)
        y_max, y_min = Y[rows, i_max], Y[rows, i_min]
        up, down = y_max > self.max, y_min < self.min
        self.max[up], self.t_max[up] = y_max[up], t[i_max[up]]
        self.min[down], self.t_min[down] = y_min[down], t[i_min[down]]
        self.sum += Y.sum(axis=1)
        self.sumsq += np.einsum("ij,ij->i", Y, Y)
        self.count += Y.shape[1]

    def to_dict(self) -> dict:
        """``{name: {"max", "t_max", "min", "t_min", "abs_max", "t_abs_max", "mean", "rms"}}``.

        Values in the channel's unit, times in s.
        """
        out = {}
        for i, n in enumerate(self.names):
            big = abs(self.max[i]) >= abs(self.min[i])
            out[n] = {
                "max": float(self.max[i]), "t_max": float(self.t_max[i]),
                "min": float(self.min[i]), "t_min": float(self.t_min[i]),
                "abs_max": float(max(abs(self.max[i]), abs(self.min[i]))),
                "t_abs_max": float(self.t_max[i] if big else self.t_min[i]),
                "mean": float(self.sum[i] / max(self.count, 1)),
                "rms": float(np.sqrt(self.sumsq[i] / max(self.count, 1))),
            }
        return out
