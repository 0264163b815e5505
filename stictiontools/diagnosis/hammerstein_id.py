"""Stiction quantification: He's law (4) with M = 1, then a linear model with delay.

Prediction-error identification from OP to PV: grids over (fS, fD) and over the pole,
order and delay of the linear block (gain and bias by least squares), then a dense
(fS, fD) grid over several starts of the valve with the linear block held. Slow
disturbances enter through an integrated-noise model (or a linear high-pass).
"""
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from .._threads import one_blas_thread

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
        Their uncertainty, one standard deviation: the spread of the parameters whose
        cost lies within ``UNCERTAINTY_LEVEL / n_eff`` of the optimum.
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
    x0 : float
        Valve position before the first sample (``he_positions(op, [fs], [fd], x0)``
        is the fitted valve).
    noise_c : float
        The c of the integrated-noise model the fit was made under (NaN for the
        high-pass prefilter).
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
    x0: float = np.nan
    noise_c: float = np.nan


def _slide(op, x, fs, fd, out):
    """He's law sample by sample from the positions x (one per row of `fs`, `fd`):
    writes out[:, k] for every sample of `op` and returns the last positions."""
    for k, u in enumerate(op):
        e = u - x
        x = np.where(np.abs(e) > fs, u - np.copysign(fd, e), x)
        out[:, k] = x
    return x


#: Samples per block of :func:`he_positions`: a valve that cannot slip within a block
#: keeps its position with no work per sample. Against one block for the whole record
#: (the law sample by sample for every row) the dense stage's valve rows take 0.5-0.7
#: of the time and a fit 0.86-0.87, with the same bits (benchmarks/diagnosis_blocks.py).
VALVE_BLOCK = 32


def he_positions(op, fs, fd, x0=None):
    """Valve positions under He's law with M = 1 for many (fS, fD) at once.

    Parameters
    ----------
    op : array_like, shape (N,)
        Controller output.
    fs, fd : array_like, shape (G,)
        Friction pairs, 0 <= fd <= fs.
    x0 : float or array_like, shape (G,), optional
        Valve position before the first sample (default the first OP sample). A
        sticky valve remembers it: two starts within fS of OP give different slip
        instants, often for the whole record.

    Returns
    -------
    ndarray, shape (G, N)
        Positions at the samples of `op`.

    Examples
    --------
    >>> he_positions([0.0, 3.0, 6.0, 6.0, 4.0], [5.0], [2.0]).tolist()
    [[0.0, 0.0, 4.0, 4.0, 4.0]]
    >>> he_positions([0.0, 3.0, 6.0, 6.0, 4.0], [5.0], [2.0], x0=-2.5).tolist()
    [[-2.5, 1.0, 1.0, 1.0, 1.0]]
    """
    op = np.asarray(op, float)
    fs = np.asarray(fs, float)
    fd = np.asarray(fd, float)
    out = np.empty((len(fs), len(op)))
    x = np.array(np.broadcast_to(op[0] if x0 is None else np.asarray(x0, float),
                                 fs.shape), float)
    for k0 in range(0, len(op), VALVE_BLOCK):
        u = op[k0:k0 + VALVE_BLOCK]
        block = slice(k0, k0 + len(u))
        # the valve slips at a sample iff |u - x| > fS; rounding is monotone, so
        # max(u) - x bounds every u - x of the block exactly and the rows that stay
        # stuck are found without stepping through the block
        moving = np.flatnonzero((u.max() - x > fs) | (x - u.min() > fs))
        out[:, block] = x[:, None]
        if moving.size:
            steps = np.empty((moving.size, len(u)))
            x[moving] = _slide(u, x[moving], fs[moving], fd[moving], steps)
            out[moving, block] = steps
    return out


def _lag(z, pole, order):
    """The linear block's dynamics without gain and delay: `order` unit-gain first-order
    lags (1 - a) / (1 - a q^-1) along the last axis of z."""
    for _ in range(order):
        z = lfilter([1 - pole], [1, -pole], z, axis=-1)
    return z


def _poles(n_samples_max):
    """Poles a of the grid: time constants from 0.5 sample to n_samples_max."""
    tau = np.geomspace(0.5, max(n_samples_max, 2.0), NPOLES)
    return np.exp(-1.0 / tau)


