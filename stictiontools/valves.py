"""Valve stiction laws as plain numpy: the valve block of Figure 1, eqs. (4)-(8).

He's semiphysical law (4)/(5) and its standard (M = 1) residual form, Stenman's and
Kano's laws, the exact stiction inverse (6) with its domain (7) and the approximate
inverses (8) (linear and sigmoid fill, Section 4.2). No python-control, no cvxpy.

Every law here is "static with memory": chi_k = phi(chi_{k-1}, u_k), vectorized over m
valves, each with its own parameters (a trailing axis of length m), followed by travel
limits (default 0-100 %) because a slip with M = 1.99 overshoots and can carry the stem
past its end stops (docs/facts.md).
"""
from dataclasses import dataclass

import numpy as np

from ._checks import as_finite

__all__ = ["HeStiction", "HeStandardStiction", "StenmanStiction",
           "KanoStiction", "ValveParams", "STICK", "SLIP_UP", "SLIP_DOWN"]

#: Valve modes of (5), as returned by :meth:`HeStiction.mode`.
STICK, SLIP_UP, SLIP_DOWN = 0, 1, -1


@dataclass(frozen=True)
class ValveParams:
    """He's law parameters one entry per valve, whatever shapes they were given in.

    ``fs``, ``fd``, ``M`` and ``healthy`` have shape (m,); ``limits`` is the travel
    (low, high); ``sticky`` lists the valves with friction. This is what the
    controllers read instead of broadcasting scalars themselves.

    Attributes
    ----------
    fs, fd, M : ndarray, shape (m,)
        He's parameters per valve.
    healthy : ndarray of bool, shape (m,)
        fS = fD = 0.
    limits : tuple
        Travel (low, high), or None.
    """

    fs: np.ndarray
    fd: np.ndarray
    M: np.ndarray
    healthy: np.ndarray
    limits: tuple

    @property
    def m(self):
        return len(self.fs)

    @property
    def sticky(self):
        """Indices of the valves with friction (fS > 0 or fD > 0)."""
        return np.flatnonzero(~self.healthy)

    @property
    def jump(self):
        """Smallest move of a slip, M (fS - fD), per valve (the band of (7))."""
        return self.M * (self.fs - self.fd)


class _ValveLaw:
    """Parameter handling, travel limits and the simulation loop shared by the laws."""

    #: per-valve parameters as floats, for the plain-float path of a small bank
    #: (He's law sets them; None: the array path)
    _rows = None

    def _setup(self, limits, **params):
        arrays = {k: as_finite(k, v) for k, v in params.items()}
        try:
            shape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
        except ValueError:
            raise ValueError(
                "valve parameters " + ", ".join(arrays) + " must be scalars or "
                "arrays of one common length m (got shapes "
                + ", ".join(f"{k}={a.shape}" for k, a in arrays.items()) + ")"
            ) from None
        if len(shape) > 1:
            raise ValueError("valve parameters must be scalars or 1-D arrays")
        for k, a in arrays.items():
            setattr(self, k, np.broadcast_to(a, shape).copy())
        self.m = int(shape[0]) if shape else 1
        self._shape = shape
        lo, hi = (as_finite("limits", limits, shape=(2,)) if limits is not None
                  else (-np.inf, np.inf))
        if not lo < hi:
            raise ValueError(f"limits must be (low, high) with low < high (got {limits!r})")
        self.limits = (float(lo), float(hi))

    def _check_signal(self, name, value):
        arr = np.asarray(value, dtype=float)
        if self._shape and (arr.ndim == 0 or arr.shape[-1] != self.m):
            raise ValueError(
                f"{name} must have a trailing axis of length m = {self.m} "
                f"(got shape {arr.shape})")
        if np.any(np.isnan(arr)):
            raise ValueError(f"{name} contains NaN")
        return arr

    def _check_sequence(self, u):
        u = self._check_signal("u", u)
        if u.ndim != (2 if self._shape else 1):
            raise ValueError(f"u must be a sequence of shape "
                             f"{'(T, m)' if self._shape else '(T,)'} (got shape {u.shape})")
        return u

    def _initial(self, name, value, u):
        """A scalar or per-valve initial value, broadcast to one sample of `u`."""
        arr = np.asarray(value, dtype=float)
        if arr.ndim:
            arr = self._check_signal(name, arr)
        if np.any(np.isnan(arr)):
            raise ValueError(f"{name} contains NaN")
        return np.broadcast_to(arr, u.shape[1:]).copy()

    def _clip(self, x):
        return np.clip(x, *self.limits)

    def simulate(self, u, x0):
        """Valve positions chi_k, k = 0..len(u)-1, given chi_{-1} = `x0`.

        Parameters
        ----------
        u : array_like, shape (T,) or (T, m)
            Controller output (valve input) sequence.
        x0 : float or array_like, shape (m,)
            Valve position before the first sample, chi_{-1}.

        Returns
        -------
        chi : ndarray, same shape as `u`
        """
        u = self._check_sequence(u)
        x = self._initial("x0", x0, u)
        if self._rows is not None and len(u):
            # a small bank: the float path of step, without an array per sample
            chi, out = x.ravel().tolist(), []
            for uk in u.reshape(len(u), -1).tolist():
                chi = self.step_list(chi, uk)
                out.append(chi)
            return np.array(out).reshape(u.shape)
        out = np.empty_like(u)
        for k in range(u.shape[0]):
            x = out[k] = self.step(x, u[k])
        return out


