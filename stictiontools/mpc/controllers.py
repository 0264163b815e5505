"""The MPC formulations of Section 2.1 built from the boxes of Figure 10.

estimator (12)-(13) -> target (14)-(16) -> dynamic optimizer (17)-(19) -> [inverse (8)].
:class:`StictionUnawareMPC` uses model (10) on the nonlinear process (real-time
iteration), :class:`StictionInversionMPC` the linear model (11) and the inverse (8).
"""
import copy
import time
from dataclasses import dataclass, field

import control
import numpy as np

from .._checks import as_finite
from ..valves import HeStiction
from .compiled import SolverError
from .dynamic import DynamicOptimizer
from .estimator import EKF
from .models import LinearModel, UnawareModel
from .target import TargetOptimizer

__all__ = ["OffsetFreeMPC", "StictionUnawareMPC", "StictionInversionMPC", "StepInfo"]


@dataclass
class StepInfo:
    """What one controller sample computed and how it solved."""

    x_hat: np.ndarray
    d_hat: np.ndarray
    x_ss: np.ndarray
    u_ss: np.ndarray
    v: np.ndarray                 #: optimizer output (u, or u~ for the inversion MPC)
    u: np.ndarray                 #: controller output sent to the valves
    status: str
    solve_time: float             #: estimator + target + dynamic optimizer [s]
    target_residual: float
    plan: np.ndarray = field(repr=False)


class OffsetFreeMPC:
    """Offset-free MPC (Figure 10) for any prediction model of :mod:`.models`.

    Parameters
    ----------
    model : prediction model
    N : int
        Prediction horizon.
    Q, R, S, QN, Qs : array_like
        Weights of (19)/(25); QN defaults to 100 I, R and S to 0.
    Qss, Rss : array_like
        Target weights (16), default I and 0 (the paper's choice for sticky valves).
    u_min, u_max, du_min, du_max, y_min, y_max : array_like, optional
        Bounds; inputs default to the valve travel 0-100 %.
    ekf_Q, ekf_R, ekf_P0 : array_like, optional
        EKF tuning (see :class:`~stictiontools.mpc.estimator.EKF`).
    x0, u0 : array_like
        Initial state estimate and previous input.
    solver, solver_opts :
        QP solver of the target and dynamic problems (default "auto": OSQP on the
        compiled data of fixed-matrix QPs, Clarabel otherwise; measured, see README).
    """

    def __init__(self, model, N, Q, x0, u0, R=None, S=None, QN=None, Qs=None,
                 Qss=None, Rss=None, u_min=0.0, u_max=100.0, du_min=None, du_max=None,
                 y_min=None, y_max=None, ekf_Q=None, ekf_R=None, ekf_P0=None,
                 solver="auto", solver_opts=None, target_constraints=None):
        self.model = model
        x0 = as_finite("x0", x0, shape=(model.n,))
        u0 = as_finite("u0", u0, shape=(model.m,))
        model.check(x0, u0)
        n = model.n
        QN = 100.0 * np.eye(n) if QN is None else QN
        self.ekf = EKF(model, x0, Q=ekf_Q, R=ekf_R, P0=ekf_P0)
        self.target = TargetOptimizer(model, Qss, Rss, u_min=u_min, u_max=u_max,
                                      y_min=y_min, y_max=y_max, solver=solver,
                                      solver_opts=solver_opts,
                                      extra_constraints=target_constraints)
        self.dynamic = DynamicOptimizer(model, N, Q, R, S, QN, Qs, u_min=u_min,
                                        u_max=u_max, du_min=du_min, du_max=du_max,
                                        y_min=y_min, y_max=y_max, solver=solver,
                                        solver_opts=solver_opts)
        self.N = self.dynamic.N
        self.reset(x0, u0)

    def reset(self, x0, u0, d0=None):
        """Restart the estimator at x0 (d0) with previous input u0."""
        self.ekf.reset(x0, d0)
        self.v_prev = as_finite("u0", u0, shape=(self.model.m,)).copy()
        self.plan = np.tile(self.v_prev, (self.N, 1))
        self._guess = (self.ekf.x.copy(), self.v_prev.copy())
        self.last = None

    def _output(self, v):
        """Controller output from the optimizer's first move (identity here)."""
        return v

    def _linearize_along_plan(self, x, d):
        m = self.model
        U = np.vstack([self.plan[1:], self.plan[-1:]])
        A, B, c = [], [], []
        for i in range(self.N):
            Fx, Fu, _ = m.jacobians(x, U[i], d)
            x_next = m.f(x, U[i], d)
            A.append(Fx), B.append(Fu), c.append(x_next - Fx @ x - Fu @ U[i])
            x = x_next
        self.dynamic.set_linearization(A, B, c)

    def step(self, y, y_sp):
        """One sample: measurement `y`, set point `y_sp` -> controller output u_k.

        A solver failure does not stop the loop: the shifted previous plan is applied
        and the failure is recorded in ``self.last.status``.
        """
        t0 = time.perf_counter()
        m = self.model
        x, d = self.ekf.correct(np.asarray(y, float))
        status, residual = "optimal", np.nan
        try:
            x_ss, u_ss, tinfo = self.target.solve(y_sp, d, guess=self._guess)
            residual = tinfo["residual"]
            self._guess = (x_ss, u_ss)
            if self.dynamic.ltv:
                self._linearize_along_plan(x, d)
            c = None if self.dynamic.ltv else m.B @ d + m.offset
            _, U, res = self.dynamic.solve(x, self.v_prev, x_ss, u_ss, c)
            status = res.status
            self.plan = U
        except SolverError as exc:
            x_ss, u_ss = self._guess
            status = f"failed: {exc}"
            self.plan = np.vstack([self.plan[1:], self.plan[-1:]])
        v = self.plan[0].copy()
        u = self._output(v)
        self.ekf.predict(v)
        self.v_prev = v
        self.last = StepInfo(x, d, x_ss, u_ss, v, u, status, time.perf_counter() - t0,
                             residual, self.plan)
        return u


    _STATE = ("v_prev", "plan", "_guess", "last")

    def _snapshot(self):
        return (self.ekf.x.copy(), self.ekf.d.copy(), self.ekf.P.copy(),
                {k: copy.copy(getattr(self, k)) for k in self._STATE})

    def _restore(self, snap):
        self.ekf.x, self.ekf.d, self.ekf.P = (a.copy() for a in snap[:3])
        for k, v in snap[3].items():
            setattr(self, k, v)

    def to_iosys(self, name="mpc"):
        """This controller as a discrete python-control block: inputs y and y_sp,
        outputs u (its memory lives in the controller, not in python-control states).

        python-control evaluates output functions several times per step while it
        resolves an interconnection, with provisional inputs at first. The block solves
        once per distinct (t, inputs): a repeated call returns the memoised u and the
        controller state that went with it; new inputs at the same t restart from the
        state before t.
        """
        p, m = self.model.p, self.model.m
        memo = {"t": None, "seen": {}}

        def output(t, x, inputs, params):
            key = inputs.tobytes()
            if memo["t"] != t:              # a new sample: start from the current state
                memo["t"], memo["before"], memo["seen"] = t, self._snapshot(), {}
            if key in memo["seen"]:         # same inputs again: the same answer and state
                u, after = memo["seen"][key]
                self._restore(after)
                return u
            self._restore(memo["before"])
            u = self.step(inputs[:p], inputs[p:])
            memo["seen"][key] = (u, self._snapshot())
            return u

        return control.nlsys(None, output, name=name, dt=self.model.dt,
                             inputs=[f"y[{i}]" for i in range(p)]
                             + [f"y_sp[{i}]" for i in range(p)],
                             outputs=[f"u[{i}]" for i in range(m)])


