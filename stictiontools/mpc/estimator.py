"""Extended Kalman filter (12)-(13) on the disturbance-augmented state [x; d].

Jacobians are the models' exact ones (RK4 sensitivities, valve modes); the covariance
update is Joseph's form, symmetrized, so P stays symmetric positive definite.
"""
import numpy as np

from .._checks import as_matrix, as_finite

__all__ = ["EKF"]


class EKF:
    """EKF for a prediction model with input disturbance d+ = d.

    Parameters
    ----------
    model : UnawareModel, LinearModel or EmbeddingModel
    Q : array_like, optional
        Process-noise covariance of [x; d]; default blkdiag(1e-5 I_n, 1 I_nd), the
        paper's authors' own default (the paper prints none, NOTES.md).
    R : array_like, optional
        Measurement-noise covariance R_kf; the paper sets R_kf = R_wn. Default 1e-4 I.
    P0 : array_like, optional
        Initial covariance; default Q.
    x0, d0 : array_like
        Initial estimates x_{0|-1}, d_{0|-1}.
    """

    def __init__(self, model, x0, d0=None, Q=None, R=None, P0=None):
        self.model = model
        n, nd, p = model.n, model.nd, model.p
        N = n + nd
        self.Q = (np.diag(np.r_[np.full(n, 1e-5), np.ones(nd)]) if Q is None
                  else as_matrix("Q", Q, (N, N)))
        self.R = 1e-4 * np.eye(p) if R is None else as_matrix("R", R, (p, p))
        if np.any(np.linalg.eigvalsh(self.R) <= 0):
            raise ValueError("R must be positive definite (R_kf = R_wn needs a floor "
                             "when the noise is zero)")
        self.P0 = self.Q.copy() if P0 is None else as_matrix("P0", P0, (N, N))
        self.reset(x0, d0)

    def reset(self, x0, d0=None):
        """Restart from x_{0|-1} = `x0`, d_{0|-1} = `d0` (default 0), P = P0."""
        m = self.model
        self.x = as_finite("x0", x0, shape=(m.n,)).copy()
        self.d = np.zeros(m.nd) if d0 is None else as_finite("d0", d0, shape=(m.nd,))
        self.P = self.P0.copy()

    def correct(self, y):
        """Measurement update (12): returns (x_{k|k}, d_{k|k})."""
        m = self.model
        n = m.n
        Ca = np.hstack([m.C, np.zeros((m.p, m.nd))])
        e = np.asarray(y, float) - m.C @ self.x
        S = Ca @ self.P @ Ca.T + self.R
        K = np.linalg.solve(S, Ca @ self.P).T
        s = np.concatenate([self.x, self.d]) + K @ e
        IKC = np.eye(n + m.nd) - K @ Ca
        P = IKC @ self.P @ IKC.T + K @ self.R @ K.T
        self.P = 0.5 * (P + P.T)
        self.x, self.d = s[:n], s[n:]
        return self.x, self.d

    def predict(self, u):
        """Time update (13) with the applied input u_k: x_{k+1|k}, d_{k+1|k}."""
        m = self.model
        Fx, _, Fd = m.jacobians(self.x, u, self.d)
        nd = m.nd
        Aa = np.block([[Fx, Fd], [np.zeros((nd, m.n)), np.eye(nd)]])
        self.x = m.f(self.x, u, self.d)
        P = Aa @ self.P @ Aa.T + self.Q
        self.P = 0.5 * (P + P.T)
        return self.x, self.d
