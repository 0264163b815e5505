"""Stiction quantification: He's law (4) with M = 1, then a linear model with delay.

Separable output-error identification from OP to PV: a grid over (fS, fD) and over the
pole and delay of a first- or second-order model, gain and bias by least squares, then
a finer grid around the best point. Slow disturbances are removed by one linear
high-pass filter applied to both signals, which commutes with the linear block.
"""
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

__all__ = ["HammersteinFit", "fit_hammerstein", "he_positions"]

NPOLES = 14


@dataclass(frozen=True)
class HammersteinFit:
    """A Hammerstein model identified from a loop record.

    Attributes
    ----------
    fs, fd : float
        Static and dynamic friction of He's law (M = 1), in OP units.
    fs_std, fd_std : float
        Their uncertainty: the spread of the parameters whose cost lies within the
        noise level of the optimum.
    gain, pole, order, delay : float, float, int, int
        The linear block K (1 - a)^order / (1 - a q^-1)^order q^-delay (delay in
        samples of the record).
    fit : float
        1 - |residual| / |filtered PV| (1 is a perfect fit, 0 no better than the mean).
    linear_fit : float
        The same for the best model without stiction (fS = fD = 0).
    improvement : float
        Cost of the best linear model over that of the Hammerstein model, >= 1;
        how much the valve law explains.
    evidence : float
        ``n_eff * log(improvement)``: the improvement in units of its noise level
        (a likelihood-ratio statistic; about chi-square with 2 degrees of freedom
        for a valve without stiction).
    """

    fs: float
    fd: float
    fs_std: float
    fd_std: float
    gain: float
    pole: float
    order: int
    delay: int
    fit: float
    linear_fit: float
    improvement: float
    evidence: float


def he_positions(op, fs, fd):
    """Valve positions under He's law with M = 1 for many (fS, fD) at once.

    Parameters
    ----------
    op : array_like, shape (N,)
        Controller output.
    fs, fd : array_like, shape (G,)
        Friction pairs, 0 <= fd <= fs.

    Returns
    -------
    ndarray, shape (G, N)
        Positions, starting from the first OP sample.

    Examples
    --------
    >>> he_positions([0.0, 3.0, 6.0, 6.0, 4.0], [5.0], [2.0]).tolist()
    [[0.0, 0.0, 4.0, 4.0, 4.0]]
    """
    op = np.asarray(op, float)
    fs = np.asarray(fs, float)
    fd = np.asarray(fd, float)
    out = np.empty((len(fs), len(op)))
    x = np.full(len(fs), op[0])
    for k, u in enumerate(op):
        e = u - x
        slip = np.abs(e) > fs
        x = np.where(slip, u - np.copysign(fd, e), x)
        out[:, k] = x
    return out


def _highpass(x, w):
    """x minus its centred moving average over w samples (w odd), edges cut."""
    h = w // 2
    c = np.cumsum(np.pad(x, [(0, 0)] * (x.ndim - 1) + [(1, 0)]), axis=-1)
    ma = (c[..., w:] - c[..., :-w]) / w
    return x[..., h:h + ma.shape[-1]] - ma


def _poles(n_samples_max):
    """Poles a of the grid: time constants from 0.5 sample to n_samples_max."""
    tau = np.geomspace(0.5, max(n_samples_max, 2.0), NPOLES)
    return np.exp(-1.0 / tau)


def _costs(xf, yf, poles, delays):
    """Least-squares cost of yf ~ K G(q) xf + c for every row of xf, pole and delay.

    Returns costs (G, 2, P, D) and gains of the same shape. The delayed windows of
    the filtered input are never formed: each sum over a window is one product with
    a (N, D) matrix of shifted copies of the output (or of ones).
    """
    G, N = xf.shape
    dmax = int(max(delays))
    n = N - dmax
    ys = yf[dmax:] - yf[dmax:].mean()
    yy = ys @ ys
    # column j holds ys (or ones) placed where the window of delay d_j lies in z
    Y = np.zeros((N, len(delays)))
    ones = np.zeros_like(Y)
    for j, d in enumerate(delays):
        Y[dmax - d:N - d, j] = ys
        ones[dmax - d:N - d, j] = 1.0
    costs = np.empty((G, 2, len(poles), len(delays)))
    gains = np.empty_like(costs)
    for i, a in enumerate(poles):
        z = xf
        for o in range(2):
            z = lfilter([1 - a], [1, -a], z, axis=-1)
            zy = z @ Y                     # ys has zero mean: no centring term
            s1 = z @ ones
            zz = (z * z) @ ones - s1 * s1 / n
            ok = zz > 1e-12 * (1.0 + np.abs(s1))
            k = np.where(ok, zy / np.where(ok, zz, 1.0), 0.0)
            costs[:, o, i, :] = (yy - k * zy) / n
            gains[:, o, i, :] = k
    return costs, gains


