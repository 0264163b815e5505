"""Oscillation detection from the autocorrelation of the control error (Thornhill 2003).

A loop oscillates regularly when the zero crossings of the error's autocorrelation are
evenly spaced: regularity r = mean period / (3 std period) > 1. No paper equations here.
"""
from dataclasses import dataclass

import numpy as np

__all__ = ["Oscillation", "detect_oscillation", "acf", "REGULARITY_THRESHOLD"]

#: Thornhill's bound: r > 1 is a regular oscillation.
REGULARITY_THRESHOLD = 1.0


@dataclass(frozen=True)
class Oscillation:
    """What the autocorrelation says about a signal.

    Attributes
    ----------
    oscillating : bool
        ``regularity > 1`` with at least three periods in the record.
    regularity : float
        Thornhill's r (0 when fewer than two periods are seen).
    period : float
        Mean period in samples (NaN when none is seen).
    decay : float
        ACF value at the first maximum after lag 0 (1 for a pure sinusoid,
        about 0 for noise), a measure of how persistent the oscillation is.
    """

    oscillating: bool
    regularity: float
    period: float
    decay: float


def acf(x, maxlag=None):
    """Autocorrelation of `x` (mean removed) at lags 0..maxlag, by FFT.

    Parameters
    ----------
    x : array_like, shape (N,)
    maxlag : int, optional
        Largest lag (default N - 1).

    Returns
    -------
    ndarray, shape (maxlag + 1,)
        Normalized to 1 at lag 0 (zeros for a constant signal).

    Examples
    --------
    >>> r = acf(np.sin(np.arange(400) * 2 * np.pi / 40), 40)
    >>> round(float(r[0]), 6), bool(r[20] < -0.9)
    (1.0, True)
    """
    x = np.asarray(x, float) - np.mean(x)
    n = len(x)
    maxlag = n - 1 if maxlag is None else min(int(maxlag), n - 1)
    f = np.fft.rfft(x, 2 * n)
    r = np.fft.irfft(f * np.conj(f))[:maxlag + 1]
    return r / r[0] if r[0] > 0 else np.zeros(maxlag + 1)


def detect_oscillation(x):
    """Thornhill's regularity test on a signal (usually the control error).

    Parameters
    ----------
    x : array_like, shape (N,)

    Returns
    -------
    Oscillation

    Examples
    --------
    >>> t = np.arange(3000)
    >>> detect_oscillation(np.sign(np.sin(2 * np.pi * t / 60))).oscillating
    True
    >>> detect_oscillation(np.random.default_rng(0).normal(size=3000)).oscillating
    False
    """
    x = np.asarray(x, float)
    r = acf(x, len(x) // 2)
    s = np.signbit(r)
    cross = np.flatnonzero(s[1:] != s[:-1]) + 0.5
    # the first crossing is a quarter period from lag 0, the others half a period apart
    if len(cross) < 3:
        return Oscillation(False, 0.0, np.nan, 0.0)
    periods = 2.0 * np.diff(cross)
    periods = periods[:10]
    period = float(np.mean(periods))
    sd = float(np.std(periods, ddof=1)) if len(periods) > 1 else np.inf
    reg = period / (3.0 * sd) if sd > 0 else 100.0
    reg = min(reg, 100.0)
    lo, hi = int(cross[1]), int(cross[2]) + 1 if len(cross) > 2 else len(r)
    decay = float(np.max(r[lo:hi])) if hi > lo else 0.0
    enough = period * 3 <= len(x)
    return Oscillation(bool(reg > REGULARITY_THRESHOLD and enough and decay > 0),
                       float(reg), period, max(decay, 0.0))
