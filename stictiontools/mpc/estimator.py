"""Extended Kalman filter (12)-(13) on the disturbance-augmented state [x; d].

Jacobians are the models' exact ones (RK4 sensitivities, valve modes); the covariance
update is Joseph's form, symmetrized, so P stays symmetric positive definite. A
measurement is checked before it is used: non-finite entries are left out, and a gross
outlier (normalized innovation squared above `gate`) is rejected, at most
`max_rejections` samples in a row, so that a real jump is accepted.
"""
from dataclasses import dataclass, replace

import numpy as np

from .._checks import as_finite, as_matrix

__all__ = ["EKF", "ValveEKF", "EstimatorState", "Correction"]


@dataclass
class EstimatorState:
    """What the estimator carries from sample to sample: x, d, P and how many
    measurements in a row it rejected.

    Attributes
    ----------
    x, d : ndarray
        State and disturbance estimates.
    P : ndarray
        Covariance of [x; d].
    rejected : int
        Measurements rejected in a row.
    """

    x: np.ndarray
    d: np.ndarray
    P: np.ndarray
    rejected: int = 0
    trend: np.ndarray = None      #: running mean of the whitened innovations

    def copy(self):
        return replace(self, x=self.x.copy(), d=self.d.copy(), P=self.P.copy(),
                       trend=None if self.trend is None else self.trend.copy())


@dataclass(frozen=True)
class Correction:
    """How one measurement was used.

    ``used``: indices of the outputs that corrected the estimate (empty when the
    sample was rejected); ``nis``: normalized innovation squared on them;
    ``reason``: why outputs were left out ("" when all were used).

    Attributes
    ----------
    used : ndarray of int
    nis : float
    reason : str
    """

    used: tuple
    nis: float
    reason: str = ""
    loglik: float = 0.0     #: log-likelihood of the measurement (0 when rejected)

    @property
    def rejected(self):
        return len(self.used) == 0