def _n_eff(res):
    r = res - res.mean()
    rho = float(r[1:] @ r[:-1] / (r @ r)) if r @ r > 0 else 0.0
    rho = min(max(rho, 0.0), 0.98)
    return len(r) * (1 - rho) / (1 + rho)


def _integrated_noise_filter(op, pv, poles, delays, noise_c=None):
    """L = (1 - q^-1) / (1 - c q^-1), the inverse of an integrated-noise model; c from
    the best linear fit (monic L: the costs compare across c)."""
    if noise_c is None:
        dy, du = np.r_[0.0, np.diff(pv)], np.r_[0.0, np.diff(op)]
        cost = lambda c: _costs(lfilter([1.0], [1.0, -c], du)[None, 50:],
                                lfilter([1.0], [1.0, -c], dy)[50:], poles, delays)[0].min()
        noise_c = min((0.0, 0.5, 0.8, 0.9, 0.95, 0.98), key=cost)
    c = float(noise_c)
    return lambda v: lfilter([1.0, -1.0], [1.0, -c], v - v[..., :1], axis=-1)[..., 50:]


def _identify(op, pv, pre, poles, delays, fs_max, n_fs, n_fd):
    """Three-stage grid search of He's law and the linear block under prefilter pre."""
    yf = pre(pv)

    def search(FS, FD, P, D):
        c, k = _costs(pre(he_positions(op, FS, FD)), yf, P, D)
        g, o, i, j = np.unravel_index(np.argmin(c), c.shape)
        return (c[g, o, i, j], FS[g], FD[g], o, P[i], D[j], k[g, o, i, j]), \
            c.reshape(len(FS), -1).min(axis=1)

    def pairs(fs_values, fractions):
        return np.repeat(fs_values, len(fractions)), np.outer(fs_values, fractions).ravel()

    def near(grid, v, n):
        i = np.searchsorted(grid, v)
        return grid[max(i - n, 0):i + n + 1]

    # 1: coarse friction grid, the whole linear-model grid
    fs_c = np.linspace(0.0, fs_max, n_fs)[1:]
    FS, FD = pairs(fs_c, np.linspace(0.0, 1.0, n_fd))
    best, per = search(FS, FD, poles, delays)
    # the linear model is the reference, not a candidate: with OP = u it also fits
    # the controller's reaction to PV noise (closed loop), which a stuck valve hides
    j_lin = search(np.zeros(1), np.zeros(1), poles, delays)[0][0]
    # 2: fine friction grid (the cost is rugged in fS: slip instants move in steps),
    # linear block near the coarse optimum
    fs_f = np.linspace(0.0, fs_max, 3 * n_fs)[1:]
    F1, F2 = pairs(fs_f, np.linspace(0.0, 1.0, 2 * n_fd - 1))
    best2, per2 = search(F1, F2, near(poles, best[4], 2), near(delays, best[5], 3))
    # 3: local refinement around the fine optimum
    h = fs_f[0]
    F3, F4 = np.meshgrid(best2[1] + np.linspace(-h, h, 7), best2[2] + np.linspace(-h, h, 7),
                         indexing="ij")
    keep = (F4 >= 0) & (F4 <= F3)
    best3, per3 = search(F3[keep], F4[keep], near(poles, best2[4], 1),
                         near(delays, best2[5], 2))
    top = min((best, best2, best3), key=lambda b: b[0])
    _, fs, fd, o, pole, d, gain = top
    # prefiltered residual of the best model: its noise level and correlation
    x = he_positions(op, [fs], [fd])[0]
    dmax = delays[-1]
    z = pre(x[None])[0]
    for _ in range(o + 1):
        z = lfilter([1 - pole], [1, -pole], z)
    zs, ys = z[dmax - d:len(z) - d], yf[dmax:]
    zs, ys = zs - zs.mean(), ys - ys.mean()
    return {"best": top, "j_lin": j_lin, "per": np.r_[per, per2, per3],
            "fs": np.r_[FS, F1, F3[keep]], "fd": np.r_[FD, F2, F4[keep]],
            "residual": ys - gain * zs, "ys": ys}


