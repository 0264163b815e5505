"""The stiction-embedding MPC (Figure 3): valves inside the prediction model (9).

The valve modes of (5) are binaries (:mod:`.hybrid`), so the dynamic optimizer is a
mixed-integer QP solved to global optimality, the alternative to the paper's NLP; the
target is (22), the cost (19) or (25), the warm starts (20)-(24).
"""
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from ..processes import as_process
from ..valves import HeStiction
from .adapt import FrictionLearner, FrictionState
from .controllers import ControllerState, OffsetFreeMPC
from .dynamic import DynamicOptimizer, PlanResult, shifted
from .errors import TargetError
from .estimator import ValveEKF
from .hybrid import EPS, HybridValveDynamics, ModeBranchAndBound
from .models import EmbeddingModel, FrictionModel
from .status import Status
from .target import rest_target
from .warmstart import WarmStart, plan_modes

__all__ = ["StictionEmbeddingMPC", "PureWarmStartMPC", "EmbeddingState"]


@dataclass
class EmbeddingState(ControllerState):
    """:class:`~.controllers.ControllerState` plus what the SE-MPC carries.

    Attributes
    ----------
    est, v_prev, plan, target, last, k : object
        As :class:`~.controllers.ControllerState`.
    """

    warm_target: np.ndarray = None    #: valve targets of the last warm start
    mismatch: float = 0.0             #: last plan against the valve law, max |dchi|
    warm_seq: np.ndarray = None       #: pure warm start: the sequence in progress
    warm_index: int = 0               #: pure warm start: its next move
    friction: FrictionState = None    #: the friction learner's memory
    fd: np.ndarray = None             #: fD_hat of the sticky valves, as learned
    held: bool = False                #: the last target kept the sticky valves at rest
    d_target: np.ndarray = None       #: the disturbance estimate the target uses (filtered)


#: node-QP tolerances: a plan's valve positions within 1e-6 of the valve law's (an
#: active set meets its active rows exactly; an interior point only to its tolerance)
_NODE_TOLERANCES = {"clarabel": {"tol_feas": 1e-10, "tol_gap_abs": 1e-10,
                                 "tol_gap_rel": 1e-10}}