class EKF:
    """EKF for a prediction model with input disturbance d+ = d.

    Parameters
    ----------
    model : UnawareModel, LinearModel or EmbeddingModel
    x0 : array_like, shape (n,)
        Initial estimate x_{0|-1}.
    d0 : array_like, shape (nd,), optional
        Initial disturbance estimate d_{0|-1} (default 0).
    Q : array_like, optional
        Process-noise covariance of [x; d]; default blkdiag(1e-5 I_n, 1 I_nd), the
        paper's authors' own default (the paper prints none, see ``docs/``).
    R : array_like, optional
        Measurement-noise covariance R_kf; the paper sets R_kf = R_wn. Default 1e-4 I.
    P0 : array_like, optional
        Initial covariance; default Q.
    gate : float, default 1e4
        Normalized innovation squared e' S^-1 e above which a measurement is a gross
        fault (a spike, a failed transmitter) and is rejected: only the prediction is
        kept. 1e4 is a 100-sigma event, far above the innovations of a model that
        ignores stiction; lower it (e.g. to the chi-square 0.9999 quantile, 18.4 for
        two outputs) for a model that is known to be good. ``np.inf`` disables it.
    max_rejections : int, default 2
        Consecutive gated samples after which the next one is accepted anyway: a
        persistent change is real, not a spike.

    Examples
    --------
    >>> from stictiontools import QuadrupleTank
    >>> from stictiontools.mpc import UnawareModel
    >>> proc = QuadrupleTank().discretize(5.0)
    >>> xi = QuadrupleTank().steady_state([39.58, 38.15])
    >>> ekf = EKF(UnawareModel(proc), xi)
    >>> x, d = ekf.correct(xi[:2] + [50.0, 0.0])    # a +50 cm spike: rejected
    >>> ekf.last.rejected, bool(np.allclose(x, xi))
    (True, True)
    """

    def __init__(self, model, x0, d0=None, Q=None, R=None, P0=None, gate=1e4,
                 max_rejections=2):
        self.model = model
        n, nd, p = model.n, model.nd, model.p
        N = n + nd
        self.Q = (np.diag(np.r_[np.full(n, 1e-5), np.ones(nd)]) if Q is None
                  else as_matrix("Q", Q, (N, N)))
        self.R = 1e-4 * np.eye(p) if R is None else as_matrix("R", R, (p, p))
        if np.any(np.linalg.eigvalsh(self.R) <= 0):
            raise ValueError("R must be positive definite (R_kf = R_wn needs a floor "
                             "when the noise is zero)")
        if np.any(np.linalg.eigvalsh(0.5 * (self.Q + self.Q.T)) < -1e-12):
            raise ValueError("Q must be positive semidefinite")
        self.P0 = self.Q.copy() if P0 is None else as_matrix("P0", P0, (N, N))
        if not (gate > 0):
            raise ValueError(f"gate must be > 0 (got {gate!r})")
        self.gate = float(gate)
        if isinstance(max_rejections, bool) or int(max_rejections) != max_rejections \
                or max_rejections < 0:
            raise ValueError(f"max_rejections must be an integer >= 0 (got {max_rejections!r})")
        self.max_rejections = int(max_rejections)
        self.last = Correction(tuple(range(p)), 0.0)
        self.reset(x0, d0)

    # the state lives in one object, so a controller can copy it whole
    x = property(lambda self: self.state.x, lambda self, v: setattr(self.state, "x", v))
    d = property(lambda self: self.state.d, lambda self, v: setattr(self.state, "d", v))
    P = property(lambda self: self.state.P, lambda self, v: setattr(self.state, "P", v))

    def reset(self, x0, d0=None):
        """Restart from x_{0|-1} = `x0`, d_{0|-1} = `d0` (default 0), P = P0."""
        m = self.model
        x = as_finite("x0", x0, shape=(m.n,)).copy()
        d = np.zeros(m.nd) if d0 is None else as_finite("d0", d0, shape=(m.nd,)).copy()
        self.state = EstimatorState(x, d, self.P0.copy())

    def correct(self, y):
        """Measurement update (12) with the finite, plausible entries of `y`.

        Returns
        -------
        x, d : ndarray
            x_{k|k}, d_{k|k} (the prediction itself when the sample is rejected);
            :attr:`last` says which outputs were used.
        """
        m, st = self.model, self.state
        y = np.asarray(y, float)
        used = np.flatnonzero(np.isfinite(y))
        reason = "" if len(used) == len(y) else (
            "y" + str([int(i) for i in np.flatnonzero(~np.isfinite(y))]) + " not finite")
        Ca = np.hstack([m.C, np.zeros((m.p, m.nd))])[used]
        e = y[used] - (m.C @ st.x)[used]
        S = Ca @ st.P @ Ca.T + self.R[np.ix_(used, used)]
        nis = float(e @ np.linalg.solve(S, e)) if len(used) else 0.0
        loglik = -0.5 * (nis + np.linalg.slogdet(S)[1] + len(used) * np.log(2 * np.pi)) \
            if len(used) else 0.0
        if len(used) and nis > self.gate and st.rejected < self.max_rejections:
            reason = "; ".join(r for r in (reason, f"innovation {nis:.3g} above the gate "
                                                   f"{self.gate:.3g}") if r)
            used = used[:0]
        if not len(used):
            st.rejected += 1
            self.last = Correction((), nis, reason)
            return st.x, st.d
        K = np.linalg.solve(S, Ca @ st.P).T
        s = np.concatenate([st.x, st.d]) + K @ e
        IKC = np.eye(len(s)) - K @ Ca
        P = IKC @ st.P @ IKC.T + K @ self.R[np.ix_(used, used)] @ K.T
        st.P = 0.5 * (P + P.T)
        st.x, st.d = s[:m.n], s[m.n:]
        st.rejected = 0
        self.last = Correction(tuple(int(i) for i in used), nis, reason, loglik)
        return st.x, st.d

    def process_noise(self, x, u):
        """Q of the time update at (x, u); a subclass may make it depend on them."""
        return self.Q

    def predict(self, u):
        """Time update (13) with the applied input u_k: x_{k+1|k}, d_{k+1|k}."""
        m, st = self.model, self.state
        Fx, _, Fd = m.jacobians(st.x, u, st.d)
        nd = m.nd
        Aa = np.block([[Fx, Fd], [np.zeros((nd, m.n)), np.eye(nd)]])
        Q = self.process_noise(st.x, u)
        st.x = m.f(st.x, u, st.d)
        P = Aa @ st.P @ Aa.T + Q
        st.P = 0.5 * (P + P.T)
        return st.x, st.d


