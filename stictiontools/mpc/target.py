"""Steady-state target optimizer (14)-(16) and the valve-at-rest target (22).

One DPP QP over (x, u) with the model's equilibrium linearized; for a nonlinear model it
is re-linearized at its own answer until the equilibrium residual is below `tol`
(1e-9). A target that is not an equilibrium within the bounds raises
:class:`~.errors.TargetError`: the controller then keeps its last good target.
"""
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from ..linearize import stack_jacobians
from ._qp import assign, bounds, box, factor
from .compiled import CompiledQP
from .errors import TargetError

__all__ = ["TargetOptimizer", "TargetResult", "ValveRestModel", "rest_target"]


@dataclass(frozen=True)
class TargetResult:
    """An equilibrium target: state ``x``, input ``u``, its equilibrium ``residual``
    (inf-norm of f(x, u, d) - x), the re-linearizations it took, the QP's status.

    Attributes
    ----------
    x, u : ndarray
    residual : float
    iterations : int
    status : str
    """

    x: np.ndarray
    u: np.ndarray
    residual: float
    iterations: int
    status: str


class TargetOptimizer:
    """min |y - y_sp|^2_Qss + |u - u_sp|^2_Rss s.t. x = f(x, u, d_hat), bounds.

    When y_sp is unreachable within the bounds, the answer is the feasible equilibrium
    closest to it in the Qss-weighted least-squares sense (the objective is a penalty,
    never an equality on y).

    Parameters
    ----------
    model : prediction model (see :mod:`stictiontools.mpc.models`)
    Qss, Rss : array_like, optional
        Weights; the paper's Qss = I, Rss = 0 are the defaults.
    x_min, x_max, u_min, u_max, y_min, y_max : array_like, optional
        Bounds (15). ``x_min``/``x_max`` are Parameters (``self.x_lo``, ``self.x_hi``)
        when given, so a controller can pin states (a valve held where it is).
    extra_constraints : callable ``(x, u) -> list``, optional
        More cvxpy constraints on the target (the valve-at-rest band of (22)).
    solver, solver_opts : see :class:`~stictiontools.mpc.compiled.CompiledQP`.
    tol : float, default 1e-9
        Equilibrium residual at which the re-linearization stops.
    maxiter : int, default 30
        Re-linearizations before the target is declared not reached.

    Examples
    --------
    >>> from stictiontools import QuadrupleTank
    >>> from stictiontools.mpc import UnawareModel
    >>> tank = QuadrupleTank()
    >>> tgt = TargetOptimizer(UnawareModel(tank.discretize(5.0)), u_min=0, u_max=100)
    >>> xi0 = tank.steady_state([39.58, 38.15])
    >>> res = tgt.solve([13.0, 13.0], np.zeros(2), guess=(xi0, [39.58, 38.15]))
    >>> np.round(res.x[:2], 6).tolist(), res.residual < 1e-9
    ([13.0, 13.0], True)
    """

    def __init__(self, model, Qss=None, Rss=None, *, x_min=None, x_max=None, u_min=None,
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
        self.x_bounds = bounds("x", x_min, x_max, n)
        self._pinned = np.flatnonzero(np.isfinite(self.x_bounds[0])
                                      & np.isfinite(self.x_bounds[1]))
        free = [i for i in range(n) if i not in set(self._pinned)]
        if len(self._pinned):
            k = self._pinned
            self.x_lo = cp.Parameter(len(k), name="x_lo", value=self.x_bounds[0][k])
            self.x_hi = cp.Parameter(len(k), name="x_hi", value=self.x_bounds[1][k])
            cons += [self.x[k] >= self.x_lo, self.x[k] <= self.x_hi]
        cons += box(self.x[free], self.x_bounds[0][free], self.x_bounds[1][free]) \
            if free else []
        self.u_bounds = bounds("u", u_min, u_max, m)
        cons += box(self.u, *self.u_bounds)
        self.y_bounds = bounds("y", y_min, y_max, p)
        cons += box(model.C @ self.x, *self.y_bounds)
        if extra_constraints is not None:
            cons += list(extra_constraints(self.x, self.u))
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        self.qp = CompiledQP(self.problem, solver, solver_opts)

    def pin(self, states=None, values=None):
        """Hold `states` (indices of bounded states, default all of them) at `values`;
        ``values=None`` releases them to their bounds."""
        k = np.searchsorted(self._pinned, self._pinned if states is None else states)
        lo, hi = self.x_lo.value.copy(), self.x_hi.value.copy()
        base = self._pinned[k]
        lo[k] = self.x_bounds[0][base] if values is None else values
        hi[k] = self.x_bounds[1][base] if values is None else values
        assign(self.x_lo, lo)
        assign(self.x_hi, hi)

    def solve(self, y_sp, d, guess=None, u_sp=None):
        """Target for set point `y_sp` and disturbance estimate `d`.

        Parameters
        ----------
        y_sp : array_like, shape (p,)
        d : array_like, shape (nd,)
        guess : (x, u), optional
            Linearization point for a nonlinear model (required there).
        u_sp : array_like, shape (m,), optional
            Input set point of (16) (default: unchanged, initially 0).

        Returns
        -------
        TargetResult

        Raises
        ------
        TargetError
            No equilibrium within the bounds (the QP failed, the re-linearization did
            not converge, or the answer leaves the bounds).
        """
        m = self.model
        assign(self.y_sp, y_sp)
        if u_sp is not None:
            assign(self.u_sp, u_sp)
        try:
            if m.linear:
                assign(self.c, m.B @ d + m.offset)
                res = self.qp.solve()
                x, u = self.x.value.copy(), self.u.value.copy()
                it = 1
            else:
                if guess is None:
                    raise ValueError("a nonlinear target needs a first guess (x, u)")
                x, u = (np.asarray(v, float) for v in guess)
                for it in range(1, self.maxiter + 1):
                    Fx, Fu, _ = m.jacobians(x, u, d)
                    assign(self.Fx, Fx)
                    assign(self.Fu, Fu)
                    assign(self.c, m.f(x, u, d) - Fx @ x - Fu @ u)
                    res = self.qp.solve()
                    x, u = self.x.value.copy(), self.u.value.copy()
                    if np.abs(m.f(x, u, d) - x).max() < self.tol:
                        break
        except TargetError:
            raise
        except Exception as exc:            # a solver failure is a target failure here
            if isinstance(exc, ValueError) and "guess" in str(exc):
                raise
            raise TargetError(f"target: {exc}") from exc
        residual = float(np.abs(m.f(x, u, d) - x).max())
        if not residual < max(1e3 * self.tol, 1e-6):
            raise TargetError(f"target: no equilibrium found (residual {residual:.3g} "
                              f"after {it} re-linearizations)")
        return TargetResult(x, u, residual, it, res.status)


class ValveRestModel:
    """Model (9) at a valve equilibrium, for the target (22): sticky valves at rest
    (chi+ = chi; the band constraint keeps |u - chi| <= fS), healthy ones at chi = u.

    Parameters
    ----------
    model : EmbeddingModel
    """

    linear = False

    def __init__(self, model):
        self.model = model
        self.n, self.m, self.p, self.nd, self.C = model.n, model.m, model.p, model.nd, model.C
        self.healthy = model.valves.healthy

    def _chi(self, x, u):
        return np.where(self.healthy, u, x[:self.m])

    def f(self, x, u, d):
        chi = self._chi(x, u)
        return np.concatenate([chi, self.model.process.f(x[self.m:], chi + d)])

    def jacobians(self, x, u, d):
        m, proc = self.m, self.model.process
        h = self.healthy.astype(float)
        A, B = proc.jacobians(x[m:], self._chi(x, u) + d)
        Fx, Fu = stack_jacobians(1 - h, h, A, B)
        return Fx, Fu, np.vstack([np.zeros((m, m)), B])


def rest_target(model, band, *, Qss=None, Rss=None, u_min=None, u_max=None, y_min=None,
                y_max=None, solver="auto", solver_opts=None):
    """The target (22) of the stiction-embedding MPC: an equilibrium of model (9) with
    every sticky valve at rest, |u_ss - chi_ss| <= `band`, and the valve positions
    inside their travel (pinnable: :meth:`TargetOptimizer.pin` holds a valve where it is).

    Parameters
    ----------
    model : EmbeddingModel
    band : array_like, shape (m_sticky,)
        Half-width of the stick band the target may use (fS less the stick margin).

    Returns
    -------
    TargetOptimizer
        With the Parameter ``band`` (set it after an adaptation of fS_hat).
    """
    sticky = model.valves.sticky
    lo, hi = model.valves.limits
    n, m = model.n, model.m
    x_min, x_max = np.full(n, -np.inf), np.full(n, np.inf)
    x_min[:m], x_max[:m] = lo, hi
    half = cp.Parameter(len(sticky), name="band", nonneg=True,
                        value=np.broadcast_to(np.asarray(band, float), (len(sticky),)))

    def at_rest(x, u):
        if not len(sticky):
            return []
        r = u[sticky] - x[sticky]       # |r| <= band, as two rows (abs adds variables)
        return [r <= half, -r <= half]

    tgt = TargetOptimizer(ValveRestModel(model), Qss, Rss, x_min=x_min, x_max=x_max,
                          u_min=u_min, u_max=u_max, y_min=y_min, y_max=y_max,
                          extra_constraints=at_rest, solver=solver, solver_opts=solver_opts)
    tgt.band = half                 # a Parameter: an adapted fS_hat changes it
    return tgt
