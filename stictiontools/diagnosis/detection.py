"""Two data-driven stiction indices that need no model: Horch's cross-correlation test
(1999) and He's curve fitting (He et al. 2007). No paper equations here.

Both look at the shape of an oscillation: a sticky valve in a self-regulating loop
puts PV a quarter period behind OP (odd cross-correlation) and makes OP a triangle
and PV a square wave; aggressive tuning or an external sine keeps them in phase and
sinusoidal.
"""
import numpy as np

__all__ = ["horch_index", "curve_fit_index", "smooth"]


def smooth(x, w):
    """Centred moving average over `w` samples (same length, edges shortened).

    Parameters
    ----------
    x : array_like, shape (N,)
    w : int
        Window length in samples (1 returns `x`).
    """
    w = max(int(w), 1)
    if w == 1:
        return np.asarray(x, float)
    k = np.ones(w)
    num = np.convolve(x, k, mode="same")
    den = np.convolve(np.ones(len(x)), k, mode="same")
    return num / den


def horch_index(op, pv, period):
    """Horch's cross-correlation test as a number in [0, 1].

    The cross-correlation of OP and PV over lags within a half period of zero: an
    odd function (small value at lag 0 beside large extrema) indicates stiction, an
    even one (extremum at lag 0) does not. Returned is 1 - |r(0)| / max |r|, so 1 is
    odd (stiction-like) and 0 is even.

    Parameters
    ----------
    op, pv : array_like, shape (N,)
    period : float
        Oscillation period in samples (from :func:`detect_oscillation`).

    Examples
    --------
    >>> t = np.arange(2000) * 2 * np.pi / 50
    >>> round(horch_index(np.sin(t), np.cos(t), 50), 2)   # quarter period apart
    1.0
    >>> round(horch_index(np.sin(t), -np.sin(t), 50), 2)  # in antiphase
    0.0
    """
    u = np.asarray(op, float) - np.mean(op)
    y = np.asarray(pv, float) - np.mean(pv)
    n = len(u)
    if not np.isfinite(period) or period < 4:
        period = n / 10
    L = int(min(max(period / 2, 2), n // 4))
    f = np.fft.rfft(u, 2 * n) * np.conj(np.fft.rfft(y, 2 * n))
    r = np.fft.irfft(f)
    lags = np.r_[r[-L:], r[:L + 1]]          # lags -L..L
    norm = np.sqrt((u @ u) * (y @ y))
    if norm == 0:
        return 0.0
    lags = lags / norm
    peak = np.max(np.abs(lags))
    return float(1.0 - abs(lags[L]) / peak) if peak > 0 else 0.0


def _segments(x):
    """Half cycles of x: index pairs between consecutive zero crossings."""
    s = np.signbit(x)
    cross = np.flatnonzero(s[1:] != s[:-1]) + 1
    return list(zip(cross[:-1], cross[1:]))


def _half_cycle_errors(seg):
    """Squared errors of the best half sine and the best triangle through 0 at both
    ends of one half cycle (amplitude by least squares, apex on a grid)."""
    L = len(seg)
    t = (np.arange(L) + 0.5) / L
    sine = np.sin(np.pi * t)
    a = sine @ seg / (sine @ sine)
    e_sin = float(np.sum((seg - a * sine) ** 2))
    e_tri = np.inf
    for p in np.linspace(0.15, 0.85, 15):
        tri = np.where(t < p, t / p, (1 - t) / (1 - p))
        b = tri @ seg / (tri @ tri)
        e_tri = min(e_tri, float(np.sum((seg - b * tri) ** 2)))
    return e_sin, e_tri


def _curve_fit_one(x, period):
    x = smooth(np.asarray(x, float) - np.mean(x), max(period / 12, 1))
    x = x - np.mean(x)
    e_sin = e_tri = 0.0
    for i, j in _segments(x):
        if j - i < max(4, period / 6):
            continue
        es, et = _half_cycle_errors(x[i:j])
        e_sin += es
        e_tri += et
    total = e_sin + e_tri
    return 0.5 if total == 0 else e_sin / total


def curve_fit_index(op, pv, period):
    """He's curve-fitting stiction index in [0, 1] (0.5 when undecided).

    Every half cycle of OP and of PV is fitted by a half sine and by a triangle;
    SI = MSE_sine / (MSE_sine + MSE_triangle), large when the signal is a triangle.
    A sticky valve makes OP a triangle in a self-regulating loop and PV a triangle in
    an integrating one, so the larger of the two indices is returned.

    Parameters
    ----------
    op, pv : array_like, shape (N,)
    period : float
        Oscillation period in samples.

    Examples
    --------
    >>> t = np.arange(3000)
    >>> tri = np.abs((t % 60) - 30.0) - 15.0
    >>> curve_fit_index(tri, tri, 60) > 0.7, curve_fit_index(np.sin(t / 9.55),
    ...     np.sin(t / 9.55), 60) < 0.4
    (True, True)
    """
    if not np.isfinite(period) or period < 8:
        return 0.5
    return max(_curve_fit_one(op, period), _curve_fit_one(pv, period))
