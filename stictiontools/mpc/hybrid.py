"""The valve law (5) as mixed-integer constraints: the stiction-embedding MPC's model (9).

Per sticky valve and step, the move depends only on e = u_i - chi_{i-1}: slip up
(e > fS, dchi = M(e - fD)), slip down (e < -fS, dchi = M(e + fD)) or stick. Its convex
hull uses binaries d_up, d_dn and continuous z_up, z_dn:
    s d_up <= z_up <= E d_up,        -E d_dn <= z_dn <= -s d_dn,
    |e - z_up - z_dn| <= b (1 - d_up - d_dn),   d_up + d_dn <= 1,
    chi_i - chi_{i-1} = M (z_up - fD d_up) + M (z_dn + fD d_dn),
with E the valve travel range, s = fS + (slip margin) the least |e| a plan may slip
with and b = fS - (stick margin) the largest |e| it may stick with. The strict
inequality of (5) needs margins of at least eps = 1e-3; wider margins make plans that
a valve whose fS is off by that much still follows. Binaries exist only in the first
Nb steps; after them the valve is held stuck. s, b and fD are Parameters, so an
adapted valve model needs no new problem.
"""
import time

import cvxpy as cp
import numpy as np

from .._checks import as_int
from .dynamic import AffineSteps, PlanResult, shifted
from .errors import SolverError

__all__ = ["HybridValveDynamics", "ModeBranchAndBound", "EPS"]

#: least margin on each side of the stick-band edge |e| = fS (in % of travel)
EPS = 1e-3


