"""Dynamic optimizer (17)-(19) and the revised cost (25), as one DPP QP built once.

The model is affine per step, x_{i+1} = A_i x_i + B_i u_i + c_i: constant (A, B) for the
linear model (11), so the QP matrices never change and only vectors are updated; or
Parameters (A_i, B_i, c_i) re-linearized each sample along the previous plan (real-time
iteration) for a nonlinear model.
"""
import cvxpy as cp
import numpy as np

from .._checks import as_int
from ._qp import assign, bounds, box, factor
from .compiled import CompiledQP

__all__ = ["DynamicOptimizer", "AffineDynamics", "shifted"]


def shifted(plan):
    """The previous plan moved one sample on, its last move held: the warm start and
    linearization point of the next sample (and the fallback when a solve fails)."""
    return np.vstack([plan[1:], plan[-1:]])


class AffineDynamics:
    """x_{i+1} = A_i x_i + B_i u_i + c_i as constraints of the dynamic QP.

    Time-invariant (the linear model's constant A, B; Parameter c = B d + offset) or,
    with ``ltv``, per-step Parameters re-linearized along the previous plan.
    """

    def __init__(self, model, N, ltv):
        self.model, self.N, self.ltv = model, N, ltv
        n, m = model.n, model.m
        if ltv:
            self.A = [cp.Parameter((n, n), name=f"A{i}") for i in range(N)]
            self.B = [cp.Parameter((n, m), name=f"B{i}") for i in range(N)]
            self.c = [cp.Parameter(n, name=f"c{i}") for i in range(N)]
        else:
            self.c = cp.Parameter(n, name="c")

    def constraints(self, X, U):
        N, n = self.N, self.model.n
        if self.ltv:
            return [X[i + 1] == self.A[i] @ X[i] + self.B[i] @ U[i] + self.c[i]
                    for i in range(N)]
        return [X[1:].T == self.model.A @ X[:-1].T + self.model.B @ U.T
                + cp.reshape(self.c, (n, 1), order="F") @ np.ones((1, N))]

    def update(self, x, d, plan):
        """Set the Parameters for estimate x, disturbance d and the previous plan
        (shifted by one sample: the real-time-iteration linearization point)."""
        m = self.model
        if not self.ltv:
            self.c.value = m.B @ d + m.offset
            return
        U = shifted(plan)
        for i in range(self.N):
            Fx, Fu, _ = m.jacobians(x, U[i], d)
            x_next = m.f(x, U[i], d)
            assign(self.A[i], Fx)
            assign(self.B[i], Fu)
            assign(self.c[i], x_next - Fx @ x - Fu @ U[i])
            x = x_next


