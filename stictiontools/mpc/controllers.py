"""The offset-free MPC of Figure 10 and two of its formulations (Section 2.1).

estimator (12)-(13) -> target (14)-(16) -> dynamic optimizer (17)-(19) -> [inverse (8)].
:class:`StictionUnawareMPC` uses model (10) on the nonlinear process (real-time
iteration), :class:`StictionInversionMPC` the linear model (11) and the inverse (8);
the stiction-embedding MPC (9) is in :mod:`.embedding`.
"""
import copy
import time
from dataclasses import dataclass, field

import numpy as np

from .._checks import as_finite, as_signal
from .._threads import one_blas_thread
from ..processes import as_process
from ..valves import HeStiction
from .compiled import is_condensed
from .dynamic import DynamicOptimizer, PlanResult, shifted
from .errors import SolverError, TargetError
from .estimator import EKF, EstimatorState
from .models import LinearModel, UnawareModel
from .status import Status, StepStatus
from .target import TargetOptimizer, TargetResult

__all__ = ["OffsetFreeMPC", "StictionUnawareMPC", "StictionInversionMPC", "StepInfo",
           "ControllerState", "check_weights"]

#: the widest span of nonzero weights, and the largest weight, that the QP solvers are
#: trusted with (see check_weights)
WEIGHT_SPAN, WEIGHT_MAX = 1e14, 1e10


@dataclass
class StepInfo:
    """What one controller sample computed and how it solved."""

    x_hat: np.ndarray             #: state estimate x_{k|k}
    d_hat: np.ndarray             #: disturbance estimate d_{k|k}
    x_ss: np.ndarray              #: state target
    u_ss: np.ndarray              #: input target
    v: np.ndarray                 #: optimizer output (u, or u~ for the inversion MPC)
    u: np.ndarray                 #: controller output sent to the valves
    status: StepStatus            #: what happened (code, message, counters)
    solve_time: float             #: estimator + target + dynamic optimizer [s]
    target_residual: float        #: equilibrium residual of the target used
    plan: np.ndarray = field(repr=False)   #: the optimal plan U (N, m)
    valve_mismatch: float = 0.0   #: SE: |planned chi - valve law on the plan|, max
    nis: float = 0.0              #: normalized innovation squared of the measurement

    @property
    def nodes(self):
        """Branch-and-bound nodes of this sample (0 for a plain QP)."""
        return self.status.nodes


@dataclass
class ControllerState:
    """Everything a controller carries from one sample to the next, in one object:
    a snapshot is a copy of it (what the python-control block uses)."""

    est: EstimatorState           #: the estimator's x, d, P
    v_prev: np.ndarray            #: last optimizer output
    plan: np.ndarray              #: last plan (N, m)
    target: TargetResult          #: last good target (the fallback when one fails)
    last: StepInfo = None         #: the last sample's StepInfo
    k: int = 0                    #: samples taken since the last reset


def check_weights(**weights):
    """Refuse weights whose nonzero entries span more than WEIGHT_SPAN (1e14) or exceed
    WEIGHT_MAX (1e10): beyond that the QP solvers' tolerances do not hold (measured:
    Q x 1e12 made OSQP and Clarabel report infeasibility every sample, a terminal weight
    x 1e12 made DAQP return plans that missed the set point). Names the weights.

    Parameters
    ----------
    **weights : array_like
        Weight matrices by name (Q, R, S, ...), None for an absent one.

    Raises
    ------
    ValueError
        Naming the weight and the bound it breaks.
    """
    vals = {k: np.abs(np.asarray(w, float)) for k, w in weights.items() if w is not None}
    nz = {k: v[v > 0] for k, v in vals.items() if np.any(v > 0)}
    if not nz:
        return
    hi = max(nz, key=lambda k: nz[k].max())
    lo = min(nz, key=lambda k: nz[k].min())
    if nz[hi].max() > WEIGHT_MAX:
        raise ValueError(f"weights reach {nz[hi].max():.1e} (in {hi}): more than "
                         f"{WEIGHT_MAX:.0e}, where the QP solvers' tolerances fail; "
                         "scale all weights down by the same factor")
    span = nz[hi].max() / nz[lo].min()
    if span > WEIGHT_SPAN:
        raise ValueError(f"weights span {span:.1e} (largest in {hi}, smallest in {lo}): "
                         f"more than {WEIGHT_SPAN:.0e}, beyond what the QP solvers "
                         "resolve; rescale them")