class HybridValveDynamics:
    """Model (9) for the dynamic optimizer: hybrid valves followed by the process.

    The state is z = [chi_{i-1}, xi_i]; the process part is xi_{i+1} = A_i xi_i +
    B_i chi_i + c_i (constant for a linear process, re-linearized along the previous
    plan for a nonlinear one). Healthy valves give chi_i = u_i and no binaries.

    Parameters
    ----------
    model : EmbeddingModel
    N : int
        Horizon.
    Nb : int, optional
        Switching horizon (binaries in the first Nb steps), 1 <= Nb <= N; default N.
    relaxed : bool, default False
        Continuous mode variables with Parameter bounds ``lo``/``hi`` in place of
        binaries: the node problem of a branch and bound (all bounds 0/1 fixed gives the
        fixed-mode QP exactly).
    stick_margin, slip_margin : float or array_like (m_sticky,), default EPS
        A plan sticks with |e| <= fS - stick_margin and slips with |e| >= fS +
        slip_margin.

    Examples
    --------
    >>> from stictiontools import HeStiction, third_order_plant
    >>> from stictiontools.mpc import EmbeddingModel
    >>> dyn = HybridValveDynamics(EmbeddingModel(HeStiction(5.0, 2.0), third_order_plant()),
    ...                           N=10, Nb=3)
    >>> dyn.d_up.shape, dyn.slip_at.value.tolist(), dyn.stick_band.value.tolist()
    ((3, 1), [5.001], [4.999])
    """

    def __init__(self, model, N, Nb=None, relaxed=False, stick_margin=EPS,
                 slip_margin=EPS):
        self.model, self.N = model, N
        self.Nb = N if Nb is None else as_int("Nb", Nb, 1)
        if self.Nb > N:
            raise ValueError(f"Nb must be <= N = {N} (got {Nb})")
        v = model.valves
        self.lo, self.hi = v.limits
        self.sticky, self.healthy = v.sticky, np.flatnonzero(v.healthy)
        self.relaxed = relaxed
        proc = model.process
        ms = len(self.sticky)
        shape = (self.Nb, ms)
        if relaxed:
            self.d_up, self.d_dn = cp.Variable(shape, name="d_up"), cp.Variable(shape, name="d_dn")
            self.lo_up, self.hi_up = cp.Parameter(shape, name="lo_up"), cp.Parameter(shape, name="hi_up")
            self.lo_dn, self.hi_dn = cp.Parameter(shape, name="lo_dn"), cp.Parameter(shape, name="hi_dn")
            self.free()
        else:
            self.d_up = cp.Variable(shape, boolean=True, name="d_up")
            self.d_dn = cp.Variable(shape, boolean=True, name="d_dn")
        self.z_up, self.z_dn = cp.Variable(shape, name="z_up"), cp.Variable(shape, name="z_dn")
        self.slip_at = cp.Parameter(ms, name="slip_at")
        self.stick_band = cp.Parameter(ms, name="stick_band")
        self.fd = cp.Parameter(ms, name="fd")
        self.set_valves(v, stick_margin, slip_margin)
        self.steps = (AffineSteps(proc.n, model.m, N) if not proc.linear else
                      AffineSteps(proc.n, model.m, N, proc.A, proc.B))

    def set_valves(self, valves, stick_margin=None, slip_margin=None):
        """Friction and margins of the sticky valves (after an adaptation too)."""
        S = self.sticky
        if stick_margin is not None:
            self.stick_margin = np.broadcast_to(np.asarray(stick_margin, float),
                                                (len(S),)).copy()
        if slip_margin is not None:
            self.slip_margin = np.broadcast_to(np.asarray(slip_margin, float),
                                               (len(S),)).copy()
        fs = valves.fs[S]
        if np.any(self.stick_margin < EPS) or np.any(self.slip_margin < EPS):
            raise ValueError(f"stick and slip margins must be >= {EPS} (the strict "
                             "inequality of (5))")
        if np.any(fs - self.stick_margin <= 0):
            raise ValueError(f"the stick margin {self.stick_margin.tolist()} leaves no "
                             f"stick band for fS = {fs.tolist()}: use fS > the margin")
        self.valves = valves
        self.M = valves.M[S]
        self.slip_at.value = fs + self.slip_margin
        self.stick_band.value = fs - self.stick_margin
        self.fd.value = valves.fd[S]

    @property
    def keep(self):
        """Decision variables besides the inputs (for a condensing QP solver)."""
        return [self.d_up, self.d_dn, self.z_up, self.z_dn] if len(self.sticky) else []

    def free(self):
        """Relaxed mode: every mode variable in [0, 1]."""
        for p, v in ((self.lo_up, 0.0), (self.lo_dn, 0.0), (self.hi_up, 1.0), (self.hi_dn, 1.0)):
            p.value = np.full(p.shape, v)

    def slips(self):
        """The number of slips in the window, as an expression (for a slip price)."""
        return cp.sum(self.d_up) + cp.sum(self.d_dn)

    def least_slip(self):
        """Smallest valve move of one slip of each sticky valve, M (s - fD)."""
        return self.M * (self.slip_at.value - self.fd.value)

    def constraints(self, X, U):
        m, N, Nb, S = self.model.m, self.N, self.Nb, self.sticky
        chi_prev, chi = X[:-1, :m], X[1:, :m]
        cons = [X[:, :m] >= self.lo, X[:, :m] <= self.hi]
        if len(self.healthy):
            cons.append(chi[:, self.healthy] == U[:, self.healthy])
        if len(S):
            E = self.hi - self.lo
            e = U[:Nb, S] - chi_prev[:Nb, S]
            du, dd, zu, zd = self.d_up, self.d_dn, self.z_up, self.z_dn
            row = lambda p, k: np.ones((k, 1)) @ cp.reshape(p, (1, len(S)), order="F")
            s_, b_, fd_ = row(self.slip_at, Nb), row(self.stick_band, Nb), row(self.fd, Nb)
            M_ = np.ones((Nb, 1)) @ self.M[None, :]
            # |r| <= c written as two rows: abs() would add a variable per entry
            r, c = e - zu - zd, cp.multiply(b_, 1 - du - dd)
            cons += [cp.multiply(s_, du) <= zu, zu <= E * du,
                     -E * dd <= zd, zd <= -cp.multiply(s_, dd),
                     r <= c, -r <= c, du + dd <= 1,
                     chi[:Nb, S] - chi_prev[:Nb, S]
                     == cp.multiply(M_, zu - cp.multiply(fd_, du))
                     + cp.multiply(M_, zd + cp.multiply(fd_, dd))]
            if self.relaxed:
                cons += [du >= self.lo_up, du <= self.hi_up, dd >= self.lo_dn, dd <= self.hi_dn]
            if Nb < N:
                rest = U[Nb:, S] - chi_prev[Nb:, S]
                band = row(self.stick_band, N - Nb)
                cons += [chi[Nb:, S] == chi_prev[Nb:, S], rest <= band, -rest <= band]
        return cons + self.steps.constraints(X[:, m:], chi)

    def update(self, x, d, plan):
        """Process part at disturbance d: along the previous plan, shifted (RTI)."""
        m, proc = self.model.m, self.model.process
        if not self.steps.ltv:
            self.steps.constant(proc.B @ d)
            return
        W = self.model.law.simulate(shifted(plan), x[:m])
        self.steps.along(lambda xi, c: proc.f(xi, c + d),
                         lambda xi, c: proc.jacobians(xi, c + d), x[m:], W,
                         batch=lambda X, C: proc.jacobians_batch(X, C + d))

    def modes(self):
        """Planned modes (Nb, m_sticky): +1 slip up, -1 slip down, 0 stick."""
        return (np.round(self.d_up.value) - np.round(self.d_dn.value)).astype(int)