class StictionEmbeddingMPC(OffsetFreeMPC):
    """Stiction-embedding MPC: model (9), valves inside the prediction, as a MIQP.

    The valve modes of (5) are binaries (:mod:`.hybrid`), so the dynamic optimizer is a
    mixed-integer QP solved to global optimality, the alternative to the paper's NLP.
    The target is (22): the valve at rest, |u_ss - chi_ss| <= fS, inside its travel.
    Every plan is re-simulated through the valve law and the largest mismatch with the
    planned positions is reported in ``last.valve_mismatch`` (never hidden).

    By default the controller is made for a plant, where friction, measurements and
    model are not exact (see the README, "The robust SE"): plans stick and slip with
    margins on the stick-band edge, the estimator knows when a valve can move
    (:class:`~.estimator.ValveEKF`), a valve off its target by less than the
    estimate's uncertainty is left at rest, a valve does not slip again before its
    last landing has been seen, and every landing measures fD (and a slip that did not
    happen, fS). :meth:`paper` builds the paper's formulation instead.

    Parameters
    ----------
    process : Process or discrete python-control system
        Nonlinear (re-linearized along the previous plan each sample) or linear.
    valve : HeStiction
        The controller's valve model (fS_hat, fD_hat, M); healthy valves get no binaries.
    N : int
        Horizon.
    Q : array_like (m + n, m + n)
        Weight on z = [chi, xi]; heavy on the valve positions (Section 3.2).
    x0, u0 : array_like
        Initial estimate of z = [chi_{-1}, xi_0] and previous input.
    Nb : int, optional
        Switching horizon (binaries in the first Nb steps, valve held stuck after).
        Default min(N, 5), by measurement on the tank (README).
    cost : {"revised", "standard"}, default "revised"
        "revised" is (25): Q_s on the valve-position rate, no R and S (giving them is
        an error); "standard" is (19) with R and S (giving Qs is an error).
    Qs : array_like (m, m), optional
        Weight of (25), required by the revised cost.
    R, S : array_like (m, m), optional
        Weights of (19), standard cost only.
    a : float, default 2.5
        Delta u bounds -/+ a fS on the sticky valves (a > 2).
    warm_start : {None, "four_move", "optimization"}, default None
        Seed of the search: the previous plan (always) and, at a new target, the
        four-move sequence (23)/(24) or the solution of (20)-(21).
    miqp : {"bnb", "scip"}, default "bnb"
        Our branch and bound over the modes on the compiled convex-hull relaxation
        (node QPs condensed and solved by DAQP by default; ``solver="clarabel"`` for
        the sparse interior-point nodes), or SCIP through cvxpy (open-source
        reference; ``solver`` does not apply to it).
    time_limit : float, default 4.0
        Seconds per solve, below the sample time; the best incumbent (checked through
        the valve law) is used when it is reached, and the status says so.
    valve_tail : float, default 1e6
        Terminal weight on (chi_N - chi_ss)^2 of the sticky valves, added to Q_N. A
        valve at rest off its target stays there for ever, a cost no finite horizon
        sees: without it the global optimum keeps small offsets that would take two
        slips to remove. 0: the paper's V_f.
    friction_tolerance : float, default 0.25
        How far the friction may be off, as a fraction of fS_hat: it sets the margins
        (below), the prior uncertainty of fD (``tolerance * fS``) and how far fS_hat
        is raised after a slip that did not happen. 0 with ``adapt=False`` and
        ``estimator="ekf"`` is the paper's exact-friction controller.
    stick_margin, slip_margin : float or array_like (m_sticky,), optional
        Plans stick with |e| <= fS - stick_margin and slip with |e| >= fS +
        slip_margin (e = u - chi_prev). Default ``2 * tolerance * fS`` and
        ``tolerance * fS`` (at least 1e-3, the strict inequality of (5)).
    estimator : {"valve", "ekf"}, default "valve"
        :class:`~.estimator.ValveEKF` (valve noise only when a valve slips, a slow
        disturbance), or the paper's EKF on model (9) (``ekf_Q`` applies to both).
    hold : float or None, default 3.0
        Sticky valves stay at rest when the target with them pinned misses the set
        point by at most `hold` standard deviations of the measurement noise the
        estimator knows (sqrt(R_kf)) on every output. None: the target is always free
        (the paper).
    adapt : bool, default True
        Learn fD from the landings (a state of :class:`~.estimator.ValveEKF`) and fS
        from slips that did not happen (:class:`~.adapt.FrictionLearner`), within
        [0, fS] and the travel.
    settle : int, default 5
        After a slip the valve does not slip again before its landing has been seen
        (the estimate's standard deviation of its position below a quarter of the
        slip margin), for at most `settle` samples; also how long a "no slip"
        hypothesis is tested.
    slip_price : float, default 0
        Cost of one planned slip (a slip wears the valve), in units of the objective.
    target_filter : float in (0, 1], default 0.1
        The target sees the disturbance estimate through a first-order filter that
        moves this fraction of the way each sample (time constant about
        1 / target_filter samples); the plan sees the estimate itself. Under a model
        error every slip shakes the estimate, and a target that follows the shake
        sends the next slip where the transient says: the valve hunts. 1: the target
        follows the estimate (the paper).
    N, Q, x0, u0, QN, Qss, Rss, bounds, EKF tuning, solver : see
        :class:`~.controllers.OffsetFreeMPC` (keywords only).

    Examples
    --------
    >>> from stictiontools import HeStiction, third_order_plant
    >>> P = third_order_plant()
    >>> z0 = np.r_[50.0, np.linalg.solve(np.eye(3) - P.A, P.B[:, 0] * 50.0)]
    >>> Q = np.diag([1.0, 1.0, 1e-6, 1e-6])
    >>> se = StictionEmbeddingMPC(P, HeStiction(5.0, 2.0), N=10, Q=Q, Qs=np.eye(1),
    ...                           x0=z0, u0=[50.0])
    >>> u = se.step(P.h(z0[1:]), [60.0])
    >>> bool(abs(u[0] - 50.0) > 5.0), se.last.status.ok   # it slips at once
    (True, True)
    """

    _state_type = EmbeddingState

    def __init__(self, process, valve, *, N, Q, x0, u0, Nb=None, cost="revised", Qs=None,
                 R=None, S=None, a=2.5, warm_start=None, miqp="bnb", time_limit=4.0,
                 valve_tail=1e6, friction_tolerance=0.25, stick_margin=None,
                 slip_margin=None, estimator="valve", hold=3.0, adapt=True, settle=5,
                 slip_price=0.0, target_filter=0.1, solver=None, solver_opts=None,
                 **kwargs):
        if not isinstance(valve, HeStiction):
            raise TypeError("valve must be a HeStiction (the controller's valve model)")
        if not a > 2:
            raise ValueError(f"a must be > 2 (got {a!r})")
        if cost == "revised":
            if R is not None or S is not None:
                raise ValueError("R and S are not used by the revised cost (25): weigh "
                                 "the valve moves with Qs, or use cost='standard'")
            if Qs is None:
                raise ValueError("the revised cost (25) needs Qs")
        elif cost == "standard":
            if Qs is not None:
                raise ValueError("Qs belongs to the revised cost (25): with "
                                 "cost='standard' weigh u with R and S")
        else:
            raise ValueError(f"cost must be 'revised' or 'standard' (got {cost!r})")
        if miqp not in ("bnb", "scip"):
            raise ValueError(f"miqp must be 'bnb' or 'scip' (got {miqp!r})")
        if miqp == "scip" and (solver is not None or solver_opts is not None):
            raise ValueError("solver and solver_opts choose the node QP solver of "
                             "miqp='bnb'; SCIP solves the whole MIQP (use time_limit)")
        if estimator not in ("valve", "ekf"):
            raise ValueError(f"estimator must be 'valve' or 'ekf' (got {estimator!r})")
        for name, val in (("time_limit", time_limit),):
            if not val > 0:
                raise ValueError(f"{name} must be > 0 seconds (got {val!r})")
        for name, val in (("slip_price", slip_price), ("friction_tolerance",
                                                       friction_tolerance)):
            if not val >= 0:
                raise ValueError(f"{name} must be >= 0 (got {val!r})")
        if not 0 < target_filter <= 1:
            raise ValueError(f"target_filter must be in (0, 1] (got {target_filter!r})")
        self.target_filter = float(target_filter)
        if hold is not None and not hold > 0:
            raise ValueError(f"hold must be > 0 standard deviations, or None (got {hold!r})")
        if isinstance(settle, bool) or int(settle) != settle or settle < 1:
            raise ValueError(f"settle must be an integer >= 1 samples (got {settle!r})")
        process = as_process(process)
        model = EmbeddingModel(valve, process)
        v = self._prior = model.valves
        self.valve, self.a, self.sticky = valve, a, v.sticky
        self.cost, self.miqp, self.time_limit = cost, miqp, float(time_limit)
        self.Nb = min(N, 5) if Nb is None else Nb
        self.tolerance, self.hold, self.estimator = float(friction_tolerance), hold, estimator
        fs = v.fs[v.sticky]
        if np.any(fs <= EPS):
            raise ValueError(f"fS of a sticky valve must exceed the least stick margin "
                             f"{EPS} (got fs = {fs.tolist()}): below it, call the valve "
                             "healthy (fs = fd = 0)")
        self._margin_rule = (stick_margin, slip_margin)
        self._margins = self._margins_for(fs)
        if np.any(fs - self._margins[0] <= 0):
            raise ValueError(f"the stick margin {self._margins[0].tolist()} leaves no "
                             f"stick band for fS = {fs.tolist()}: use fS > the margin")
        settle_sd = 0.25 * self._margins[1] if len(fs) else np.ones(0)
        self.learner = FrictionLearner(v, self.tolerance,
                                       float(np.min(settle_sd)) if len(fs) else 1.0,
                                       settle, adapt)
        self.adapt = adapt
        self._valve_tail, self._Qs = valve_tail, Qs
        self.price = cp.Parameter(nonneg=True, value=float(slip_price), name="slip_price")
        band = np.where(v.healthy, np.inf, a * v.fs)
        kwargs.setdefault("du_min", -band)
        kwargs.setdefault("du_max", band)
        if miqp == "scip":
            solver, solver_opts = "cvxpy", dict(solver=cp.SCIP,
                                                scip_params={"limits/time": time_limit})
        elif solver is None:
            # node QPs: condensed, DAQP warm-started from node to node (README:
            # 0.23-0.94x Clarabel's time on the tank, 0.45-0.54x on the SISO plant)
            solver = "daqp"
        if miqp == "bnb":
            # a node fixes a mode as lo = hi on a mode variable, and z <= E d turns the
            # solver's feasibility tolerance on d into a valve move of E times it
            solver_opts = {**_NODE_TOLERANCES.get(solver, {}), **(solver_opts or {})}
        self.warm = None if warm_start is None else WarmStart(warm_start, v, a, N)
        self.model = model
        super().__init__(model, N=N, Q=Q, x0=x0, u0=u0, R=R, S=S, solver=solver,
                         solver_opts=solver_opts, **kwargs)
        self.bnb = None
        if miqp == "bnb" and isinstance(self.dynamic, DynamicOptimizer):
            Qs_ = None if Qs is None else np.asarray(Qs, float)
            diag = Qs_ is not None and np.allclose(Qs_, np.diag(np.diag(Qs_)))
            self.bnb = ModeBranchAndBound(self.dynamic, time_limit,
                                          np.diag(Qs_)[self.sticky] if diag else None,
                                          price=self.price)

    def _margins_for(self, fs):
        """(stick, slip) margins for static frictions `fs` of the sticky valves: given
        ones, or 2 tolerance fS and tolerance fS; at least EPS, and a stick band left."""
        out = []
        for given, k in zip(self._margin_rule, (2.0, 1.0)):
            mg = k * self.tolerance * fs if given is None else np.broadcast_to(
                np.asarray(given, float), fs.shape)
            out.append(np.maximum(EPS, mg))
        out[0] = np.minimum(out[0], np.maximum(fs - EPS, EPS)) if self._margin_rule[0] \
            is None else out[0]
        return tuple(out)

    @classmethod
    def paper(cls, process, valve, **kwargs):
        """The paper's formulation on our MIQP: exact friction assumed (margins of
        1e-3 only), the paper's EKF on model (9), free targets on the unfiltered
        disturbance, no adaptation. The terminal valve weight, the MIQP and the
        first-move centering stay ours."""
        kw = dict(friction_tolerance=0.0, estimator="ekf", hold=None, adapt=False,
                  target_filter=1.0)
        kw.update(kwargs)
        return cls(process, valve, **kw)

    def _extra_weights(self):
        return dict(Qs=self._Qs, valve_tail=self._valve_tail or None)

    def _estimator(self, x0, Q, R, P0, gate):
        if self.estimator == "ekf":
            return super()._estimator(x0, Q, R, P0, gate)
        fd_sd = self.tolerance * self.model.valves.fs[self.sticky] if self.adapt \
            else np.zeros(len(self.sticky))
        return ValveEKF(FrictionModel(self.valve, self.model.process), x0,
                        np.maximum(fd_sd, 1e-6), Q=Q, R=R, P0=P0, gate=gate)

    def _initial_state(self, x0, u0):
        return dict(super()._initial_state(x0, u0),
                    friction=self.learner.initial(self.model.valves.fs[self.sticky],
                                                  self.model.p),
                    fd=self.model.valves.fd[self.sticky].copy())

    def reset(self, x0, u0, d0=None):
        self._apply_friction(self._prior.fs[self.sticky], self._prior.fd[self.sticky])
        super().reset(x0, u0, d0)

    def _build_target(self, Qss, Rss, bnd):
        solver, opts = self._target_solver
        band = self.model.valves.fs[self.sticky] - self._margins[0]
        return rest_target(self.model, band, Qss=Qss, Rss=Rss, solver=solver,
                           solver_opts=opts, **bnd)

    def _build_dynamic(self, kw):
        N, Q = kw.pop("N"), kw.pop("Q")
        self._dyn = HybridValveDynamics(self.model, N, self.Nb,
                                        relaxed=self.miqp == "bnb",
                                        stick_margin=self._margins[0],
                                        slip_margin=self._margins[1])
        return DynamicOptimizer(self.model, N, Q, Qs=self._Qs, dynamics=self._dyn,
                                tail=(self.sticky, self._valve_tail),
                                extra_cost=lambda: self.price * self._dyn.slips(), **kw)

    # ---- the valve model the controller believes in --------------------------------
    def _apply_friction(self, fs_S, fd_S):
        """Put fS_hat, fD_hat of the sticky valves into every part that uses them."""
        v = self.model.valves
        fs, fd = v.fs.copy(), v.fd.copy()
        fs[self.sticky], fd[self.sticky] = fs_S, np.minimum(fd_S, fs_S)
        if np.array_equal(fs, v.fs) and np.array_equal(fd, v.fd):
            return
        law = HeStiction(fs, fd, v.M, v.limits)
        self.valve = law
        self.model.set_valve(law)
        if isinstance(self.ekf.model, FrictionModel):
            self.ekf.model.set_valve(law)
        v = self.model.valves
        stick, slip = self._margins_for(fs[self.sticky])
        if hasattr(self, "_dyn"):
            self._dyn.set_valves(v, stick_margin=stick, slip_margin=slip)
        self.target.band.value = fs[self.sticky] - stick
        if self.warm is not None:
            self.warm.valves = v

    def restore(self, snap):
        super().restore(snap)
        self._apply_friction(self.state.friction.fs, self.state.fd)

    def _estimated(self, x, d, y):
        """Test the "no slip" hypotheses, then move the learned fD offsets into the
        valve model; the target and the plan see the input disturbance only."""
        st, m = self.state, self.model.m
        if not isinstance(self.ekf, ValveEKF):
            return x, d
        fr = st.friction
        self.learner.quality(fr, self.ekf.last.nis)
        if self.adapt and self.learner.test(fr, self.ekf, y, st.k):
            st.est = self.ekf.state
        self.ekf.learning = self.adapt and self.learner.trusts(fr, self.model.p,
                                                               st.est.d[:m])
        est = st.est
        fd = self.model.valves.fd[self.sticky]
        new = np.clip(fd + est.d[m:], 0.0, fr.fs)
        for h in fr.hypotheses:              # their offsets were relative to the old fD
            h.est.d[m:] -= new - fd
        est.d[m:] = 0.0
        self._apply_friction(fr.fs, new)
        st.fd = self.model.valves.fd[self.sticky].copy()
        return est.x, est.d[:m]

    def _applying(self, v, u):
        st = self.state
        if isinstance(self.ekf, ValveEKF):
            self.learner.record(st.friction, self.ekf, u, st.k, self.model.law)
            self.learner.advance(st.friction, self.ekf, u)

    def _solve_target(self, y_sp, d):
        """The target (22); with `hold`, sticky valves at rest stay where they are
        when that costs no more than `hold` times the measurement noise the estimator
        knows (sqrt of R_kf) on any output: the target is then solved with them
        pinned, and noise-sized target wander buys no slip. Both see the disturbance
        through `target_filter`."""
        st = self.state
        if self.target_filter < 1 and st.d_target is not None:
            d = st.d_target + self.target_filter * (np.asarray(d, float) - st.d_target)
        st.d_target = d = np.array(d, float)
        self.target.pin()
        free = super()._solve_target(y_sp, d)
        st.held = False
        S = self.sticky
        if self.hold is None or not len(S):
            return free
        lo, hi = self.model.valves.limits
        self.target.pin(S, np.clip(st.est.x[S], lo, hi))
        try:
            pinned = self.target.solve(y_sp, d, guess=(free.x, free.u))
        except TargetError:
            return free
        finally:
            self.target.pin()
        offset = np.abs(self.model.C @ pinned.x - np.asarray(y_sp, float))
        if np.any(offset > self.hold * np.sqrt(np.diag(self.ekf.R))):
            return free
        st.held = True
        return pinned

    # ---- one sample ---------------------------------------------------------------
    def _seeds(self, x, target):
        """Incumbent plans for the search: the warm start at a new target, then the
        shifted previous plan."""
        st = self.state
        seeds = [shifted(st.plan)]
        if self.warm is not None:
            new, st.warm_target = self.warm.is_new(st.warm_target, target.x)
            if new:
                seeds.insert(0, self.warm.sequence(st.v_prev, x, target.x, target.u))
        return seeds

    def _plan(self, x, d, target):
        st, m = self.state, self.model.m
        self._dyn.update(x, d, st.plan)
        seeds = self._seeds(x, target)
        if self.bnb is not None:
            seed = None
            for U in seeds:            # the first seed whose modes fit the window
                modes = plan_modes(self.model.law, x[:m], U)[:, self.sticky]
                if np.all(modes[self.Nb:] == 0):
                    seed = {(i, j): modes[i, j] for i in range(self.Nb)
                            for j in range(len(self.sticky))}
                    break
            # while fD is being learned, a valve waits for its landing to be seen
            stuck = self.learner.unsettled(st.friction, st.est) \
                if isinstance(self.ekf, ValveEKF) and self.ekf.learning else []
            plan = self.bnb.solve(x, st.v_prev, target.x, target.u, seed, stuck=stuck)
        else:
            plan = self.dynamic.solve(x, st.v_prev, target.x, target.u)
        if self.cost == "revised":
            plan.U = self._center_first_move(plan.U, plan.X, x[:m])
        # the plan must be what the valve law does with it
        chi = self.model.law.simulate(plan.U, x[:m])
        st.mismatch = float(np.abs(chi - plan.X[1:, :m]).max())
        return plan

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
        v_prev = self.state.v_prev
        for i, j in enumerate(self.sticky):
            if abs(X[1, j] - chi_prev[j]) > 1e-9:          # a slip: u_0 sets chi_0
                continue
            c, b = chi_prev[j], self._dyn.stick_band.value[i]
            left = max(u_min[j], c - b, v_prev[j] + du_min[j],
                       U[1, j] - du_max[j] if len(U) > 1 else -np.inf)
            right = min(u_max[j], c + b, v_prev[j] + du_max[j],
                        U[1, j] - du_min[j] if len(U) > 1 else np.inf)
            if left <= right:
                U[0, j] = min(max(c, left), right)
        return U

    def _extra_info(self):
        return dict(valve_mismatch=self.state.mismatch)


