"""Dynamic optimizer (17)-(19) and the revised cost (25), as one DPP QP built once.

The model is affine per step, x_{i+1} = A_i x_i + B_i w_i + c_i (:class:`AffineSteps`):
constant (A, B) for a linear model (11), so the QP matrices never change and only
vectors are updated; or Parameters (A_i, B_i, c_i) re-linearized each sample along the
previous plan (real-time iteration) for a nonlinear model, and for the process part of
the stiction-embedding model (9).
"""
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .._checks import as_int
from ._qp import assign, bounds, box, factor
from .compiled import CompiledQP

__all__ = ["DynamicOptimizer", "AffineDynamics", "AffineSteps", "PlanResult", "shifted"]


def shifted(plan):
    """The previous plan moved one sample on, its last move held: the warm start and
    linearization point of the next sample (and the fallback when a solve fails).

    Parameters
    ----------
    plan : ndarray, shape (N, m)

    Returns
    -------
    ndarray, shape (N, m)
    """
    return np.vstack([plan[1:], plan[-1:]])


@dataclass
class PlanResult:
    """What a dynamic optimizer returns, plain QP or branch and bound alike.

    ``X`` (N+1, n) planned states, ``U`` (N, m) planned inputs, ``status`` in cvxpy's
    words ("optimal", "optimal_inaccurate", or "time_limit" for a branch and bound
    that returned its best incumbent), ``objective``, ``solve_time`` [s], ``nodes``
    (QPs solved), ``fallbacks`` (solves finished by the fallback solver, with the
    last reason in ``fallback``), ``modes`` (N_b, m_sticky) for a hybrid plan.

    Attributes
    ----------
    X, U : ndarray
        Planned states (N+1, n) and inputs (N, m).
    status : str
    objective, solve_time : float
    nodes, fallbacks : int
    fallback : str
    modes : ndarray or None
    """

    X: np.ndarray
    U: np.ndarray
    status: str
    objective: float
    solve_time: float
    nodes: int = 1
    fallbacks: int = 0
    fallback: str = ""
    modes: np.ndarray = None


class AffineSteps:
    """x_{i+1} = A_i x_i + B_i w_i + c_i over a horizon of N steps.

    With `A`, `B` given they are constant and c is one Parameter; otherwise A_i, B_i,
    c_i are Parameters, set by :meth:`along` from a step function and its Jacobians
    evaluated along a trajectory (real-time iteration).

    Parameters
    ----------
    n, m, N : int
        State size, size of w, horizon.
    A, B : ndarray, optional
        Constant matrices (time-invariant case).
    """

    def __init__(self, n, m, N, A=None, B=None):
        self.n, self.m, self.N = n, m, N
        self.ltv = A is None
        if self.ltv:
            self.A = [cp.Parameter((n, n), name=f"A{i}") for i in range(N)]
            self.B = [cp.Parameter((n, m), name=f"B{i}") for i in range(N)]
            self.c = [cp.Parameter(n, name=f"c{i}") for i in range(N)]
        else:
            self.A, self.B = np.asarray(A, float), np.asarray(B, float)
            self.c = cp.Parameter(n, name="c")

    def constraints(self, X, W):
        """Rows X[i + 1] == A_i X[i] + B_i W[i] + c_i (X: (N+1, n), W: (N, m))."""
        if self.ltv:
            return [X[i + 1] == self.A[i] @ X[i] + self.B[i] @ W[i] + self.c[i]
                    for i in range(self.N)]
        ones = np.ones((1, self.N))
        return [X[1:].T == self.A @ X[:-1].T + self.B @ W.T
                + cp.reshape(self.c, (self.n, 1), order="F") @ ones]

    def constant(self, c):
        """The time-invariant case: set c."""
        assign(self.c, c)

    def along(self, step, jacobians, x, W, batch=None):
        """Linearize ``x+ = step(x, w)`` along W from x: A_i, B_i are the Jacobians at
        (x_i, w_i), c_i = step(x_i, w_i) - A_i x_i - B_i w_i, x_{i+1} = step(x_i, w_i).

        `batch(X, W) -> (A, B)`, if given, computes the N Jacobians in one call along
        the trajectory (the same numbers as `jacobians`, point by point)."""
        if batch is not None:
            X = [x]
            for i in range(self.N):
                X.append(step(X[-1], W[i]))
            X, W = np.array(X), np.asarray(W, float)
            As, Bs = batch(X[:-1], W)
            C = X[1:] - np.matmul(As, X[:-1, :, None])[..., 0] \
                - np.matmul(Bs, W[:, :, None])[..., 0]
            for i in range(self.N):
                assign(self.A[i], As[i])
                assign(self.B[i], Bs[i])
                assign(self.c[i], C[i])
            return
        for i in range(self.N):
            A, B = jacobians(x, W[i])
            x_next = step(x, W[i])
            assign(self.A[i], A)
            assign(self.B[i], B)
            assign(self.c[i], x_next - A @ x - B @ W[i])
            x = x_next


