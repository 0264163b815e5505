"""Closed-loop performance: J_CL of (29), the oscillation/offset measures of Section 4,
and plain measures that do not depend on a reference run.

J_CL = sum_k (y - y_sp)'(y - y_sp) + dchi' S_p dchi + (chi - chi_SE)' R_p (chi - chi_SE),
with S_p, R_p chosen per formulation (:func:`jcl_weights`). Signals are rows
(signal, time), as python-control's responses hold them.
"""
import numpy as np

__all__ = ["jcl", "jcl_weights", "interval_stats", "plain_measures"]


def jcl_weights(formulation, tuning):
    """(S_p, R_p) of (29): SE uses (Q_s, Q[:m, :m]); SU and SI use (S, R).

    Parameters
    ----------
    formulation : {"SE", "SU", "SI", "NMPC-SF"}
        Any name starting with "SE" (e.g. "SE-paper") takes the SE weights.
    tuning : dict
        With keys ``Qs`` and ``Q`` for SE, ``S`` and ``R`` otherwise.
    """
    if formulation.startswith("SE"):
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
    y, y_sp : ndarray (p, T)
    chi, chi_se : ndarray (m, T)
        Valve positions of this run and of the nominal SE run.
    S_p, R_p : ndarray (m, m)

    Examples
    --------
    >>> y, sp = np.array([[1.0, 2.0]]), np.array([[1.0, 1.0]])
    >>> chi, chi_se = np.array([[10.0, 12.0]]), np.array([[10.0, 10.0]])
    >>> jcl(y, sp, chi, chi_se, np.eye(1), np.eye(1))     # 1 + 2^2 + 2^2
    9.0
    """
    y, chi = np.asarray(y, float), np.asarray(chi, float)
    e = y - y_sp
    dchi = np.diff(chi, axis=1, prepend=chi[:, :1])
    dev = chi - chi_se
    return float(np.sum(e * e) + np.einsum("ik,ij,jk->", dchi, S_p, dchi)
                 + np.einsum("ik,ij,jk->", dev, R_p, dev))


def interval_stats(y, y_sp, dt, window=200.0):
    """Per set-point interval: peak-to-peak of each output over its last `window`
    seconds, and |y - y_sp| at its end.

    Parameters
    ----------
    y, y_sp : ndarray (p, T)
    dt : float
        Sample time.
    window : float, default 200
        Seconds at the end of each interval.

    Returns
    -------
    ptp, offset : ndarray (I, p)
    """
    y, y_sp = np.asarray(y), np.asarray(y_sp)
    change = np.flatnonzero(np.any(np.diff(y_sp, axis=1) != 0, axis=0)) + 1
    edges = np.r_[0, change, y.shape[1]]
    w = max(1, int(round(window / dt)))
    ptp, off = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        seg = y[:, max(a, b - w):b]
        ptp.append(np.ptp(seg, axis=1))
        off.append(np.abs(y[:, b - 1] - y_sp[:, b - 1]))
    return np.array(ptp), np.array(off)


def plain_measures(y, y_sp, chi, tol=1e-9):
    """Measures of a run that need no reference run.

    Parameters
    ----------
    y, y_sp : ndarray (p, T)
        Outputs (use the true outputs, not noisy measurements, for tracking) and set
        points.
    chi : ndarray (m, T)
        Valve positions.
    tol : float
        Smallest valve move that counts.

    Returns
    -------
    dict
        ``sse``: sum of squared output errors; ``travel`` (m,): total valve travel
        sum |dchi| (wear); ``reversals`` (m,): changes of the direction of motion;
        ``moves`` (m,): samples in which each valve moved.

    Examples
    --------
    >>> chi = np.array([[0.0, 1.0, 1.0, 0.5, 2.0]])
    >>> r = plain_measures(np.zeros((1, 5)), np.zeros((1, 5)), chi)
    >>> r["travel"].tolist(), r["reversals"].tolist(), r["moves"].tolist()
    ([3.0], [2], [3])
    """
    y, chi = np.asarray(y, float), np.asarray(chi, float)
    e = y - y_sp
    dchi = np.diff(chi, axis=1)
    moving = np.abs(dchi) > tol
    reversals = []
    for d, mv in zip(dchi, moving):
        s = np.sign(d[mv])
        reversals.append(int(np.sum(s[1:] != s[:-1])))
    return dict(sse=float(np.sum(e * e)), travel=np.abs(dchi).sum(axis=1),
                reversals=np.array(reversals), moves=moving.sum(axis=1))
