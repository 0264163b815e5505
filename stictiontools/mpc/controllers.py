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
from ..linearize import stack_jacobians
from ..valves import HeStiction
from .compiled import SolverError, is_condensed
from .dynamic import DynamicOptimizer, shifted
from .estimator import EKF
from .models import LinearModel, UnawareModel
from .target import TargetOptimizer

__all__ = ["OffsetFreeMPC", "StictionUnawareMPC", "StictionInversionMPC",
           "StictionEmbeddingMPC", "StepInfo"]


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
    valve_mismatch: float = 0.0   #: SE: |planned chi - valve law on the plan|, max
    nodes: int = 0                #: SE: branch-and-bound nodes (0 for a plain QP)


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
                 solver="auto", solver_opts=None, target_constraints=None,
                 _dynamics=None, _target_model=None, _tail=None):
        self.model = model
        x0 = as_finite("x0", x0, shape=(model.n,))
        u0 = as_finite("u0", u0, shape=(model.m,))
        model.check(x0, u0)
        n = model.n
        QN = 100.0 * np.eye(n) if QN is None else QN
        self.ekf = EKF(model, x0, Q=ekf_Q, R=ekf_R, P0=ekf_P0)
        # the target's equalities do not fix x (a valve at rest): no condensing there
        tsolver, topts = ("auto", None) if is_condensed(solver) else (solver, solver_opts)
        self.target = TargetOptimizer(_target_model or model, Qss, Rss, u_min=u_min,
                                      u_max=u_max, y_min=y_min, y_max=y_max,
                                      solver=tsolver, solver_opts=topts,
                                      extra_constraints=target_constraints)
        self.dynamic = DynamicOptimizer(model, N, Q, R, S, QN, Qs, u_min=u_min,
                                        u_max=u_max, du_min=du_min, du_max=du_max,
                                        y_min=y_min, y_max=y_max, dynamics=_dynamics,
                                        tail=_tail, solver=solver,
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

    def _optimize(self, x, d, x_ss, u_ss):
        """Dynamic optimizer (17)-(19): the new plan and its status."""
        self.dynamic.dynamics.update(x, d, self.plan)
        _, U, res = self.dynamic.solve(x, self.v_prev, x_ss, u_ss)
        return U, res.status

    def step(self, y, y_sp):
        """One sample: measurement `y`, set point `y_sp` -> controller output u_k.

        A solver failure does not stop the loop: the shifted previous plan is applied
        and the failure is recorded in ``self.last.status``.
        """
        t0 = time.perf_counter()
        x, d = self.ekf.correct(np.asarray(y, float))
        residual = np.nan
        try:
            x_ss, u_ss, tinfo = self.target.solve(y_sp, d, guess=self._guess)
            residual = tinfo["residual"]
            self._guess = (x_ss, u_ss)
            self.plan, status = self._optimize(x, d, x_ss, u_ss)
        except SolverError as exc:
            x_ss, u_ss = self._guess
            status = f"failed: {exc}"
            self.plan = shifted(self.plan)
        v = self.plan[0].copy()
        u = self._output(v)
        self.ekf.predict(v)
        self.v_prev = v
        self.last = StepInfo(x, d, x_ss, u_ss, v, u, status, time.perf_counter() - t0,
                             residual, self.plan, **self._extra_info())
        return u

    def _extra_info(self):
        return {}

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


class StictionEmbeddingMPC(OffsetFreeMPC):
    """Stiction-embedding MPC: model (9), valves inside the prediction, as a MIQP.

    The valve modes of (5) are binaries (:mod:`.hybrid`), so the dynamic optimizer is a
    mixed-integer QP solved to global optimality, the alternative to the paper's NLP.
    The target is (22): the valve at rest, |u_ss - chi_ss| <= fS. Every plan is
    re-simulated through the valve law and the largest mismatch with the planned
    positions is reported in ``last.valve_mismatch`` (never hidden).

    Parameters
    ----------
    process : DiscreteProcess
        Nonlinear (re-linearized along the previous plan each sample) or linear.
    valve : HeStiction
        The controller's valve model (fS_hat, fD_hat, M); healthy valves get no binaries.
    N : int
    Q : array_like (m + n, m + n)
        Weight on z = [chi, xi]; heavy on the valve positions (Section 3.2).
    x0, u0 : array_like
        Initial estimate of z = [chi_{-1}, xi_0] and previous input.
    Nb : int, optional
        Switching horizon (binaries in the first Nb steps, valve held stuck after).
        Default min(N, 5), by measurement on the tank (README): Nb = 3, 5 and 10 gave
        the same closed loop; the worst sample took 0.14, 0.37 and 2.8 s.
    cost : {"revised", "standard"}, default "revised"
        "revised" is (25): R = S = 0 and Q_s on the valve-position rate; "standard" is
        (19) with the given R and S.
    Qs : array_like (m, m), optional
        Weight of (25).
    a : float, default 2.5
        Delta u bounds -/+ a fS on the sticky valves (a > 2).
    warm_start : {None, "four_move", "optimization"}, default None
        Seed of the search: the previous plan (always) and, at a new target, the
        four-move sequence (23)/(24) or the solution of (20)-(21).
    pure_warm_start : bool, default False
        Bypass the dynamic optimizer: apply the warm-start sequence open loop at each
        new valve target (scenario 2 of Figure 12).
    miqp : {"bnb", "scip"}, default "bnb"
        Our branch and bound over the modes on the compiled convex-hull relaxation
        (node QPs condensed and solved by DAQP by default; ``solver="clarabel"`` for
        the sparse interior-point nodes), or SCIP through cvxpy (open-source
        reference).
    time_limit : float, default 4.0
        Seconds per solve, below the sample time; the best incumbent (checked through
        the valve law) is used when it is reached, and the status says so.
    valve_tail : float, default 1e6
        Terminal weight on (chi_N - chi_ss)^2 of the sticky valves, added to Q_N. A
        valve at rest off its target stays there for ever, a cost no finite horizon
        sees: without it the global optimum keeps small offsets that would take two
        slips to remove (the paper's explanation of its scenario 1). Quadratic, not an
        exact L1 penalty, so that target wander of a few hundredths (noise in d_hat)
        is not worth two slips: the L1 form made the valve hunt. 0: the paper's V_f.
    """

    def __init__(self, process, valve, N, Q, x0, u0, Nb=None, cost="revised", Qs=None,
                 a=2.5, warm_start=None, pure_warm_start=False, miqp="bnb",
                 time_limit=4.0, valve_tail=1e6, **kwargs):
        import cvxpy as cp

        from .hybrid import EPS, HybridValveDynamics, ModeBranchAndBound
        from .models import EmbeddingModel

        if not a > 2:
            raise ValueError(f"a must be > 2 (got {a!r})")
        if cost not in ("revised", "standard"):
            raise ValueError(f"cost must be 'revised' or 'standard' (got {cost!r})")
        if warm_start not in (None, "four_move", "optimization"):
            raise ValueError(f"warm_start must be None, 'four_move' or 'optimization' "
                             f"(got {warm_start!r})")
        if miqp not in ("bnb", "scip"):
            raise ValueError(f"miqp must be 'bnb' or 'scip' (got {miqp!r})")
        model = EmbeddingModel(valve, process)
        m = model.m
        fs = np.broadcast_to(valve.fs, (m,)).astype(float)
        sticky = np.flatnonzero(fs > 0)
        self.valve, self.a, self.warm_start = valve, a, warm_start
        self.pure = pure_warm_start
        self.sticky = sticky
        if cost == "revised":
            kwargs["R"], kwargs["S"] = None, None
            if Qs is None:
                raise ValueError("the revised cost (25) needs Qs")
        else:
            Qs = None
        band = np.where(fs > 0, a * fs, np.inf)
        kwargs.setdefault("du_min", -band)
        kwargs.setdefault("du_max", band)
        self._stick_band = fs - EPS
        self._free_first = cost == "revised"

        def at_rest(x, u):          # (22): the sticky valves do not move at the target
            return [cp.abs(u[sticky] - x[sticky]) <= fs[sticky] - EPS] if len(sticky) else []

        self._Nb = min(N, 5) if Nb is None else Nb
        relaxed = miqp == "bnb"
        self._dyn = HybridValveDynamics(model, N, self._Nb, relaxed=relaxed)
        opts = kwargs.pop("solver_opts", None)
        if miqp == "scip":
            kwargs["solver"] = "cvxpy"
            kwargs["solver_opts"] = dict(solver=cp.SCIP,
                                         scip_params={"limits/time": time_limit},
                                         **(opts or {}))
        else:
            kwargs["solver_opts"] = opts
            # node QPs: condensed, DAQP warm-started from node to node (benchmarks/se_mpc.py:
            # 0.23-0.94x Clarabel's time on the tank, 0.45-0.54x on the SISO plant)
            kwargs.setdefault("solver", "daqp")
        self._model_at_rest = _AtRest(model)
        super().__init__(model, N, Q, x0, u0, Qs=Qs, target_constraints=at_rest,
                         _dynamics=self._dyn, _target_model=self._model_at_rest,
                         _tail=(sticky, valve_tail), **kwargs)
        slip = None
        if Qs is not None and len(sticky):
            Qs_ = np.asarray(Qs, float)
            if np.allclose(Qs_, np.diag(np.diag(Qs_))):
                # the least valve move of a slip, M (fS + eps - fD), priced by Q_s
                fd = np.broadcast_to(valve.fd, (m,))[sticky]
                M = np.broadcast_to(valve.M, (m,))[sticky]
                slip = np.diag(Qs_)[sticky] * (M * (fs[sticky] + EPS - fd)) ** 2
        self.bnb = ModeBranchAndBound(self.dynamic, time_limit, slip) if relaxed else None

    #: the warm start in progress and the last check belong to the snapshot of a block
    _STATE = OffsetFreeMPC._STATE + ("_ws", "_mismatch", "_nodes")

    def reset(self, x0, u0, d0=None):
        super().reset(x0, u0, d0)
        self._ws = None            # (target chi_ss, sequence, index) of the warm start
        self._mismatch, self._nodes = 0.0, 0

    def _warm_sequence(self, x, x_ss, u_ss):
        """Warm-start plan (N, m): four moves on the sticky valves, u_ss elsewhere."""
        from .warmstart import four_move_sequence, optimal_four_moves

        law, m = self.valve, self.model.m
        U = np.tile(np.asarray(u_ss, float), (self.N, 1))
        for j in self.sticky:
            fs, fd, M = (float(np.broadcast_to(v, (m,))[j]) for v in (law.fs, law.fd, law.M))
            if self.warm_start == "optimization":
                seq = optimal_four_moves(x[j], x_ss[j], fs, fd, M)
                U[:4, j], U[4:, j] = seq, seq[-1]
            else:
                U[:, j] = four_move_sequence(self.v_prev[j], x[j], x_ss[j], fs, fd, M,
                                             self.a, self.N)
        return np.clip(U, *law.limits)

    def _new_target(self, x_ss):
        return self._ws is None or np.abs(self._ws[0] - x_ss[self.sticky]).max() > 0.05

    def _optimize(self, x, d, x_ss, u_ss):
        from .warmstart import plan_modes

        law, m = self.valve, self.model.m
        if self.pure:               # scenario 2: the warm start alone, open loop
            if self._new_target(x_ss):
                # (23) always opens with a kick of a fS: only when the valve is off target
                off = np.abs(x[self.sticky] - x_ss[self.sticky]).max() > 0.05
                seq = (self._warm_sequence(x, x_ss, u_ss) if off else
                       np.tile(np.where(np.isin(np.arange(m), self.sticky), self.v_prev,
                                        u_ss), (self.N, 1)))
                self._ws = (x_ss[self.sticky].copy(), seq, 0)
            tgt, seq, i = self._ws
            self._ws = (tgt, seq, i + 1)
            U = seq[min(i, len(seq) - 1):]
            return np.vstack([U, np.tile(U[-1], (self.N - len(U), 1))]), "warm_start"
        self._dyn.update(x, d, self.plan)
        seeds = [shifted(self.plan)]
        if self.warm_start is not None and self._new_target(x_ss):
            self._ws = (x_ss[self.sticky].copy(), None, 0)
            seeds.insert(0, self._warm_sequence(x, x_ss, u_ss))
        if self.bnb is not None:
            seed = None
            for U in seeds:            # the first seed whose modes fit the window
                modes = plan_modes(law, x[:m], U)[:, self.sticky]
                if np.all(modes[self._Nb:] == 0):
                    seed = {(i, j): modes[i, j] for i in range(self._Nb)
                            for j in range(len(self.sticky))}
                    break
            X, U, _, info = self.bnb.solve(x, self.v_prev, x_ss, u_ss, seed)
            if X is None:
                raise SolverError("branch and bound: no feasible plan")
            status, self._nodes = info["status"], info["nodes"]
        else:
            X, U, res = self.dynamic.solve(x, self.v_prev, x_ss, u_ss)
            status, self._nodes = res.status, 0
        if self._free_first:
            U = self._center_first_move(U, X, x[:m])
        # the plan must be what the valve law does with it
        chi = law.simulate(U, x[:m]) if m > 1 else law.simulate(U[:, 0], x[0])[:, None]
        self._mismatch = float(np.abs(chi - X[1:, :m]).max())
        return U, status

    def _center_first_move(self, U, X, chi_prev):
        """Among the optimal plans, the one whose first move keeps a valve planned to
        stick at its position.

        The revised cost (25) does not weigh u, so while a valve sticks its input may
        lie anywhere in the stick band that keeps the rest of the plan feasible: the
        optimum is not unique, and which point a solver returns decides what a valve
        with a larger fS than modelled does (an active-set solver picks the band edge,
        where such a valve slips; an interior-point solver the middle). Here u_0 of
        such a valve moves to chi_{-1}, or as near as the bounds on u, Delta u (from
        u_prev and to u_1) and the band allow: the cost and the plan's feasibility
        are unchanged."""
        U = U.copy()
        (u_min, u_max), (du_min, du_max) = self.dynamic.u_bounds, self.dynamic.du_bounds
        for j in self.sticky:
            if abs(X[1, j] - chi_prev[j]) > 1e-9:          # a slip: u_0 sets chi_0
                continue
            c, b = chi_prev[j], self._stick_band[j]
            left = max(u_min[j], c - b, self.v_prev[j] + du_min[j],
                       U[1, j] - du_max[j] if len(U) > 1 else -np.inf)
            right = min(u_max[j], c + b, self.v_prev[j] + du_max[j],
                        U[1, j] - du_min[j] if len(U) > 1 else np.inf)
            if left <= right:
                U[0, j] = min(max(c, left), right)
        return U

    def _extra_info(self):
        return dict(valve_mismatch=self._mismatch, nodes=self._nodes)


class _AtRest:
    """Model (9) at a valve equilibrium, for the target (22): sticky valves at rest
    (chi+ = chi, the band constraint keeps |u - chi| <= fS), healthy ones at chi = u."""

    linear = False

    def __init__(self, model):
        self.model = model
        self.n, self.m, self.p, self.nd, self.C = model.n, model.m, model.p, model.nd, model.C
        self.healthy = np.broadcast_to(model.valve.healthy, (model.m,))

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