class ValveEKF(EKF):
    """EKF for the stiction-embedding model that knows when a valve can move.

    On a :class:`~.models.FrictionModel` the state is [chi_prev, xi] and the
    disturbance [d_u, dfD]. The valve positions are the valve law run on the applied
    inputs, modes carried along; they get no process noise of their own (a stuck valve
    does not move, so an innovation then is a disturbance, not a valve), and where a
    slip lands follows from fD, which the landings teach the filter (dfD, with a small
    drift). The input disturbance d_u is slow. An innovation larger than fD's
    uncertainty can explain (normalized innovation squared above `learn_gate`) is not
    friction: it updates the process states and d_u only.

    Parameters
    ----------
    model : FrictionModel
    x0 : array_like
    fd_sd : array_like (m_sticky,)
        Prior standard deviation of each sticky valve's fD (% of travel).
    Q : array_like, optional
        Process noise of [z; d_u; dfD]; its valve-position block is replaced by
        zeros. Default blkdiag(0, 1e-5 I_n, q_u, 1e-6 I), q_u 1e-3 for a healthy
        valve's input disturbance and 1e-5 for a sticky one's: a sticky valve's
        disturbance is taught mostly by its slips, where a model error looks
        largest, and a fast one turns every slip's transient into the next slip
        (measured: a plant 0.8x the model at [12.5, 13.5], 80 slips after sample 100
        with 1e-3, none with 1e-5).
    learn_gate : float, default 30
    boost : float, default 100
        Factor on the disturbance noise while the innovations are biased: their
        running mean (forgetting factor 0.9, whitened) beyond the chi-square 0.99
        quantile means the model drifts from the plant (a model error, a step
        disturbance), not noise, and d should follow faster.
    d0, R, P0, gate, max_rejections : see :class:`EKF` (P0 default: Q plus 1e-5 on
        the valve positions, 1 on d_u and fd_sd**2 on dfD).
    """

    def __init__(self, model, x0, fd_sd, d0=None, Q=None, R=None, P0=None, gate=1e4,
                 max_rejections=2, learn_gate=30.0, boost=100.0):
        m, n, ms = model.m, model.n, model.nd - model.m
        N = n + model.nd
        if Q is None:
            q_u = np.where(model.valves.healthy, 1e-3, 1e-5)
            Q = np.diag(np.r_[np.zeros(m), np.full(n - m, 1e-5), q_u, np.full(ms, 1e-6)])
        Q = as_matrix("Q", Q, (N, N)).copy()
        Q[:m, :] = Q[:, :m] = 0.0
        if P0 is None:
            fd_sd = np.broadcast_to(np.asarray(fd_sd, float), (ms,))
            P0 = Q + np.diag(np.r_[np.full(m, 1e-5), np.zeros(n - m), np.ones(m),
                                   fd_sd ** 2])
        self.learn_gate, self.boost = float(learn_gate), float(boost)
        self.learning = True      #: False holds fD (and the valves) in every update
        from scipy.stats import chi2
        self._biased = chi2.ppf(0.99, model.p) * (1 - 0.9) / (1 + 0.9)
        super().__init__(model, x0, d0, Q, R, P0, gate, max_rejections)

    def reset(self, x0, d0=None):
        super().reset(x0, d0)
        self.state.trend = np.zeros(self.model.p)

    def _track(self, y):
        """Fold the whitened innovation of the last update into the running mean."""
        st, used = self.state, list(self.last.used)
        if not used or len(used) != self.model.p:
            return
        m = self.model
        e = np.asarray(y, float)[used] - (m.C @ self._prior_x)[used]
        L = np.linalg.cholesky(self._prior_S)
        st.trend = 0.9 * st.trend + 0.1 * np.linalg.solve(L, e)

    def process_noise(self, x, u):
        Q = super().process_noise(x, u)
        if self.boost > 1 and self.state.trend @ self.state.trend > self._biased:
            Q = Q.copy()
            m = self.model
            i = np.arange(m.n, m.n + m.m)
            Q[i, i] *= self.boost
        return Q

    def correct(self, y):
        m, st = self.model, self.state
        Ca = np.hstack([m.C, np.zeros((m.p, m.nd))])
        self._prior_x, self._prior_S = st.x.copy(), Ca @ st.P @ Ca.T + self.R
        out = self._correct(y)
        self._track(y)
        return out

    def _friction_states(self):
        """Indices of the sticky valve positions and of the fD offsets that move them."""
        m = self.model
        return np.r_[m.valves.sticky, np.arange(m.n + m.m, m.n + m.nd)]

    def _held(self, fn):
        """Run ``fn`` with the friction states held: known values in it (no covariance
        with anything), their own covariance block put back afterwards."""
        st, k = self.state, self._friction_states()
        Pk = st.P[np.ix_(k, k)].copy()
        st.P[k, :] = 0.0
        st.P[:, k] = 0.0
        try:
            return fn()
        finally:
            st.P[np.ix_(k, k)] = Pk

    def predict(self, u):
        """Time update (13). While friction is not learned (:attr:`learning` False)
        the valve positions and fD are held here too: a slip would otherwise pour
        their variance, which no measurement update may reduce, into the process
        states (measured: the sticky valve's variance grew to 3e3 %^2 in a loop on a
        plant 0.7x the model), and the input disturbance of that valve, masked by it,
        would stop learning."""
        if self.learning or not len(self._friction_states()):
            return super().predict(u)
        return self._held(lambda: super(ValveEKF, self).predict(u))

    def _correct(self, y):
        m, st = self.model, self.state
        k = self._friction_states()
        Ca = np.hstack([m.C, np.zeros((m.p, m.nd))])
        yv = np.asarray(y, float)
        ok = np.isfinite(yv)
        if len(k) and ok.any():
            e = yv[ok] - (m.C @ st.x)[ok]
            S = Ca[ok] @ st.P @ Ca[ok].T + self.R[np.ix_(ok, ok)]
            if not self.learning or float(e @ np.linalg.solve(S, e)) > self.learn_gate:
                # beyond what fD can explain (or learning is off): update the rest,
                # fD and the valves held
                return self._held(lambda: super(ValveEKF, self).correct(y))
        return super().correct(y)