class OffsetFreeMPC:
    """Offset-free MPC (Figure 10) for any prediction model of :mod:`.models`.

    Parameters
    ----------
    model : PredictionModel
        See :class:`~.protocols.PredictionModel`.
    N : int
        Prediction horizon, >= 1.
    Q : array_like (n, n)
        State weight of (19).
    x0, u0 : array_like
        Initial state estimate and previous input.
    R, S, QN : array_like, optional
        Weights of (19); QN defaults to 100 I, R and S to 0.
    Qss, Rss : array_like, optional
        Target weights (16), default I and 0 (the paper's choice for sticky valves).
    u_min, u_max : array_like, default 0 and 100
        Input bounds (the valve travel, %); every output of the controller lies in them.
    du_min, du_max, y_min, y_max : array_like, optional
        Bounds on the input rate and the outputs (softened).
    ekf_Q, ekf_R, ekf_P0 : array_like, optional
        EKF tuning (see :class:`~stictiontools.mpc.estimator.EKF`).
    gate : float, default 1e4
        Innovation gate of the EKF (gross measurement faults are rejected).
    solver, solver_opts :
        QP solver of the target and dynamic problems (default "auto": OSQP on the
        compiled data of fixed-matrix QPs, Clarabel otherwise; measured, see README).
    """

    _state_type = ControllerState

    def __init__(self, model, *, N, Q, x0, u0, R=None, S=None, QN=None, Qss=None,
                 Rss=None, u_min=0.0, u_max=100.0, du_min=None, du_max=None, y_min=None,
                 y_max=None, ekf_Q=None, ekf_R=None, ekf_P0=None, gate=1e4,
                 solver="auto", solver_opts=None):
        self.model = model
        x0 = as_finite("x0", x0, shape=(model.n,))
        u0 = as_finite("u0", u0, shape=(model.m,))
        model.check(x0, u0)
        n = model.n
        QN = 100.0 * np.eye(n) if QN is None else QN
        check_weights(Q=Q, R=R, S=S, QN=QN, **self._extra_weights())
        self.ekf = self._estimator(x0, ekf_Q, ekf_R, ekf_P0, gate)
        # the target's equalities do not fix x (a valve at rest): no condensing there
        self._target_solver = ("auto", None) if is_condensed(solver) else (solver, solver_opts)
        bnd = dict(u_min=u_min, u_max=u_max, y_min=y_min, y_max=y_max)
        self.target = self._build_target(Qss, Rss, bnd)
        self.dynamic = self._build_dynamic(dict(N=N, Q=Q, R=R, S=S, QN=QN, du_min=du_min,
                                                du_max=du_max, solver=solver,
                                                solver_opts=solver_opts, **bnd))
        self.N = self.dynamic.N
        self.reset(x0, u0)

    # ---- construction hooks (a formulation overrides these) -------------------------
    def _extra_weights(self):
        return {}

    def _estimator(self, x0, Q, R, P0, gate):
        return EKF(self.model, x0, Q=Q, R=R, P0=P0, gate=gate)

    def _build_target(self, Qss, Rss, bnd):
        solver, opts = self._target_solver
        return TargetOptimizer(self.model, Qss, Rss, solver=solver, solver_opts=opts, **bnd)

    def _build_dynamic(self, kw):
        N, Q = kw.pop("N"), kw.pop("Q")
        return DynamicOptimizer(self.model, N, Q, **kw)

    # ---- state --------------------------------------------------------------------
    def _initial_state(self, x0, u0):
        return dict(est=self.ekf.state, v_prev=u0.copy(), plan=np.tile(u0, (self.N, 1)),
                    target=TargetResult(self.ekf.x.copy(), u0.copy(), np.nan, 0, "initial"))

    def reset(self, x0, u0, d0=None):
        """Restart the estimator at x0 (d0) with previous input u0."""
        self.ekf.reset(x0, d0)
        u0 = as_finite("u0", u0, shape=(self.model.m,))
        self.state = self._state_type(**self._initial_state(self.ekf.x, u0))

    def snapshot(self):
        """A copy of the controller's whole state (see :meth:`restore`)."""
        return copy.deepcopy(self.state)

    def restore(self, snap):
        """Return to a :meth:`snapshot` (the snapshot itself is left intact)."""
        self.state = copy.deepcopy(snap)
        self.ekf.state = self.state.est

    @property
    def last(self):
        """The :class:`StepInfo` of the last sample (None before the first)."""
        return self.state.last

    @property
    def plan(self):
        return self.state.plan

    # ---- one sample ---------------------------------------------------------------
    def _check_inputs(self, y, y_sp):
        p = self.model.p
        y = as_signal("y", y, p, finite=False)
        y_sp = as_signal("y_sp", y_sp, p)
        return y, y_sp

    def _output(self, v):
        """Controller output from the optimizer's first move (identity here)."""
        return v

    def _solve_target(self, y_sp, d):
        st = self.state
        return self.target.solve(y_sp, d, guess=(st.target.x, st.target.u))

    def _plan(self, x, d, target):
        """Dynamic optimizer (17)-(19): a :class:`~.dynamic.PlanResult`."""
        self.dynamic.dynamics.update(x, d, self.state.plan)
        return self.dynamic.solve(x, self.state.v_prev, target.x, target.u)

    def step(self, y, y_sp):
        """One sample: measurement `y`, set point `y_sp` -> controller output u_k.

        Nothing here stops the loop: a non-finite or implausible measurement is left
        out (the estimator only predicts), a failed target is replaced by the last
        good one, and a failed dynamic optimizer by the shifted previous plan; the
        status (``self.last.status``) says which. Wrong shapes or types of `y` and
        `y_sp` are a ``ValueError``/``TypeError`` naming the argument.

        Parameters
        ----------
        y : array_like, shape (p,)
            Measured outputs (NaN or inf where a transmitter failed).
        y_sp : array_like, shape (p,)
            Set point.

        Returns
        -------
        u : ndarray, shape (m,)
            Valve inputs, within [u_min, u_max].
        """
        # one BLAS thread: a sample's dense products are small (about 100 x 100), where
        # threads cannot pay, and with another busy process on the machine they made a
        # sample 4-5 times slower (README, "Measured")
        with one_blas_thread():
            return self._step(y, y_sp)

    def _step(self, y, y_sp):
        t0 = time.perf_counter()
        y, y_sp = self._check_inputs(y, y_sp)
        st = self.state
        x, d = self.ekf.correct(y)
        corr = self.ekf.last
        status = StepStatus()
        if corr.reason:
            status = status.worse(Status.REJECTED, corr.reason, rejected=st.est.rejected)
        x, d = self._estimated(x, d, y)
        try:
            target = self._solve_target(y_sp, d)
            st.target = target
        except TargetError as exc:
            target = st.target
            status = status.worse(Status.TARGET_NOT_REACHED,
                                  f"{exc}; the last good target is used")
        try:
            plan = self._plan(x, d, target)
            st.plan = plan.U
            status = self._plan_status(status, plan)
        except Exception as exc:  # noqa: BLE001 -- recorded, never swallowed: see status
            st.plan = shifted(st.plan)
            what = str(exc) if isinstance(exc, SolverError) else f"{type(exc).__name__}: {exc}"
            status = status.worse(Status.FAILED, f"{what}; the shifted previous plan is used")
        v = st.plan[0].copy()
        u = np.clip(self._output(v), *self.dynamic.u_bounds)
        self._applying(v, u)
        self.ekf.predict(self._model_input(v, u))
        st.v_prev = v
        st.k += 1
        st.last = StepInfo(x.copy(), d.copy(), target.x, target.u, v, u, status,
                           time.perf_counter() - t0, target.residual, st.plan,
                           nis=corr.nis, **self._extra_info())
        return u

    def _plan_status(self, status, plan):
        status = status.worse(Status.OK, nodes=plan.nodes, fallbacks=plan.fallbacks)
        if plan.fallbacks:
            status = status.worse(Status.FALLBACK, plan.fallback)
        # both can happen in one sample, and both are recorded
        if plan.status == "time_limit":
            status = status.worse(Status.FALLBACK, "time limit: best plan found so far")
        elif plan.status != "optimal":
            status = status.worse(Status.FALLBACK, f"solver status {plan.status}")
        return status

    def _model_input(self, v, u):
        """What the prediction model is driven with: the optimizer's move."""
        return v

    def _estimated(self, x, d, y):
        """Hook after the measurement update with y: may refine the estimate (x, d)
        and returns what the target and the plan use."""
        return x, d

    def _applying(self, v, u):
        """Hook once the sample's output is known, before the estimator predicts."""

    def _extra_info(self):
        return {}

    def to_iosys(self, name="mpc", outputs=("u",)):
        """This controller as a discrete python-control block; see
        :func:`~stictiontools.mpc.block.mpc_block`."""
        from .block import mpc_block
        return mpc_block(self, name=name, outputs=outputs)