class HeStiction(_ValveLaw):
    """He's semiphysical stiction law (4)/(5), vectorized over m valves.

    chi_k = chi_{k-1} + M (e_k - sign(e_k) fD)  if |e_k| > fS, else chi_{k-1},
    with e_k = u_k - chi_{k-1}, followed by the travel limits. M = 1 is He's
    standard two-parameter law; fS = fD = 0 is a healthy valve, for which chi = u
    exactly (the paper: the semiphysical law is inconsistent there, so it is imposed).

    Parameters
    ----------
    fs, fd : float or array_like, shape (m,)
        Static and dynamic friction (% of travel), 0 <= fd <= fs.
    M : float or array_like, shape (m,), default 1.99
        Slip overshoot factor, 0 < M < 2 (a slip with M >= 2 would not settle).
    limits : (float, float) or None, default (0, 100)
        Travel limits applied after the law; None for none.

    Examples
    --------
    >>> valve = HeStiction(fs=5.0, fd=2.0, M=1.0)
    >>> valve.simulate([3.0, 6.0, 6.0, 4.0], x0=0.0).tolist()
    [0.0, 4.0, 4.0, 4.0]
    """

    def __init__(self, fs, fd, M=1.99, limits=(0.0, 100.0)):
        self._setup(limits, fs=fs, fd=fd, M=M)
        if np.any(self.fs < 0) or np.any(self.fd < 0):
            raise ValueError(f"friction fs and fd must be >= 0 (got fs={fs!r}, fd={fd!r})")
        if np.any(self.fd > self.fs):
            raise ValueError(f"need fd <= fs: dynamic friction fd={fd!r} exceeds "
                             f"static friction fs={fs!r}")
        if np.any(self.M <= 0) or np.any(self.M >= 2):
            raise ValueError(f"M must lie in (0, 2) (got {M!r})")
        self.healthy = (self.fs == 0) & (self.fd == 0)
        lo, hi = self.limits
        self._rows = [(float(a), float(b), float(c), bool(h), lo, hi) for a, b, c, h in
                      zip(*(np.atleast_1d(p).tolist() for p in
                            (self.fs, self.fd, self.M, self.healthy)))] if self.m <= 8 else None

    @classmethod
    def from_diagnosis(cls, result, limits=(0.0, 100.0)):
        """He's law with the friction estimated from a loop record.

        Parameters
        ----------
        result : Diagnosis or HammersteinFit
            From :func:`stictiontools.diagnosis.diagnose` (or its ``model``). The
            identification uses He's standard law, so M = 1; a loop diagnosed without
            stiction gives a healthy valve.
        limits : (float, float) or None, default (0, 100)
            Travel limits.

        Raises
        ------
        ValueError
            An undetermined diagnosis (no friction to use).

        Examples
        --------
        >>> from stictiontools.diagnosis import simulate_loop, diagnose
        >>> d = diagnose(simulate_loop(40.0, 4.0, fs=0.0, fd=0.0, seed=3))
        >>> HeStiction.from_diagnosis(d).healthy.item()
        True
        """
        fs, fd = getattr(result, "fs", None), getattr(result, "fd", None)
        if fs is None or fd is None:
            raise ValueError(f"result: the diagnosis of {getattr(result, 'loop', '?')!r} "
                             f"is undetermined; there is no friction estimate to use "
                             f"(pass its .model to use the fitted friction anyway)")
        return cls(float(fs), min(float(fd), float(fs)), M=1.0, limits=limits)

    def __repr__(self):
        return (f"HeStiction(fs={self.fs.tolist()}, fd={self.fd.tolist()}, "
                f"M={self.M.tolist()}, limits={self.limits})")

    def params(self, m=None):
        """The parameters as a :class:`ValveParams`, one entry per valve.

        Parameters
        ----------
        m : int, optional
            Number of valves to broadcast a scalar law to (default ``self.m``).

        Examples
        --------
        >>> HeStiction(6.0, 2.0).params(2).fs.tolist()
        [6.0, 6.0]
        """
        m = self.m if m is None else int(m)
        if self._shape and self.m != m:
            raise ValueError(f"the valve law has {self.m} valves, {m} are needed")
        b = lambda v: np.broadcast_to(v, (m,)).copy()
        return ValveParams(b(self.fs).astype(float), b(self.fd).astype(float),
                           b(self.M).astype(float), b(self.healthy).astype(bool),
                           self.limits)

    def mode(self, x_prev, u):
        """Mode of (5) for each valve: SLIP_UP (+1), SLIP_DOWN (-1) or STICK (0)."""
        e = np.asarray(u, dtype=float) - x_prev
        mode = np.where(e > self.fs, SLIP_UP, np.where(e < -self.fs, SLIP_DOWN, STICK))
        return np.where(self.healthy, np.sign(e).astype(int), mode)

    def _unclipped(self, x_prev, u):
        e = u - x_prev
        slip = x_prev + self.M * (e - np.sign(e) * self.fd)
        chi = np.where(np.abs(e) > self.fs, slip, x_prev)
        return np.where(self.healthy, u, chi)

    def step(self, x_prev, u):
        """One sample of the law: chi_k from chi_{k-1} = `x_prev` and u_k = `u`."""
        x_prev = np.asarray(x_prev, dtype=float)
        u = np.asarray(u, dtype=float)
        if self._rows is not None and u.ndim <= 1 and x_prev.ndim <= 1 \
                and u.size == x_prev.size == self.m:
            # one sample of a small bank: plain floats beat a dozen numpy calls
            return np.array(self.step_list(x_prev.ravel().tolist(), u.ravel().tolist())
                            ).reshape(u.shape)
        return self._clip(self._unclipped(x_prev, u))

    def step_list(self, x_prev, u):
        """:meth:`step` for one sample given as lists of m floats; returns a list."""
        if self._rows is None:
            return self.step(np.array(x_prev), np.array(u)).tolist()
        return [_he_float(x, v, *row) for x, v, row in zip(x_prev, u, self._rows)]

    def partials(self, x_prev, u):
        """Diagonal Jacobian (dchi/dchi_prev, dchi/du) of the active mode.

        Slip: (1 - M, M); stick: (1, 0); healthy: (0, 1); at a travel limit: (0, 0).
        These are what the EKF and the mode-aware linearization use: a finite
        difference across the stick band edge is meaningless (1e6 at the edge).
        """
        x_prev = np.asarray(x_prev, dtype=float)
        u = np.asarray(u, dtype=float)
        slip = np.abs(u - x_prev) > self.fs
        dx = np.where(self.healthy, 0.0, np.where(slip, 1.0 - self.M, 1.0))
        du = np.where(self.healthy, 1.0, np.where(slip, self.M, 0.0))
        raw = self._unclipped(x_prev, u)
        inside = (raw >= self.limits[0]) & (raw <= self.limits[1])
        return np.where(inside, dx, 0.0), np.where(inside, du, 0.0)

    def step_with_fd(self, x_prev, u, dfd):
        """One sample of the law with fD shifted by `dfd` (per valve; fD + dfd is kept
        in [0, fS]); returns (chi, dchi/d(dfd)), the derivative of the active branch:
        -M sign(e) while slipping inside the travel with fD + dfd inside (0, fS),
        0 otherwise. What an estimator that learns fD propagates
        (:class:`~stictiontools.mpc.models.FrictionModel`).
        """
        x_prev = np.asarray(x_prev, dtype=float)
        u = np.asarray(u, dtype=float)
        e = u - x_prev
        shifted = self.fd + dfd
        fd = np.clip(shifted, 0.0, self.fs)
        slip = (np.abs(e) > self.fs) & ~self.healthy
        raw = np.where(slip, x_prev + self.M * (e - np.sign(e) * fd),
                       np.where(self.healthy, u, x_prev))
        inside = (raw >= self.limits[0]) & (raw <= self.limits[1])
        free = (shifted > 0) & (shifted < self.fs)
        grad = np.where(slip & inside & free, -self.M * np.sign(e), 0.0)
        return self._clip(raw), grad

    # ---- stiction inverses, Section 3.1 ------------------------------------
    def _slip_inverse(self, ut, ut_prev):
        """The slip branch of (6) and where it is valid: |d| > M (fS - fD) and the law,
        evaluated in floating point on that input, does slip (at the very edge of (7)
        the two can disagree by one rounding; the law decides)."""
        ut, ut_prev = np.asarray(ut, float), np.asarray(ut_prev, float)
        d = ut - ut_prev
        w = self.M * (self.fs - self.fd)
        U = (ut - ut_prev * (1.0 - self.M)) / self.M
        u = np.where(d > 0, U + self.fd, U - self.fd)
        return u, d, w, U, (np.abs(d) > w) & (np.abs(u - ut_prev) > self.fs)

    def in_domain(self, ut, ut_prev):
        """Membership of u~_k in the domain (7) of the exact inverse, per valve.

        Decided with the law's own comparison, so that an input said to be inside
        is one the law turns into u~_k (not one that leaves the valve stuck).
        """
        _, d, _, _, slips = self._slip_inverse(ut, ut_prev)
        return self.healthy | slips | (d == 0)

    def inverse(self, ut, ut_prev, method="linear", steepness=2.0):
        """Valve input u_k that makes chi_k = u~_k, assuming chi_{k-1} = u~_{k-1}.

        Parameters
        ----------
        ut, ut_prev : array_like
            Desired valve positions u~_k and u~_{k-1}.
        method : {"exact", "linear", "sigmoid"}
            "exact" is (6): NaN outside the domain (7), u~_{k-1} (centre of the
            stick band) when u~_k = u~_{k-1}. "linear" is the approximate inverse
            (8), continuous with linear junctions (for fS = fD it reduces to
            U~_k at zero change, as the paper states). "sigmoid" fills the gap
            |u~_k - u~_{k-1}| <= M(fS - fD) with U~_k + fD tanh(c d/w)/tanh(c),
            c = `steepness`, which meets the slip branches at both ends.
        steepness : float, default 2.0
            Steepness c of the sigmoid fill.

        Returns
        -------
        u : ndarray
        """
        ut = self._check_signal("ut", ut)
        ut_prev = self._check_signal("ut_prev", ut_prev)
        slip, d, w, U, outside = self._slip_inverse(ut, ut_prev)
        with np.errstate(divide="ignore", invalid="ignore"):
            if method == "exact":
                gap = np.where(d == 0, ut_prev, np.nan)
            elif method == "linear":
                gap = np.where(w > 0, U + self.fd * d / w, U)
            elif method == "sigmoid":
                c = float(steepness)
                if not c > 0:
                    raise ValueError(f"steepness must be > 0 (got {steepness!r})")
                gap = np.where(w > 0, U + self.fd * np.tanh(c * d / w) / np.tanh(c), U)
            else:
                raise ValueError(f"method must be 'exact', 'linear' or 'sigmoid' "
                                 f"(got {method!r})")
        u = np.where(outside, slip, gap)
        return np.where(self.healthy, ut, u)