class ModeBranchAndBound:
    """Global optimum of the stiction-embedding QP over the valve modes.

    Depth-first branch and bound in which a node fixes the modes of the first t
    (step, sticky valve) pairs, in time order, and its children say where the next
    slip happens: "stick until the end of the window" (a leaf), or "stick until s,
    slip up/down at s" for each later s. A child is pruned before any QP when its
    slips alone cost more than the incumbent: each slip moves the valve by at least
    M (s - fD), which the valve-rate weight Q_s of (25) prices, and pays the slip
    price, on top of a bound of the rest of the cost (one QP without those terms,
    solved only once a search passes `REST_AFTER` nodes; most samples need two or
    three nodes, and until then the rest is bounded by 0). Otherwise its bound is
    the convex-hull relaxation (the same compiled QP, free modes in [0, 1]); a
    relaxation with integral modes is that subtree's optimum. The incumbent starts from the seed plan (the shifted previous plan, or
    the warm start). Exact up to the QP tolerances.

    Parameters
    ----------
    optimizer : DynamicOptimizer
        Built with ``HybridValveDynamics(..., relaxed=True)``.
    time_limit : float, default 4.0
        Seconds; when reached the best incumbent is returned (status "time_limit").
    slip_weight : array_like (m_sticky,), optional
        Q_s of the sticky valves (diagonal), pricing the least move of a slip.
    price : cvxpy.Parameter, optional
        The objective's price per slip (its value is read at each solve).
    """

    #: nodes searched before the bound of everything but the slips is computed
    REST_AFTER = 8

    def __init__(self, optimizer, time_limit=4.0, slip_weight=None, price=None,
                 rtol=1e-7, atol=1e-9):
        self.opt = optimizer
        self.dyn = optimizer.dynamics
        if not self.dyn.relaxed:
            raise ValueError("ModeBranchAndBound needs HybridValveDynamics(relaxed=True)")
        if not time_limit > 0:
            raise ValueError(f"time_limit must be > 0 seconds (got {time_limit!r})")
        self.time_limit, self.rtol, self.atol = float(time_limit), rtol, atol
        self.order = [(i, j) for i in range(self.dyn.Nb)
                      for j in range(len(self.dyn.sticky))]
        ms = len(self.dyn.sticky)
        self.slip_weight = np.zeros(ms) if slip_weight is None else np.broadcast_to(
            np.asarray(slip_weight, float), (ms,))
        self.price = price

    def _bounds(self, fixed):
        """Mode-bound Parameter values of a node (free pairs in [0, 1])."""
        d = self.dyn
        lo_up, hi_up = np.zeros(d.lo_up.shape), np.ones(d.hi_up.shape)
        lo_dn, hi_dn = np.zeros(d.lo_dn.shape), np.ones(d.hi_dn.shape)
        for (i, j), mode in fixed.items():
            lo_up[i, j] = hi_up[i, j] = float(mode == 1)
            lo_dn[i, j] = hi_dn[i, j] = float(mode == -1)
        return {d.lo_up: lo_up, d.hi_up: hi_up, d.lo_dn: lo_dn, d.hi_dn: hi_dn}

    def _relax(self, fixed, extra=None):
        """Bound, plan and mode values of a node; None when infeasible. A leaf (every
        mode fixed) is solved once a sample: the seed's modes are often the root's."""
        qp, o, d = self.opt.qp, self.opt, self.dyn
        leaf = tuple(sorted(fixed.items())) if extra is None and len(fixed) == len(
            self.order) else None
        if leaf in self._leaves:
            return self._leaves[leaf]
        self.nodes += 1
        try:
            # the Parameters other than the node's bounds were read by the first node
            res = qp.solve({**self._bounds(fixed), **(extra or {})},
                           refresh=self.nodes == 1, write=False)
        except SolverError as exc:
            self.error = str(exc)
            node = None
        else:
            if res.fallback:
                self.fallback = res.fallback
            node = (res.objective, qp.value(o.X).copy(), qp.value(o.U).copy(),
                    qp.value(d.d_up).copy(), qp.value(d.d_dn).copy())
        if leaf is not None:
            self._leaves[leaf] = node
        return node

    def _cheap(self, fixed):
        slips = sum(self.slip_cost[j] for (i, j), mode in fixed.items() if mode)
        if not slips:
            return 0.0
        if self._rest is not None and self.nodes >= self.REST_AFTER:
            # a long search: one QP without the per-slip terms bounds the rest of
            # every node's cost (a short one would pay a QP for nothing)
            node, self._rest = self._relax(*self._rest), None
            if node is not None:
                self.rest_bound = node[0]
        return self.rest_bound + slips

    def _pruned(self, bound, best):
        return best is not None and bound >= best[0] - self.atol - self.rtol * abs(best[0])

    def solve(self, x0, u_prev, x_ss, u_ss, seed_modes=None, stuck=()):
        """Optimal plan over the valve modes.

        Parameters
        ----------
        x0, u_prev, x_ss, u_ss : array_like
            As :meth:`DynamicOptimizer.solve`.
        seed_modes : dict {(step, j): mode}, optional
            Modes of an incumbent plan (j indexes the sticky valves).
        stuck : sequence of int, optional
            Sticky valves (indices into the sticky ones) that must not slip at the
            first step.

        Returns
        -------
        PlanResult
            ``status`` "optimal" or "time_limit" (the best incumbent).

        Raises
        ------
        SolverError
            No feasible mode sequence.
        """
        t0 = time.perf_counter()
        o = self.opt
        o.set_point(x0, u_prev, x_ss, u_ss)
        self.nodes, self.fallback, self.error, best = 0, "", "", None
        self._leaves = {}
        fallbacks0 = o.qp.fallbacks
        price = 0.0 if self.price is None else float(self.price.value)
        self.slip_cost = self.slip_weight * self.dyn.least_slip() ** 2 + price
        forced = {(0, j): 0 for j in stuck}
        order = list(forced) + [k for k in self.order if k not in forced]
        self.rest_bound, self._rest = 0.0, None
        qs = self.opt.qs_scale
        if qs is not None and np.any(self.slip_cost > 0):
            # everything but the valve-rate term and the price, both counted per slip
            extra = {qs: 0.0} if self.price is None else {qs: 0.0, self.price: 0.0}
            self._rest = (forced, extra)
        if seed_modes is not None and not any(seed_modes[k] for k in forced):
            best = self._relax({k: int(seed_modes[k]) for k in order})
        stack = [(len(forced), forced)]          # (number of fixed pairs, fixed modes)
        status = "optimal"
        K = len(order)
        while stack:
            if time.perf_counter() - t0 > self.time_limit:
                status = "time_limit"
                break
            t, fixed = stack.pop()
            if self._pruned(self._cheap(fixed), best):
                continue
            node = self._relax(fixed)
            if node is None or self._pruned(node[0], best):
                continue
            up, dn = node[3], node[4]
            if all(min(abs(up[k]), abs(1 - up[k])) + min(abs(dn[k]), abs(1 - dn[k])) <= 1e-6
                   for k in order[t:]):
                # integral to 1e-6 is not integral: a mode of 1e-6 still lets the
                # valve move by up to E * 1e-6, so the leaf is solved with its modes fixed
                if t < K:
                    node = self._relax({**fixed, **{k: int(round(up[k]) - round(dn[k]))
                                                    for k in order[t:]}})
                if node is not None and not self._pruned(node[0], best):
                    best = node
                continue
            children = []
            stick = dict(fixed)
            for s in range(t, K):
                k = order[s]
                for mode in (1, -1):
                    child = {**stick, k: mode}
                    if not self._pruned(self._cheap(child), best):
                        # most promising last (popped first): the relaxation's weight
                        children.append((up[k] if mode == 1 else dn[k], s + 1, child))
                stick[k] = 0
            children.append((1.0 - float(np.sum(up[tuple(zip(*order[t:]))]) +
                                         np.sum(dn[tuple(zip(*order[t:]))]))
                              if t < K else 1.0, K, stick))
            for _, s, child in sorted(children, key=lambda c: c[0]):
                stack.append((s, child))
        if best is None:
            raise SolverError("branch and bound: no feasible plan"
                              + (" within the time limit" if status == "time_limit" else "")
                              + (f" ({self.error})" if self.error else ""))
        modes = (np.round(best[3]) - np.round(best[4])).astype(int)
        return PlanResult(best[1], best[2], status, best[0], time.perf_counter() - t0,
                          self.nodes, o.qp.fallbacks - fallbacks0, self.fallback, modes)
