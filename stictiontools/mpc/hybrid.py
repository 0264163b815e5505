"""The valve law (5) as mixed-integer constraints: the stiction-embedding MPC's model (9).

Per sticky valve and step, the move depends only on e = u_i - chi_{i-1}: slip up
(e > fS, dchi = M(e - fD)), slip down (e < -fS, dchi = M(e + fD)) or stick. Its convex
hull uses binaries d_up, d_dn and continuous z_up, z_dn (NOTES.md):
    (fS + eps) d_up <= z_up <= E d_up,        -E d_dn <= z_dn <= -(fS + eps) d_dn,
    |e - z_up - z_dn| <= (fS - eps) (1 - d_up - d_dn),   d_up + d_dn <= 1,
    chi_i - chi_{i-1} = M (z_up - fD d_up) + M (z_dn + fD d_dn),
with E the valve travel range (the tightest bound on |e| that u, chi in range allow).
The strict inequalities of (5) become margins of eps on both sides of |e| = fS, so a
plan never sits on the band edge where the real valve would jump by M (fS - fD).
Binaries exist only in the first Nb steps; after them the valve is held stuck.
"""
import time

import cvxpy as cp
import numpy as np

from .._checks import as_int
from ._qp import assign
from .dynamic import shifted

__all__ = ["HybridValveDynamics", "ModeBranchAndBound", "EPS"]

#: margin on each side of the stick-band edge |e| = fS (in % of travel)
EPS = 1e-3