def _he_float(x, u, fs, fd, M, healthy, lo, hi):
    """He's law (4) for one valve in plain floats (the fast path of HeStiction.step)."""
    if healthy:
        c = u
    else:
        e = u - x
        c = x + M * (e - fd) if e > fs else x + M * (e + fd) if e < -fs else x
    return lo if c < lo else hi if c > hi else c


class HeStandardStiction(_ValveLaw):
    """He's standard two-parameter law in its residual form (He et al. 2007).

    The state is (x, u_prev, u_r): u_r accumulates the input change,
    u_r += u_k - u_{k-1}; when |u_r| > fS the valve slips to x = u - sign(u_r) fD and
    the residual is reset to sign(u_r) fD, otherwise x holds. Written independently of
    :class:`HeStiction` so that their identity at M = 1 is a real test.

    Parameters
    ----------
    fs, fd : float or array_like, shape (m,)
        Static and dynamic friction, 0 <= fd <= fs.
    limits : (float, float) or None, default None
        Travel limits applied after the law.
    """

    def __init__(self, fs, fd, limits=None):
        self._setup(limits, fs=fs, fd=fd)
        if np.any(self.fs < 0) or np.any(self.fd < 0) or np.any(self.fd > self.fs):
            raise ValueError(f"need 0 <= fd <= fs (got fs={fs!r}, fd={fd!r})")

    def simulate(self, u, x0, u_prev=None, ur0=None):
        """Positions for the input sequence `u`; `u_prev`, `ur0` default to the
        consistent initial residual u_r = u_prev - x0 with u_prev = x0."""
        u = self._check_sequence(u)
        x = self._initial("x0", x0, u)
        up = x.copy() if u_prev is None else self._initial("u_prev", u_prev, u)
        ur = up - x if ur0 is None else np.broadcast_to(ur0, x.shape).copy()
        out = np.empty_like(u)
        for k in range(u.shape[0]):
            ur = ur + (u[k] - up)
            up = u[k]
            slip = np.abs(ur) > self.fs
            x = self._clip(np.where(slip, u[k] - np.sign(ur) * self.fd, x))
            ur = np.where(slip, np.sign(ur) * self.fd, ur)
            out[k] = x
        return out