def _windows(yf, delays, N):
    """Column j holds the centred output where the window of delay d_j lies in a
    length-N input (every cross-product over a window is one matrix product); the
    windows' bounds serve the sums of the input and of its square (prefix sums)."""
    dmax = int(max(delays))
    ys = yf[dmax:] - yf[dmax:].mean()
    Y = np.zeros((N, len(delays)))
    for j, d in enumerate(delays):
        Y[dmax - d:N - d, j] = ys
    start = dmax - np.asarray(delays)
    return Y, start, start + (N - dmax), ys @ ys, N - dmax


def _window_sums(v, start, stop):
    """Sums of the rows of v over [start_j, stop_j): the whole row less its head and
    tail, which are at most a few dozen samples."""
    head = np.zeros((len(v), start.max() + 1))
    np.cumsum(v[:, :start.max()], axis=1, out=head[:, 1:])
    n = v.shape[1]
    tail = np.zeros((len(v), n - stop.min() + 1))
    np.cumsum(v[:, stop.min():][:, ::-1], axis=1, out=tail[:, 1:])
    return v.sum(axis=1)[:, None] - head[:, start] - tail[:, n - stop]


def _ls(z, windows):
    """Costs and gains (G, D) of the least-squares fit of gain and bias."""
    Y, start, stop, yy, n = windows
    zy = z @ Y                             # ys has zero mean: no centring term
    s1 = _window_sums(z, start, stop)
    zz = _window_sums(z * z, start, stop) - s1 * s1 / n
    ok = zz > 1e-12 * (1.0 + np.abs(s1))
    k = np.where(ok, zy / np.where(ok, zz, 1.0), 0.0)
    return (yy - k * zy) / n, k


def _costs(xf, yf, poles, delays):
    """Least-squares cost of yf ~ K G(q) xf + c for every row of xf, pole and delay.

    Returns costs (G, 2, P, D) and gains of the same shape. The delayed windows of
    the filtered input are never formed (:func:`_windows`).
    """
    G, N = xf.shape
    win = _windows(yf, delays, N)
    costs = np.full((G, 2, len(poles), len(delays)), _bias_cost(win))
    gains = np.zeros_like(costs)
    live, z0 = _live_rows(xf)
    for i, a in enumerate(poles):
        z = z0
        for o in range(2):
            z = lfilter([1 - a], [1, -a], z, axis=-1)
            costs[live, o, i, :], gains[live, o, i, :] = _ls(z, win)
    return costs, gains


def _live_rows(x):
    """The rows of x that are not constant: their indices, and the rows (x itself when
    every row is). A constant row (a valve that never slips; after a difference
    prefilter, one that stops slipping before its transient is cut) stays constant
    (zero after a difference prefilter) through every filter here and fits the bias
    alone, at the cost of :func:`_bias_cost` with gain 0: what :func:`_ls` gives it,
    bit for bit, so it is neither filtered nor fitted (0-40 % of the coarse grid's
    rows). The other rows' matrix product has fewer rows and may round otherwise in
    the last bit (on 2 of the 484 benchmark loops, the fit moved by that much)."""
    live = np.flatnonzero((x != x[:, :1]).any(axis=1))
    return live, (x if len(live) == len(x) else x[live])


def _bias_cost(windows):
    """The cost :func:`_ls` gives a zero row (gain 0, the bias alone)."""
    _, _, _, yy, n = windows
    return yy / n


class _Prefilter:
    """v -> L(q) (v - v_0) with L = b / a, its first `cut` samples (the transient)
    dropped; ``with_model`` is L times the linear block, in one pass."""

    def __init__(self, b, a, cut=50, c=np.nan):
        self.b, self.a, self.cut = np.asarray(b, float), np.asarray(a, float), cut
        self.c = c                         # the noise model's c, if it is one

    def __call__(self, v):
        return lfilter(self.b, self.a, v - v[..., :1], axis=-1)[..., self.cut:]

    def with_model(self, pole, order):
        return _Prefilter(np.convolve(self.b, [(1 - pole) ** order]),
                          np.convolve(self.a, np.poly(np.full(order, pole))), self.cut)


class _Highpass:
    """v minus its centred moving average over w samples (w odd), edges cut."""

    c = np.nan                             # not an integrated-noise model

    def __init__(self, w):
        self.w = w

    def __call__(self, v):
        w, h = self.w, self.w // 2
        c = np.cumsum(np.pad(v, [(0, 0)] * (v.ndim - 1) + [(1, 0)]), axis=-1)
        ma = (c[..., w:] - c[..., :-w]) / w
        return v[..., h:h + ma.shape[-1]] - ma

    def with_model(self, pole, order):
        return lambda v: _lag(self(v), pole, order)