class StictionUnawareMPC(OffsetFreeMPC):
    """Stiction-unaware MPC: model (10), the nonlinear process driven by u + d.

    The dynamic optimizer is a QP on the model linearized each sample along the
    previous plan (shifted by one sample): one real-time-iteration step per sample.
    The target is exact (re-linearized until the equilibrium residual < 1e-9).
    On a healthy plant this is the stiction-free baseline NMPC-SF.

    Parameters
    ----------
    process : Process or discrete python-control system
        The process model (a ``StateSpace`` with dt > 0 or a ``NonlinearIOSystem``
        is wrapped by :func:`~stictiontools.processes.as_process`).
    N, Q, x0, u0, ... : see :class:`OffsetFreeMPC` (keywords only).

    Examples
    --------
    >>> from stictiontools import QuadrupleTank
    >>> proc = QuadrupleTank().discretize(5.0)
    >>> xi0 = QuadrupleTank().steady_state([39.58, 38.15])
    >>> mpc = StictionUnawareMPC(proc, N=10, Q=np.diag([1, 1, 1e-6, 1e-6]),
    ...                          x0=xi0, u0=[39.58, 38.15])
    >>> u = mpc.step(xi0[:2], [12.5, 12.5])
    >>> bool(u[0] > 39.58), str(mpc.last.status)
    (True, 'ok')
    """

    def __init__(self, process, **kwargs):
        super().__init__(UnawareModel(as_process(process)), **kwargs)


