"""Steady-state target optimizer (14)-(16): the equilibrium closest to the set point.

One DPP QP over (x, u) with the model's equilibrium linearized; for a nonlinear model it
is re-linearized at its own answer until the equilibrium residual is below `tol` (1e-9).
"""
import cvxpy as cp
import numpy as np

from ._qp import bounds, box, factor
from .compiled import CompiledQP

__all__ = ["TargetOptimizer"]


class TargetOptimizer:
    """min |y - y_sp|^2_Qss + |u - u_sp|^2_Rss s.t. x = f(x, u, d_hat), bounds.

    When y_sp is unreachable within the bounds, the answer is the feasible equilibrium
    closest to it in the Qss-weighted least-squares sense (the objective is a penalty,
    never an equality on y).

    Parameters
    ----------
    model : prediction model (see :mod:`stictiontools.mpc.models`)
    Qss, Rss : array_like
        Weights; the paper's Qss = I, Rss = 0 are the defaults.
    x_min, x_max, u_min, u_max, y_min, y_max : array_like, optional
        Bounds (15).
    extra_constraints : callable ``(x, u) -> list``, optional
        More cvxpy constraints on the target (the valve-at-rest band of (22)).
    tol : float
        Equilibrium residual at which the re-linearization stops.
    """

    def __init__(self, model, Qss=None, Rss=None, x_min=None, x_max=None, u_min=None,
                 u_max=None, y_min=None, y_max=None, extra_constraints=None,
                 solver="auto", solver_opts=None, tol=1e-9, maxiter=30):
        n, m, p = model.n, model.m, model.p
        self.model, self.tol, self.maxiter = model, tol, maxiter
        Lq = factor("Qss", np.eye(p) if Qss is None else Qss, p)
        Lr = factor("Rss", np.zeros((m, m)) if Rss is None else Rss, m)
        self.x, self.u = cp.Variable(n, name="x_ss"), cp.Variable(m, name="u_ss")
        self.y_sp = cp.Parameter(p, name="y_sp")
        self.u_sp = cp.Parameter(m, name="u_sp", value=np.zeros(m))
        self.c = cp.Parameter(n, name="c")
        if model.linear:
            self.Fx = self.Fu = None
            dyn = self.x == model.A @ self.x + model.B @ self.u + self.c
        else:
            self.Fx = cp.Parameter((n, n), name="Fx")
            self.Fu = cp.Parameter((n, m), name="Fu")
            dyn = self.x == self.Fx @ self.x + self.Fu @ self.u + self.c
        cost = cp.sum_squares(Lq @ (model.C @ self.x - self.y_sp))
        if Lr.shape[0]:
            cost = cost + cp.sum_squares(Lr @ (self.u - self.u_sp))
        cons = [dyn]
        cons += box(self.x, *bounds("x", x_min, x_max, n))
        cons += box(self.u, *bounds("u", u_min, u_max, m))
        cons += box(model.C @ self.x, *bounds("y", y_min, y_max, p))
        if extra_constraints is not None:
            cons += list(extra_constraints(self.x, self.u))
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        self.qp = CompiledQP(self.problem, solver, solver_opts)
        self.last = None

    def solve(self, y_sp, d, guess=None, u_sp=None):
        """Target (x_ss, u_ss) for set point `y_sp` and disturbance estimate `d`.

        Parameters
        ----------
        guess : (x, u), optional
            Linearization point for a nonlinear model (default: the last target).

        Returns
        -------
        x_ss, u_ss : ndarray
        info : dict
            ``residual`` (equilibrium residual), ``iterations``, ``status``.
        """
        m = self.model
        self.y_sp.value = np.asarray(y_sp, float)
        if u_sp is not None:
            self.u_sp.value = np.asarray(u_sp, float)
        if m.linear:
            self.c.value = m.B @ d + m.offset
            res = self.qp.solve()
            x, u = self.x.value.copy(), self.u.value.copy()
            return x, u, dict(residual=float(np.abs(m.f(x, u, d) - x).max()),
                              iterations=1, status=res.status)
        x, u = guess if guess is not None else (self.last or (None, None))
        if x is None:
            raise ValueError("a nonlinear target needs a first guess (x, u)")
        for it in range(1, self.maxiter + 1):
            Fx, Fu, _ = m.jacobians(x, u, d)
            self.Fx.value, self.Fu.value = Fx, Fu
            self.c.value = m.f(x, u, d) - Fx @ x - Fu @ u
            res = self.qp.solve()
            x, u = self.x.value.copy(), self.u.value.copy()
            residual = float(np.abs(m.f(x, u, d) - x).max())
            if residual < self.tol:
                break
        self.last = (x, u)
        return x, u, dict(residual=residual, iterations=it, status=res.status)