def _n_eff(res):
    r = res - res.mean()
    rho = float(r[1:] @ r[:-1] / (r @ r)) if r @ r > 0 else 0.0
    rho = min(max(rho, 0.0), 0.98)
    return len(r) * (1 - rho) / (1 + rho)


#: The uncertainty of fS, fD is the spread of the grid points whose cost is within
#: UNCERTAINTY_LEVEL / n_eff of the optimum. A likelihood-ratio level (2) understates
#: the error (the minimum is needle-sharp and the noise model not the true one): on
#: the sticky simulated loops of seed 7 it held 21 % of the errors of fS within one
#: std; 20 holds 72 % of fS and 67 % of fD, about what one std should.
UNCERTAINTY_LEVEL = 20.0

#: The c of the integrated-noise models L = (1 - q^-1) / (1 - c q^-1) tried (L is
#: monic, so the costs compare across c). Steps of 0.1 where white noise and load
#: are alike: under a c 0.1-0.2 off the true one, a valve law with a tiny fS, which
#: lets the linear block fit the controller's reaction to noise, can cost less than
#: the true friction (docs/diagnosis.md).
NOISE_C = (0.0, 0.3, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98)


#: Bytes of one block of valve-position rows (and of each array filtered from it).
#: Blocks of 2000 rows of a 3000-sample loop (48 MB), the size before, took 1.11 times
#: as long per fit, with the same bits (benchmarks/diagnosis_blocks.py); the likely
#: cause: over 32 MiB, glibc's allocator maps every array afresh and its pages fault
#: in again at each call.
CHUNK_BYTES = 2 ** 24

#: Starts of the valve tried by the dense stage, in units of fS from the first OP.
START_OFFSETS = (-1.0, -0.5, 0.0, 0.5, 1.0)