class DynamicOptimizer:
    """Finite-horizon QP (17)-(19) around the target (x_ss, u_ss).

    sum_{i<N} |x_i - x_ss|^2_Q + |u_i - u_ss|^2_R + |du_i|^2_S (+ |dchi_i|^2_Qs)
    + |x_N - x_ss|^2_QN + rho_y (eps + eps^2), with du_i = u_i - u_{i-1}, hard bounds
    on u and du, output bounds softened by one slack eps >= 0 (an exact penalty for
    rho_y large enough).

    Parameters
    ----------
    model : prediction model
    N : int
        Horizon, >= 1.
    Q, R, S, QN : array_like
        Weights of (19) (Q, QN: n x n; R, S: m x m).
    Qs : array_like, optional
        Weight on the valve-position rate of the revised cost (25); needs a model
        whose first m states are the valve positions.
    u_min, u_max, du_min, du_max, y_min, y_max : array_like, optional
    ltv : bool, optional
        Per-step Parameters (A_i, B_i, c_i); default: True for nonlinear models.
    tail : (indices, rho), optional
        Extra terminal weight rho |x_N[i] - x_ss[i]|^2 on some states: the SE-MPC's
        sticky valve positions, whose offset at rest would last forever.
    dynamics : object, optional
        Builder of the model constraints with ``constraints(X, U)`` and
        ``update(x, d, plan)``; default :class:`AffineDynamics` (the hybrid valve
        model of :mod:`.hybrid` is the other one).
    solver, solver_opts : see :class:`~stictiontools.mpc.compiled.CompiledQP`.
    """

    def __init__(self, model, N, Q, R=None, S=None, QN=None, Qs=None, u_min=None,
                 u_max=None, du_min=None, du_max=None, y_min=None, y_max=None,
                 rho_y=1e4, ltv=None, dynamics=None, tail=None, solver="auto",
                 solver_opts=None):
        self.model = model
        n, m = model.n, model.m
        self.N = N = as_int("N", N, 1)
        ltv = (not model.linear) if ltv is None else bool(ltv)
        self.dynamics = AffineDynamics(model, N, ltv) if dynamics is None else dynamics
        Lq = factor("Q", Q, n)
        Lr = factor("R", np.zeros((m, m)) if R is None else R, m)
        Ls = factor("S", np.zeros((m, m)) if S is None else S, m)
        Ln = factor("QN", np.zeros((n, n)) if QN is None else QN, n)
        X = self.X = cp.Variable((N + 1, n), name="x")
        U = self.U = cp.Variable((N, m), name="u")
        self.x0 = cp.Parameter(n, name="x0")
        self.u_prev = cp.Parameter(m, name="u_prev")
        self.x_ss = cp.Parameter(n, name="x_ss")
        self.u_ss = cp.Parameter(m, name="u_ss")
        dyn = self.dynamics.constraints(X, U)
        ones = np.ones((N, 1))
        dU = U - cp.vstack([cp.reshape(self.u_prev, (1, m), order="F"), U[:-1]])
        xs_row = ones @ cp.reshape(self.x_ss, (1, n), order="F")
        us_row = ones @ cp.reshape(self.u_ss, (1, m), order="F")
        cost = cp.sum_squares((X[:-1] - xs_row) @ Lq.T)
        if Lr.shape[0]:
            cost += cp.sum_squares((U - us_row) @ Lr.T)
        if Ls.shape[0]:
            cost += cp.sum_squares(dU @ Ls.T)
        if Ln.shape[0]:
            cost += cp.sum_squares(Ln @ (X[N] - self.x_ss))
        if tail is not None and len(tail[0]) and tail[1] > 0:
            idx = np.asarray(tail[0])
            cost += tail[1] * cp.sum_squares(X[N, idx] - self.x_ss[idx])
        self.qs_scale = None
        if Qs is not None:
            Lqs = factor("Qs", Qs, m)
            # a Parameter in front, so a branch and bound can drop this term for a bound
            self.qs_scale = cp.Parameter(nonneg=True, value=1.0, name="qs_scale")
            cost += self.qs_scale * cp.sum_squares((X[1:, :m] - X[:-1, :m]) @ Lqs.T)
        cons = [X[0] == self.x0] + dyn
        self.u_bounds = bounds("u", u_min, u_max, m)
        self.du_bounds = bounds("du", du_min, du_max, m)
        cons += box(U, *self.u_bounds) + box(dU, *self.du_bounds)
        ylo, yhi = bounds("y", y_min, y_max, model.p)
        self.eps = None
        if np.any(np.isfinite(ylo)) or np.any(np.isfinite(yhi)):
            self.eps = cp.Variable(nonneg=True, name="eps_y")
            Y = X[1:] @ model.C.T
            i, j = np.flatnonzero(np.isfinite(ylo)), np.flatnonzero(np.isfinite(yhi))
            if len(i):
                cons.append(Y[:, i] >= ylo[i] - self.eps)
            if len(j):
                cons.append(Y[:, j] <= yhi[j] + self.eps)
            cost += rho_y * (self.eps + cp.square(self.eps))
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        keep = [U] + ([self.eps] if self.eps is not None else []) + list(
            getattr(self.dynamics, "keep", []))
        self.qp = CompiledQP(self.problem, solver, solver_opts, keep=keep)

    def solve(self, x0, u_prev, x_ss, u_ss):
        """Optimal plan from x0 (call ``dynamics.update`` first).

        Returns
        -------
        X : ndarray (N+1, n), U : ndarray (N, m), QPResult
        """
        self.x0.value = np.asarray(x0, float)
        self.u_prev.value = np.asarray(u_prev, float)
        self.x_ss.value = np.asarray(x_ss, float)
        self.u_ss.value = np.asarray(u_ss, float)
        res = self.qp.solve()
        return self.X.value.copy(), self.U.value.copy(), res