class StenmanStiction(_ValveLaw):
    """Stenman's one-parameter law: chi_k = u_k if |u_k - chi_{k-1}| > d, else chi_{k-1}.

    Parameters
    ----------
    d : float or array_like, shape (m,)
        Stick band, d >= 0.
    limits : (float, float) or None, default None
    """

    def __init__(self, d, limits=None):
        self._setup(limits, d=d)
        if np.any(self.d < 0):
            raise ValueError(f"d must be >= 0 (got {d!r})")

    def step(self, x_prev, u):
        u = np.asarray(u, dtype=float)
        return self._clip(np.where(np.abs(u - x_prev) > self.d, u, x_prev))


class KanoStiction(_ValveLaw):
    """Kano's two-parameter data-driven law (slip-jump S, J), an independent model.

    While the stem moves it follows the input at a lag of (S - J)/2 in the direction
    of motion. When the input stops or reverses, the stem sticks at its position and
    the input u_s where that happened is stored; it slips again once the input has
    travelled more than S beyond u_s in the new direction after a reversal, or more
    than J when it resumes in the old direction. A slip lands at u - d (S - J)/2, a jump of J after a
    reversal. Agrees with He's law only when fS = fD (S = fS + fD, J = fS - fD).

    Parameters
    ----------
    S, J : float or array_like, shape (m,)
        Dead band plus stick band, and slip jump, 0 <= J <= S.
    limits : (float, float) or None, default None
    """

    def __init__(self, S, J, limits=None):
        self._setup(limits, S=S, J=J)
        if np.any(self.J < 0) or np.any(self.J > self.S):
            raise ValueError(f"need 0 <= J <= S (got S={S!r}, J={J!r})")

    def simulate(self, u, x0, u_prev=None):
        """Positions for `u`, starting stuck at `x0` with input `u_prev` (default x0)."""
        u = self._check_sequence(u)
        x = self._initial("x0", x0, u)
        up = x.copy() if u_prev is None else self._initial("u_prev", u_prev, u)
        us = up.copy()                       # input at which the stem stopped
        stuck = np.ones(x.shape, bool)
        last_dir = np.zeros(x.shape)         # direction of the last motion
        lag = 0.5 * (self.S - self.J)
        out = np.empty_like(u)
        for k in range(u.shape[0]):
            d = np.sign(u[k] - up)
            stops = ~stuck & (d != last_dir)
            us = np.where(stops, up, us)
            stuck = stuck | stops
            band = np.where(d == last_dir, self.J, self.S)
            slips = stuck & (d * (u[k] - us) > band)
            moving = (~stuck) | slips
            x = self._clip(np.where(moving, u[k] - d * lag, x))
            last_dir = np.where(moving, d, last_dir)
            stuck = ~moving
            up = u[k]
            out[k] = x
        return out