def _identify(op, pv, pres, poles, delays, fs_max, n_fs, n_fd, n_dense, n_top, starts):
    """Grid search of He's law, the valve's start and the linear block: coarse grid
    under every prefilter of pres (noise models), then fine and local grids and a
    dense friction grid under the one whose coarse Hammerstein fit is best."""

    def pick(c, k, FS, FD, T, P, D):
        g, o, i, j = np.unravel_index(np.argmin(c), c.shape)
        return (c[g, o, i, j], FS[g], FD[g], T[g], o, P[i], D[j], k[g, o, i, j]), \
            c.reshape(len(FS), -1).min(axis=1)

    def valves(FS, FD, T):
        """Valve positions of every (fS, fD, start) row, CHUNK_BYTES at a time."""
        rows = max(1, CHUNK_BYTES // (op.itemsize * len(op)))
        for i in range(0, len(FS), rows):
            s = slice(i, i + rows)
            yield he_positions(op, FS[s], FD[s], op[0] + T[s] * FS[s])

    def search(FS, FD, T, P, D):
        """Best of every (fS, fD, start) row and linear block; the cost of each row."""
        T = np.broadcast_to(T, FS.shape)
        cs, ks = zip(*(_costs(pre(x), yf, P, D) for x in valves(FS, FD, T)))
        return pick(np.concatenate(cs), np.concatenate(ks), FS, FD, T, P, D)

    def pairs(fs_values, fractions):
        return np.repeat(fs_values, len(fractions)), np.outer(fs_values, fractions).ravel()

    def near(grid, v, n):
        i = np.searchsorted(grid, v)
        return grid[max(i - n, 0):i + n + 1]

    def around(fs, fd, h, n):
        F, D = np.meshgrid(fs + h * np.arange(-n, n + 1), fd + h * np.arange(-n, n + 1),
                           indexing="ij")
        keep = (D >= 0) & (D <= F) & (F > 0)
        return F[keep], D[keep]

    # 1: coarse friction grid, the whole linear-model grid, every noise model; the
    # linear model (fS = fD = 0, the valve is OP) is the reference, not a candidate:
    # with OP = u it also fits the controller's reaction to PV noise (closed loop),
    # which a stuck valve hides. Each model gets its own best noise model.
    fs_c = np.linspace(0.0, fs_max, n_fs)[1:]
    FS, FD = pairs(fs_c, np.linspace(0.0, 1.0, n_fd))
    X = he_positions(op, FS, FD)
    # every other pole is enough to rank the noise models; the winner's ranking costs
    # are the even poles of its coarse grid (each pole's costs are computed alone)
    ranked = [_costs(p(X), p(pv), poles[::2], delays) for p in pres]
    k = min(range(len(pres)), key=lambda i: ranked[i][0].min())
    pre, yf = pres[k], pres[k](pv)
    j_lin = min(_costs(p(op[None]), p(pv), poles, delays)[0].min() for p in pres)
    coarse = [np.empty((len(FS), 2, len(poles), len(delays))) for _ in range(2)]
    for full, even, odd in zip(coarse, ranked[k], _costs(pre(X), yf, poles[1::2], delays)):
        full[:, :, ::2], full[:, :, 1::2] = even, odd
    best, per = pick(*coarse, FS, FD, np.zeros(len(FS)), poles, delays)
    # 2: fine friction grid (the cost is rugged in fS: slip instants move in steps),
    # linear block near the coarse optimum
    fs_f = np.linspace(0.0, fs_max, 3 * n_fs)[1:]
    F1, F2 = pairs(fs_f, np.linspace(0.0, 1.0, 2 * n_fd - 1))
    best2, per2 = search(F1, F2, 0.0, near(poles, best[5], 2), near(delays, best[6], 3))
    # 3: local refinement around the fine optimum
    F3, F4 = around(best2[1], best2[2], fs_f[0] / 3, 3)
    best3, per3 = search(F3, F4, 0.0, near(poles, best2[5], 1), near(delays, best2[6], 2))
    rows = [best, best2, best3]
    grid = [(FS, FD, per), (F1, F2, per2), (F3, F4, per3)]
    # 4: the true friction's minimum is about as wide as the change of OP in one
    # sample (a slip one sample off leaves two residual spikes), too narrow for the
    # grids above, whose wide basins are those of a dead band (fS = fD), and it
    # exists only for the valve's true start: an even grid over the (fS, fD)
    # triangle and the starts with the linear block held, then a local grid
    # around each of its n_top best points
    if n_dense:
        top = min(rows, key=lambda b: b[0])
        _, _, _, _, o, pole, d, _ = top
        held = pre.with_model(pole, o + 1)
        D1 = near(delays, d, 1)
        win = _windows(yf, D1, len(yf))

        def costs_held(FS, FD, T):
            out = np.full(len(FS), _bias_cost(win))
            done = 0
            for x in valves(FS, FD, T):
                live, z = _live_rows(x)
                if len(live):
                    out[done + live] = _ls(held(z), win)[0].min(axis=1)
                done += len(x)
            return out

        h = fs_max / n_dense
        n_fd_d = np.arange(2, n_dense + 2)
        F5 = np.repeat(h * np.arange(1, n_dense + 1), n_fd_d)
        F6 = np.concatenate([h * np.arange(m) for m in n_fd_d])
        F5, F6, T5 = (np.repeat(F5, len(starts)), np.repeat(F6, len(starts)),
                      np.tile(starts, len(F5)))
        c5 = costs_held(F5, F6, T5)
        cand = [around(F5[i], F6[i], h / 4, 4) + (T5[i],) for i in np.argsort(c5)[:n_top]]
        F7, F8 = (np.concatenate(v) for v in list(zip(*cand))[:2])
        T7 = np.concatenate([np.full(len(f), t) for f, _, t in cand])
        c7 = costs_held(F7, F8, T7)
        # the few best, on the cost the other stages use
        b = np.argsort(c7)[:n_top]
        best7, per7 = search(F7[b], F8[b], T7[b], near(poles, pole, 1), near(delays, d, 2))
        rows.append(best7)
        grid.append((F7[b], F8[b], per7))
    top = min(rows, key=lambda b: b[0])
    _, fs, fd, t0, o, pole, d, gain = top
    x0 = op[0] + t0 * fs
    # prefiltered residual of the best model: its noise level and correlation
    x = he_positions(op, [fs], [fd], x0)[0]
    dmax = delays[-1]
    z = _lag(pre(x), pole, o + 1)
    zs, ys = z[dmax - d:len(z) - d], yf[dmax:]
    zs, ys = zs - zs.mean(), ys - ys.mean()
    allfs, allfd, allper = (np.concatenate(v) for v in zip(*grid))
    return {"best": top, "x0": float(x0), "noise_c": pre.c, "j_lin": j_lin, "per": allper,
            "fs": allfs, "fd": allfd, "residual": ys - gain * zs, "ys": ys}


def op_span(op):
    """The range of OP that bounds fS: its 2-98 % range, or its whole range when OP sits
    at one value most of the time (saturated, or moved rarely)."""
    span = float(np.subtract(*np.percentile(op, [98, 2])))
    return span if span > 0 else float(np.ptp(op))


def fit_hammerstein(op, pv, *, max_delay=None, max_tau=None, window=None,
                    fs_max=None, n_fs=16, n_fd=6, n_dense=40, n_top=20,
                    starts=START_OFFSETS, prefilter="difference", noise_c=None):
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
    n_dense : int, default 40
        The dense stage's grid: fS in steps of fs_max / n_dense, fD from 0 to fS in
        the same steps (0 skips the stage). The true minimum is about one sample's
        change of OP wide; the coarse grids find the wide basin of a dead band.
    n_top : int, default 20
        Best points of the dense grid refined on a local grid of a quarter step.
    starts : sequence of float, default START_OFFSETS
        Valve positions before the first sample tried by the dense stage, as
        OP[0] + s fS: the start decides the slip instants, often for the whole
        record.
    prefilter : {"difference", "highpass"}, default "difference"
        Noise model: integrated noise, L = (1 - q^-1) / (1 - c q^-1) applied to PV
        and to the simulated output (prediction error); or white noise after a
        moving-average high-pass of `window` samples.
    noise_c : float, optional
        The c of the integrated-noise model. Default: every c of ``NOISE_C`` on the
        coarse grid, the search goes on with the one whose Hammerstein fit is best;
        the linear reference takes its own best c.

    Returns
    -------
    HammersteinFit

    Raises
    ------
    ValueError
        `op` and `pv` of different lengths, a constant `op`, an unknown `prefilter`.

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
    if len(op) != len(pv):
        raise ValueError(f"op and pv must have the same length (got {len(op)} and "
                         f"{len(pv)})")
    if not np.ptp(op) > 0:
        raise ValueError("op is constant: a valve input that does not move shows "
                         "nothing of the valve")
    N = len(op)
    max_delay = int(min(30, N // 20) if max_delay is None else max_delay)
    delays = np.arange(1, max_delay + 1)  # PV_k is read before OP_k is computed
    poles = _poles(N / 10 if max_tau is None else max_tau)
    fs_max = op_span(op) if fs_max is None else float(fs_max)
    if prefilter == "highpass":
        pres = [_Highpass(int(window or max(N // 8, 21)) | 1)]
    elif prefilter == "difference":
        pres = [_Prefilter([1.0, -1.0], [1.0, -float(c)], c=float(c))
                for c in (NOISE_C if noise_c is None else [noise_c])]
    else:
        raise ValueError(f"prefilter must be 'difference' or 'highpass' "
                         f"(got {prefilter!r})")
    # one BLAS thread: the costs of a healthy loop are flat and tie to the last bits,
    # and a product's rounding depends on its thread count, so with more threads the
    # fit (and the verdict) would depend on the machine
    with one_blas_thread():
        result = _identify(op, pv, pres, poles, delays, fs_max, n_fs, n_fd, n_dense,
                           n_top, np.asarray(starts, float))
    j_best, fs, fd, _, o, pole, d, gain = result["best"]
    j_lin, allfs, allfd, per_point = (result[k] for k in ("j_lin", "fs", "fd", "per"))
    res, ys = result["residual"], result["ys"]
    n_eff = _n_eff(res)
    g = int(np.argmin(np.abs(allfs - fs) + np.abs(allfd - fd)))
    near_opt = per_point <= j_best * (1.0 + UNCERTAINTY_LEVEL / max(n_eff, 1.0))
    spread = lambda v: float(np.sqrt(np.mean((v[near_opt] - v[g]) ** 2)))
    scale = float(ys @ ys / len(ys)) or 1.0
    improvement = float(j_lin / j_best) if j_best > 0 else 1.0
    return HammersteinFit(
        fs=float(fs), fd=float(fd), fs_std=spread(allfs), fd_std=spread(allfd),
        gain=float(gain), pole=float(pole), order=int(o + 1), delay=int(d),
        fit=float(1 - np.sqrt(j_best / scale)),
        linear_fit=float(1 - np.sqrt(j_lin / scale)),
        improvement=improvement, evidence=float(n_eff * np.log(max(improvement, 1.0))),
        x0=result["x0"], noise_c=result["noise_c"])
