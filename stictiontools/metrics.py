"""Closed-loop performance: J_CL of (29) and the oscillation/offset measures of Section 4.

J_CL = sum_k (y - y_sp)'(y - y_sp) + dchi' S_p dchi + (chi - chi_SE)' R_p (chi - chi_SE),
with S_p, R_p chosen per formulation (:func:`jcl_weights`).
"""
import numpy as np

__all__ = ["jcl", "jcl_weights", "interval_stats"]


def jcl_weights(formulation, tuning):
    """(S_p, R_p) of (29): SE uses (Q_s, Q[:m, :m]); SU and SI use (S, R).

    Parameters
    ----------
    formulation : {"SE", "SU", "SI", "NMPC-SF"}
    tuning : dict
        With keys ``Qs`` and ``Q`` for SE, ``S`` and ``R`` otherwise.
    """
    if formulation == "SE":
        Q = np.asarray(tuning["Q"], float)
        m = np.asarray(tuning["Qs"]).shape[0]
        return np.asarray(tuning["Qs"], float), Q[:m, :m]
    if formulation in ("SU", "SI", "NMPC-SF"):
        return np.asarray(tuning["S"], float), np.asarray(tuning["R"], float)
    raise ValueError(f"formulation must be SE, SU, SI or NMPC-SF (got {formulation!r})")


def jcl(y, y_sp, chi, chi_se, S_p, R_p):
    """The closed-loop objective (29) summed over the run.

    Parameters
    ----------
    y, y_sp : ndarray (T, p)
    chi, chi_se : ndarray (T, m)
        Valve positions of this run and of the nominal SE run.
    S_p, R_p : ndarray (m, m)
    """
    e = np.asarray(y) - y_sp
    dchi = np.diff(np.asarray(chi), axis=0, prepend=np.asarray(chi)[:1])
    dev = np.asarray(chi) - chi_se
    return float(np.sum(e * e) + np.einsum("ki,ij,kj->", dchi, S_p, dchi)
                 + np.einsum("ki,ij,kj->", dev, R_p, dev))


def interval_stats(y, y_sp, dt, window=200.0):
    """Per set-point interval: peak-to-peak of each output over its last `window`
    seconds, and |y - y_sp| at its end. Returns (ptp (I, p), offset (I, p))."""
    y, y_sp = np.asarray(y), np.asarray(y_sp)
    change = np.flatnonzero(np.any(np.diff(y_sp, axis=0) != 0, axis=1)) + 1
    edges = np.r_[0, change, len(y)]
    w = max(1, int(round(window / dt)))
    ptp, off = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        seg = y[max(a, b - w):b]
        ptp.append(np.ptp(seg, axis=0))
        off.append(np.abs(y[b - 1] - y_sp[b - 1]))
    return np.array(ptp), np.array(off)