class HybridValveDynamics:
    """Model (9) for the dynamic optimizer: hybrid valves followed by the process.

    The state is z = [chi_{i-1}, xi_i]; the process part is x_{i+1} = A_i xi_i +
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
    """

    def __init__(self, model, N, Nb=None, relaxed=False, eps=EPS):
        self.model, self.N = model, N
        self.Nb = N if Nb is None else as_int("Nb", Nb, 1)
        if self.Nb > N:
            raise ValueError(f"Nb must be <= N = {N} (got {Nb})")
        law = model.valve
        m = model.m
        self.fs = np.broadcast_to(law.fs, (m,)).astype(float)
        self.fd = np.broadcast_to(law.fd, (m,)).astype(float)
        self.M = np.broadcast_to(law.M, (m,)).astype(float)
        self.lo, self.hi = law.limits
        self.sticky = np.flatnonzero(~np.broadcast_to(law.healthy, (m,)))
        self.healthy = np.flatnonzero(np.broadcast_to(law.healthy, (m,)))
        self.eps, self.relaxed = eps, relaxed
        proc = model.process
        self.ltv = not proc.linear
        n, ms = proc.n, len(self.sticky)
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
        if self.ltv:
            self.A = [cp.Parameter((n, n), name=f"A{i}") for i in range(N)]
            self.B = [cp.Parameter((n, m), name=f"B{i}") for i in range(N)]
            self.c = [cp.Parameter(n, name=f"c{i}") for i in range(N)]
        else:
            self.c = cp.Parameter(n, name="c")

    @property
    def keep(self):
        """Decision variables besides the inputs (for a condensing QP solver)."""
        return [self.d_up, self.d_dn, self.z_up, self.z_dn] if len(self.sticky) else []

    def free(self):
        """Relaxed mode: every mode variable in [0, 1]."""
        for p, v in ((self.lo_up, 0.0), (self.lo_dn, 0.0), (self.hi_up, 1.0), (self.hi_dn, 1.0)):
            p.value = np.full(p.shape, v)

    def constraints(self, X, U):
        m, N, Nb, S = self.model.m, self.N, self.Nb, self.sticky
        proc = self.model.process
        chi_prev, chi = X[:-1, :m], X[1:, :m]
        cons = [X[:, :m] >= self.lo, X[:, :m] <= self.hi]
        if len(self.healthy):
            cons.append(chi[:, self.healthy] == U[:, self.healthy])
        if len(S):
            fs, fd, M = self.fs[S], self.fd[S], self.M[S]
            E = self.hi - self.lo
            e = U[:Nb, S] - chi_prev[:Nb, S]
            du, dd, zu, zd = self.d_up, self.d_dn, self.z_up, self.z_dn
            ones = np.ones((Nb, 1))
            fs_, fd_, M_ = (ones @ v[None, :] for v in (fs, fd, M))
            # |r| <= c written as two rows: abs() would add a variable per entry
            r, c = e - zu - zd, cp.multiply(fs_ - self.eps, 1 - du - dd)
            cons += [cp.multiply(fs_ + self.eps, du) <= zu, zu <= E * du,
                     -E * dd <= zd, zd <= -cp.multiply(fs_ + self.eps, dd),
                     r <= c, -r <= c, du + dd <= 1,
                     chi[:Nb, S] - chi_prev[:Nb, S]
                     == cp.multiply(M_, zu - cp.multiply(fd_, du))
                     + cp.multiply(M_, zd + cp.multiply(fd_, dd))]
            if self.relaxed:
                cons += [du >= self.lo_up, du <= self.hi_up, dd >= self.lo_dn, dd <= self.hi_dn]
            if Nb < N:
                rest = U[Nb:, S] - chi_prev[Nb:, S]
                band = np.ones((N - Nb, 1)) @ (fs - self.eps)[None, :]
                cons += [chi[Nb:, S] == chi_prev[Nb:, S], rest <= band, -rest <= band]
        xi = X[:, m:]
        if self.ltv:
            cons += [xi[i + 1] == self.A[i] @ xi[i] + self.B[i] @ chi[i] + self.c[i]
                     for i in range(N)]
        else:
            cons.append(xi[1:].T == proc.A @ xi[:-1].T + proc.B @ chi.T
                        + cp.reshape(self.c, (proc.n, 1), order="F") @ np.ones((1, N)))
        return cons

    def update(self, x, d, plan):
        """Process part at disturbance d: along the previous plan, shifted (RTI)."""
        m, proc = self.model.m, self.model.process
        if not self.ltv:
            self.c.value = proc.B @ d
            return
        U = shifted(plan)
        chi, xi = x[:m], x[m:]
        for i in range(self.N):
            chi = self.model.valve.step(chi, U[i])
            A, B = proc.jacobians(xi, chi + d)
            xi_next = proc.f(xi, chi + d)
            assign(self.A[i], A)
            assign(self.B[i], B)
            assign(self.c[i], xi_next - A @ xi - B @ chi)
            xi = xi_next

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
    M (fS + eps - fD), which the valve-rate weight Q_s of (25) prices. Otherwise its
    bound is the convex-hull relaxation (the same compiled QP, free modes in [0, 1]);
    a relaxation with integral modes is that subtree's optimum. The incumbent starts
    from the seed plan (the shifted previous plan, or the warm start). Exact up to
    the QP tolerances.

    Parameters
    ----------
    optimizer : DynamicOptimizer
        Built with ``HybridValveDynamics(..., relaxed=True)``.
    time_limit : float
        Seconds; when reached the best incumbent is returned (status "time_limit").
    slip_cost : array_like (m_sticky,), optional
        Least cost of one slip of each sticky valve (default from Q_s if given).
    """

    def __init__(self, optimizer, time_limit=4.0, slip_cost=None, rtol=1e-7, atol=1e-9):
        self.opt = optimizer
        self.dyn = optimizer.dynamics
        if not self.dyn.relaxed:
            raise ValueError("ModeBranchAndBound needs HybridValveDynamics(relaxed=True)")
        self.time_limit, self.rtol, self.atol = time_limit, rtol, atol
        self.order = [(i, j) for i in range(self.dyn.Nb)
                      for j in range(len(self.dyn.sticky))]
        ms = len(self.dyn.sticky)
        self.slip_cost = np.zeros(ms) if slip_cost is None else np.broadcast_to(
            np.asarray(slip_cost, float), (ms,))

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
        """Bound, plan and mode values of a node; None when infeasible."""
        from .compiled import SolverError
        qp, o, d = self.opt.qp, self.opt, self.dyn
        self.nodes += 1
        try:
            # the Parameters other than the node's bounds were read by the first node
            res = qp.solve({**self._bounds(fixed), **(extra or {})},
                           refresh=self.nodes == 1, write=False)
        except SolverError:
            return None
        return (res.objective, qp.value(o.X).copy(), qp.value(o.U).copy(),
                qp.value(d.d_up).copy(), qp.value(d.d_dn).copy())

    def _cheap(self, fixed):
        slips = sum(self.slip_cost[j] for (i, j), mode in fixed.items() if mode)
        return self.rest_bound + slips if slips else 0.0

    def _pruned(self, bound, best):
        return best is not None and bound >= best[0] - self.atol - self.rtol * abs(best[0])

    def solve(self, x0, u_prev, x_ss, u_ss, seed_modes=None):
        """Optimal plan; returns (X, U, modes, info) with info: status, nodes, time."""
        t0 = time.perf_counter()
        o = self.opt
        o.x0.value, o.u_prev.value = np.asarray(x0, float), np.asarray(u_prev, float)
        o.x_ss.value, o.u_ss.value = np.asarray(x_ss, float), np.asarray(u_ss, float)
        self.nodes, best = 0, None
        self.rest_bound = 0.0
        qs = self.opt.qs_scale
        if qs is not None and np.any(self.slip_cost > 0):
            node = self._relax({}, {qs: 0.0})    # everything but the valve-rate term
            if node is None:                     # the relaxation is infeasible: so is all
                return None, None, None, dict(status="infeasible", nodes=self.nodes,
                                              time=time.perf_counter() - t0)
            self.rest_bound = node[0]
        if seed_modes is not None:
            best = self._relax({k: int(seed_modes[k]) for k in self.order})
        stack = [(0, {})]              # (number of fixed pairs, fixed modes)
        status = "optimal"
        K = len(self.order)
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
                   for k in self.order[t:]):
                best = node
                continue
            children = []
            stick = dict(fixed)
            for s in range(t, K):
                k = self.order[s]
                for mode in (1, -1):
                    child = {**stick, k: mode}
                    if not self._pruned(self._cheap(child), best):
                        # most promising last (popped first): the relaxation's weight
                        children.append((up[k] if mode == 1 else dn[k], s + 1, child))
                stick[k] = 0
            children.append((1.0 - float(np.sum(up[tuple(zip(*self.order[t:]))]) +
                                         np.sum(dn[tuple(zip(*self.order[t:]))]))
                              if t < K else 1.0, K, stick))
            for _, s, child in sorted(children, key=lambda c: c[0]):
                stack.append((s, child))
        if best is None:
            return None, None, None, dict(status="infeasible", nodes=self.nodes,
                                          time=time.perf_counter() - t0)
        modes = (np.round(best[3]) - np.round(best[4])).astype(int)
        return best[1], best[2], modes, dict(status=status, nodes=self.nodes,
                                             objective=best[0],
                                             time=time.perf_counter() - t0)