class _NoOptimizer:
    """Stands in for the dynamic optimizer of a controller that does not plan."""

    def __init__(self, N, u_bounds, du_bounds):
        self.N, self.u_bounds, self.du_bounds = N, u_bounds, du_bounds


class PureWarmStartMPC(StictionEmbeddingMPC):
    """Scenario 2 of Figure 12: the warm start (23)/(24) alone, open loop.

    The SE-MPC's estimator and target (22); at each new valve target the four-move
    sequence is applied move by move (when the valve is off target; (23) always opens
    with a kick of a fS), with no dynamic optimizer.

    Parameters
    ----------
    process, valve, N, Q, x0, u0, ... : see :class:`StictionEmbeddingMPC`
        (``warm_start`` is always "four_move").
    """

    def __init__(self, process, valve, **kwargs):
        kwargs["warm_start"] = "four_move"
        for k, v in dict(friction_tolerance=0.0, estimator="ekf", hold=None,
                         adapt=False, target_filter=1.0).items():
            kwargs.setdefault(k, v)
        super().__init__(process, valve, **kwargs)

    def _build_dynamic(self, kw):
        from ._qp import bounds
        m = self.model.m
        return _NoOptimizer(kw["N"], bounds("u", kw.get("u_min"), kw.get("u_max"), m),
                            bounds("du", kw.get("du_min"), kw.get("du_max"), m))

    def _plan(self, x, d, target):
        st, m, N, S = self.state, self.model.m, self.N, self.sticky
        new, st.warm_target = self.warm.is_new(st.warm_target, target.x)
        if new:
            off = np.abs(x[S] - target.x[S]).max() > 0.05
            st.warm_seq = (self.warm.sequence(st.v_prev, x, target.x, target.u) if off else
                           np.tile(np.where(np.isin(np.arange(m), S), st.v_prev,
                                            target.u), (N, 1)))
            st.warm_index = 0
        U = st.warm_seq[min(st.warm_index, N - 1):]
        st.warm_index += 1
        U = np.vstack([U, np.tile(U[-1], (N - len(U), 1))])
        return PlanResult(np.full((N + 1, self.model.n), np.nan), U, "warm_start", np.nan, 0.0, 0)

    def _plan_status(self, status, plan):
        return status.worse(Status.OK, "pure warm start (24)", nodes=0)