class StictionUnawareMPC(OffsetFreeMPC):
    """Stiction-unaware MPC: model (10), the nonlinear process driven by u + d.

    The dynamic optimizer is a QP on the model linearized each sample along the
    previous plan (shifted by one sample): one real-time-iteration step per sample.
    The target is exact (re-linearized until the equilibrium residual < 1e-9).
    On a healthy plant this is the stiction-free baseline NMPC-SF.

    Parameters
    ----------
    process : DiscreteProcess
    N, Q, ... : see :class:`OffsetFreeMPC`.

    Examples
    --------
    >>> from stictiontools import QuadrupleTank
    >>> proc = QuadrupleTank().discretize(5.0)
    >>> xi0 = QuadrupleTank().steady_state([39.58, 38.15])
    >>> mpc = StictionUnawareMPC(proc, N=10, Q=np.diag([1, 1, 1e-6, 1e-6]),
    ...                          x0=xi0, u0=[39.58, 38.15])
    >>> u = mpc.step(xi0[:2], [12.5, 12.5])
    >>> bool(u[0] > 39.58), mpc.last.status
    (True, 'optimal')
    """

    def __init__(self, process, N, Q, x0, u0, **kwargs):
        super().__init__(UnawareModel(process), N, Q, x0, u0, **kwargs)


class StictionInversionMPC(OffsetFreeMPC):
    """Stiction-inversion MPC: linear model (11), output through the inverse (8).

    The optimizer plans the valve positions u~ (believing chi = u~); the controller
    sends u_k = phi^-1(u~_k, u~_{k-1}) to the valves. Delta u~ is bounded by
    -/+ a fS_hat on the sticky valves (a > 2), as Section 3.2 prescribes.

    Parameters
    ----------
    process : DiscreteProcess
        Linearized at the equilibrium with valve positions `chi_op`.
    chi_op : array_like
    valve : HeStiction
        The controller's valve model (fS_hat, fD_hat, M).
    a : float, default 2.5
    inverse : {"linear", "sigmoid", "exact"}, default "linear"
        Approximate inverse (8), its sigmoid variant, or the exact inverse (6) (which
        falls back to u~ itself where (6) is undefined).
    """

    def __init__(self, process, chi_op, valve, N, Q, x0, u0, a=2.5, inverse="linear",
                 **kwargs):
        if not a > 2:
            raise ValueError(f"a must be > 2 (got {a!r})")
        if not isinstance(valve, HeStiction):
            raise ValueError("valve must be a HeStiction (the controller's valve model)")
        self.valve, self.inverse = valve, inverse
        model = LinearModel(process, chi_op)
        band = np.where(np.broadcast_to(valve.fs, (model.m,)) > 0,
                        a * np.broadcast_to(valve.fs, (model.m,)), np.inf)
        kwargs.setdefault("du_min", -band)
        kwargs.setdefault("du_max", band)
        super().__init__(model, N, Q, x0, u0, **kwargs)

    def _output(self, v):
        u = self.valve.inverse(v, self.v_prev, method=self.inverse)
        return np.where(np.isnan(u), v, u)
