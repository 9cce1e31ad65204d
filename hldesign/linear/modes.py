"""Modal analysis of a linearised model: frequency, damping ratio, dominant degree of freedom.

Every eigenvalue ``lambda`` of ``A`` (one of each complex-conjugate pair)
gives a mode with natural frequency ``|lambda| / (2 pi)`` [Hz] and damping
ratio ``-Re(lambda) / |lambda|`` (negative for an unstable mode).

The dominant degree of freedom is the one with the largest *participation
factor* ``p_i = |w_i v_i|`` (``v``, ``w`` right and left eigenvectors,
``w^T v = 1``), summed over the position and velocity states of each
coordinate.  For a mechanical model with a diagonal mass matrix and light
damping this equals the coordinate's share of the modal kinetic (= potential)
energy, ``m_i |phi_i|^2 / sum_j m_j |phi_j|^2``; unlike raw eigenvector
entries it is independent of units (m, rad, A), so it also names the coil
current modes of the EMS models.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import scipy.linalg

__all__ = ["Mode", "modal_analysis", "modal_table", "coordinate_names"]


@dataclass(frozen=True)
class Mode:
    """One mode of a linear system.

    Attributes
    ----------
    index : int
        Position in the table (sorted by natural frequency).
    eigenvalue : complex
        ``lambda`` [1/s] (the one with ``Im >= 0``).
    frequency_hz : float
        Natural frequency ``|lambda| / 2 pi`` [Hz].
    damped_frequency_hz : float
        ``Im(lambda) / 2 pi`` [Hz] (0 for a real mode).
    damping_ratio : float
        ``-Re(lambda) / |lambda|`` [-]; 1 for a stable real pole, -1 for an unstable one.
    dominant : str
        Coordinate (state name without ``_rate``) with the largest participation.
    participation : float
        Its participation share (0..1).
    oscillatory : bool
        True for a complex pair.
    """

    index: int
    eigenvalue: complex
    frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float
    dominant: str
    participation: float
    oscillatory: bool

    def to_dict(self) -> dict:
        """Plain-data dictionary (eigenvalue as ``[re, im]``)."""
        d = asdict(self)
        d["eigenvalue"] = [self.eigenvalue.real, self.eigenvalue.imag]
        return d


def coordinate_names(state_names) -> list[str]:
    """Coordinate of each state: ``"<q>_rate"`` belongs to ``"<q>"``."""
    names = list(state_names)
    out = []
    for n in names:
        if n.endswith("_rate") and n[: -len("_rate")] in names:
            out.append(n[: -len("_rate")])
        else:
            out.append(n)
    return out


def modal_analysis(sys, state_names=None) -> list[Mode]:
    """Modes of a linear system.

    Parameters
    ----------
    sys : control.StateSpace or array_like
        System (from :func:`hldesign.linear.linearize`) or its ``A`` matrix.
    state_names : list of str, optional
        State names (default ``sys.state_labels``).

    Returns
    -------
    list of Mode
        Sorted by natural frequency.
    """
    A = np.asarray(getattr(sys, "A", sys), dtype=float)
    if state_names is None:
        state_names = list(getattr(sys, "state_labels", [f"x{i}" for i in range(A.shape[0])]))
    coords = coordinate_names(state_names)
    groups = list(dict.fromkeys(coords))
    gidx = np.array([groups.index(c) for c in coords])
    lam, W, V = scipy.linalg.eig(A, left=True, right=True)
    scale = np.abs(lam).max() if lam.size else 1.0
    modes = []
    for k in range(lam.size):
        lk = lam[k]
        if lk.imag < -1e-9 * scale:
            continue  # keep one of each conjugate pair
        v = V[:, k]
        w = W[:, k].conj()
        w = w / (w @ v)
        part = np.abs(w * v)
        share = np.bincount(gidx, weights=part, minlength=len(groups))
        share = share / share.sum() if share.sum() > 0 else share
        j = int(np.argmax(share))
        mag = abs(lk)
        modes.append((mag, lk, groups[j], float(share[j])))
    modes.sort(key=lambda m: (m[0], m[1].imag))
    out = []
    for i, (mag, lk, dom, sh) in enumerate(modes):
        osc = abs(lk.imag) > 1e-9 * max(scale, 1.0)
        zeta = -lk.real / mag if mag > 0 else 0.0
        zeta = 0.0 if abs(zeta) < 1e-10 else zeta
        out.append(Mode(i, complex(lk.real, abs(lk.imag) if osc else 0.0), mag / (2 * math.pi),
                        abs(lk.imag) / (2 * math.pi) if osc else 0.0, float(zeta), dom, sh,
                        bool(osc)))
    return out


def modal_table(modes, title: str | None = None) -> str:
    """Fixed-width text table of ``modes`` (frequency [Hz], damping ratio, dominant DOF)."""
    lines = []
    if title:
        lines.append(title)
    modes = list(modes)
    w = max([26] + [len(m.dominant) + 1 for m in modes])
    lines.append(f"{'#':>3}  {'f_n [Hz]':>10}  {'zeta [-]':>9}  {'type':<5}  "
                 f"{'dominant DOF':<{w}}{'share':>6}")
    for m in modes:
        lines.append(f"{m.index:>3}  {m.frequency_hz:>10.4f}  {m.damping_ratio:>9.4f}  "
                     f"{'osc' if m.oscillatory else 'real':<5}  {m.dominant:<{w}}"
                     f"{m.participation:>6.2f}")
    return "\n".join(lines)