class StictionInversionMPC(OffsetFreeMPC):
    """Stiction-inversion MPC: linear model (11), output through the inverse (8).

    The optimizer plans the valve positions u~ (believing chi = u~); the controller
    sends u_k = phi^-1(u~_k, u~_{k-1}) to the valves, clipped to [u_min, u_max].
    Delta u~ is bounded by -/+ a fS_hat on the sticky valves (a > 2), as Section 3.2
    prescribes.

    Parameters
    ----------
    process : Process or discrete python-control system
        Linearized at the equilibrium with valve positions `chi_op`.
    valve : HeStiction
        The controller's valve model (fS_hat, fD_hat, M).
    chi_op : array_like, optional
        Valve positions of the linearization point (default `u0`).
    a : float, default 2.5
    inverse : {"linear", "sigmoid", "exact"}, default "linear"
        Approximate inverse (8), its sigmoid variant, or the exact inverse (6) (which
        falls back to u~ itself where (6) is undefined).
    N, Q, x0, u0, ... : see :class:`OffsetFreeMPC` (keywords only).
    """

    def __init__(self, process, valve, *, chi_op=None, a=2.5, inverse="linear", **kwargs):
        if not a > 2:
            raise ValueError(f"a must be > 2 (got {a!r})")
        if not isinstance(valve, HeStiction):
            raise TypeError("valve must be a HeStiction (the controller's valve model)")
        if inverse not in ("linear", "sigmoid", "exact"):
            raise ValueError(f"inverse must be 'linear', 'sigmoid' or 'exact' (got {inverse!r})")
        process = as_process(process)
        self.valve, self.inverse = valve, inverse
        chi_op = kwargs.get("u0") if chi_op is None else chi_op
        model = LinearModel(process, chi_op)
        v = valve.params(model.m)
        band = np.where(v.healthy, np.inf, a * v.fs)
        kwargs.setdefault("du_min", -band)
        kwargs.setdefault("du_max", band)
        super().__init__(model, **kwargs)

    def _output(self, v):
        u = self.valve.inverse(v, self.state.v_prev, method=self.inverse)
        return np.where(np.isnan(u), v, u)