def fit_hammerstein(op, pv, *, max_delay=None, max_tau=None, window=None,
                    fs_max=None, n_fs=16, n_fd=6, prefilter="difference", noise_c=None):
    """Identify He's law and a linear model from OP to PV.

    Parameters
    ----------
    op, pv : array_like, shape (N,)
        Controller output and process variable (same sample time).
    max_delay : int, optional
        Largest dead time tried, in samples (default min(30, N / 20)).
    max_tau : float, optional
        Largest time constant tried, in samples (default N / 10).
    window : int, optional
        Moving-average window of the high-pass prefilter, in samples (default N / 8).
    fs_max : float, optional
        Largest static friction tried (default the 2-98 % range of OP).
    n_fs, n_fd : int
        Coarse grid sizes; fD is tried at fractions 0..1 of fS.
    prefilter : {"difference", "highpass"}, default "difference"
        Noise model: integrated noise, L = (1 - q^-1) / (1 - c q^-1) applied to PV
        and to the simulated output (prediction error); or white noise after a
        moving-average high-pass of `window` samples.
    noise_c : float, optional
        The c of the integrated-noise model (default: the best of a grid for the
        linear model).

    Returns
    -------
    HammersteinFit

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> op = np.cumsum(rng.normal(size=1500))
    >>> x = he_positions(op, [4.0], [1.0])[0]
    >>> pv = lfilter([0.1], [1, -0.9], np.r_[np.zeros(3), x[:-3]])
    >>> f = fit_hammerstein(op, pv + rng.normal(scale=0.05, size=pv.size))
    >>> bool(abs(f.fs - 4.0) < 0.5), bool(abs(f.fd - 1.0) < 0.5), f.delay
    (True, True, 3)
    """
    op = np.asarray(op, float)
    pv = np.asarray(pv, float)
    N = len(op)
    max_delay = int(min(30, N // 20) if max_delay is None else max_delay)
    delays = np.arange(1, max_delay + 1)  # PV_k is read before OP_k is computed
    poles = _poles(N / 10 if max_tau is None else max_tau)
    span = np.subtract(*np.percentile(op, [98, 2]))
    fs_max = float(span if fs_max is None else fs_max)
    if prefilter == "highpass":
        w = int(window or max(N // 8, 21)) | 1
        pre = lambda v: _highpass(v, w)
    elif prefilter == "difference":
        pre = _integrated_noise_filter(op, pv, poles, delays, noise_c)
    else:
        raise ValueError(f"prefilter must be 'difference' or 'highpass' "
                         f"(got {prefilter!r})")
    result = _identify(op, pv, pre, poles, delays, fs_max, n_fs, n_fd)
    j_best, fs, fd, o, pole, d, gain = result["best"]
    j_lin, allfs, allfd, per_point = (result[k] for k in ("j_lin", "fs", "fd", "per"))
    res, ys = result["residual"], result["ys"]
    n_eff = _n_eff(res)
    g = int(np.argmin(np.abs(allfs - fs) + np.abs(allfd - fd)))
    near_opt = per_point <= j_best * (1.0 + 2.0 / max(n_eff, 1.0))
    spread = lambda v: float(np.sqrt(np.mean((v[near_opt] - v[g]) ** 2)))
    scale = float(ys @ ys / len(ys)) or 1.0
    improvement = float(j_lin / j_best) if j_best > 0 else 1.0
    return HammersteinFit(
        fs=float(fs), fd=float(fd), fs_std=spread(allfs), fd_std=spread(allfd),
        gain=float(gain), pole=float(pole), order=int(o + 1), delay=int(d),
        fit=float(1 - np.sqrt(j_best / scale)),
        linear_fit=float(1 - np.sqrt(j_lin / scale)),
        improvement=improvement, evidence=float(n_eff * np.log(max(improvement, 1.0))))