class AffineDynamics:
    """The prediction model (10) or (11) as constraints of the dynamic QP.

    Time-invariant for the linear model (its constant A, B; c = B d + offset) or,
    with ``ltv``, re-linearized along the previous plan each sample.

    Parameters
    ----------
    model : PredictionModel
    N : int
        Horizon.
    ltv : bool
        Re-linearize along the previous plan each sample.
    """

    keep = ()

    def __init__(self, model, N, ltv):
        self.model, self.N = model, N
        self.steps = (AffineSteps(model.n, model.m, N) if ltv else
                      AffineSteps(model.n, model.m, N, model.A, model.B))

    def constraints(self, X, U):
        return self.steps.constraints(X, U)

    def update(self, x, d, plan):
        """Set the Parameters for estimate x, disturbance d and the previous plan
        (shifted by one sample: the real-time-iteration linearization point)."""
        m = self.model
        if not self.steps.ltv:
            self.steps.constant(m.B @ d + m.offset)
            return
        self.steps.along(lambda x, u: m.f(x, u, d),
                         lambda x, u: m.jacobians(x, u, d)[:2], x, shifted(plan))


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
    Q : array_like (n, n)
        State weight of (19).
    R, S : array_like (m, m), optional
        Input and input-rate weights of (19) (default 0).
    QN : array_like (n, n), optional
        Terminal weight V_f (default 0).
    Qs : array_like (m, m), optional
        Weight on the valve-position rate of the revised cost (25); needs a model
        whose first m states are the valve positions.
    u_min, u_max, du_min, du_max, y_min, y_max : array_like, optional
        Bounds (18).
    rho_y : float, default 1e4
        Weight of the output-bound slack.
    ltv : bool, optional
        Per-step Parameters (A_i, B_i, c_i); default: True for nonlinear models.
    dynamics : Dynamics, optional
        Builder of the model constraints (see :class:`~.protocols.Dynamics`); default
        :class:`AffineDynamics` (the hybrid valve model of :mod:`.hybrid` is the other).
    tail : (indices, rho), optional
        Extra terminal weight rho |x_N[i] - x_ss[i]|^2 on some states: the SE-MPC's
        sticky valve positions, whose offset at rest would last forever.
    extra_cost : callable ``() -> cvxpy expression``, optional
        A term added to the objective, built from the dynamics' Variables (the price
        of a slip).
    solver, solver_opts : see :class:`~stictiontools.mpc.compiled.CompiledQP`.

    Examples
    --------
    >>> from stictiontools import QuadrupleTank
    >>> from stictiontools.mpc import LinearModel
    >>> model = LinearModel(QuadrupleTank().discretize(5.0), [39.58, 38.15])
    >>> opt = DynamicOptimizer(model, 10, np.eye(4), R=np.eye(2), u_min=0, u_max=100)
    >>> opt.dynamics.update(model.xi_op, np.zeros(2), None)
    >>> plan = opt.solve(model.xi_op, model.chi_op, model.xi_op + [1, 0, 0, 0],
    ...                  model.chi_op)
    >>> plan.status, plan.U.shape
    ('optimal', (10, 2))
    """

    def __init__(self, model, N, Q, *, R=None, S=None, QN=None, Qs=None, u_min=None,
                 u_max=None, du_min=None, du_max=None, y_min=None, y_max=None,
                 rho_y=1e4, ltv=None, dynamics=None, tail=None, extra_cost=None,
                 solver="auto", solver_opts=None):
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
        if extra_cost is not None:
            cost += extra_cost()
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
        keep = [U] + ([self.eps] if self.eps is not None else []) + list(self.dynamics.keep)
        self.qp = CompiledQP(self.problem, solver, solver_opts, keep=keep)

    def set_point(self, x0, u_prev, x_ss, u_ss):
        """Set the Parameters of this sample (call ``dynamics.update`` too)."""
        for p, v in ((self.x0, x0), (self.u_prev, u_prev), (self.x_ss, x_ss),
                     (self.u_ss, u_ss)):
            assign(p, v)

    def solve(self, x0, u_prev, x_ss, u_ss):
        """Optimal plan from x0 (call ``dynamics.update`` first).

        Returns
        -------
        PlanResult

        Raises
        ------
        SolverError
            The QP solver failed or found the problem infeasible.
        """
        self.set_point(x0, u_prev, x_ss, u_ss)
        res = self.qp.solve()
        return PlanResult(self.X.value.copy(), self.U.value.copy(), res.status,
                          res.objective, res.solve_time, 1, int(bool(res.fallback)),
                          res.fallback)
