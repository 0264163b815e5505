"""A cvxpy problem compiled once and re-solved from its data: the MPC's fast path.

cvxpy canonicalizes a DPP problem into min 1/2 x'Px + q'x + d s.t. A x + b in K, with
(P, q, d, A, b) affine in the Parameters. When P and A do not depend on them (linear
MPC), :class:`CompiledQP` takes the affine maps theta -> (q, d, b) from cvxpy once and
then solves each sample with a persistent solver, skipping cvxpy's 4-13 ms per call.
"""
import functools
import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .condensed import CondensedQP
from .errors import SolverError, Unfinished

__all__ = ["CompiledQP", "SolverError", "Unfinished", "QPResult", "SOLVERS", "is_condensed"]

SOLVERS = ("auto", "osqp", "clarabel", "daqp", "cvxpy")


def is_condensed(solver):
    """True for the solvers that take the problem condensed onto its decision
    variables (:mod:`.condensed`): ``"daqp"`` and ``"qpsolvers:<name>"``.

    Parameters
    ----------
    solver : str
    """
    return solver == "daqp" or str(solver).startswith("qpsolvers:")


@dataclass
class QPResult:
    """Outcome of one solve.

    ``status`` is cvxpy's word ("optimal" or "optimal_inaccurate"), ``raw_status`` the
    solver's own; ``fallback`` is empty, or why the documented fallback solver
    (Clarabel on the full data) finished the solve.

    Attributes
    ----------
    status : str
        cvxpy's status word.
    objective : float
        Optimal objective.
    solve_time : float
        Seconds.
    iterations : int
        Solver iterations.
    raw_status : str
        The solver's own status.
    fallback : str
        Why the fallback solver finished the solve, or "".
    """

    status: str
    objective: float
    solve_time: float
    iterations: int
    raw_status: str = ""
    fallback: str = ""


#: solver statuses that carry a usable point, in cvxpy's words
_STATUS = {"solved": "optimal", "Solved": "optimal", "optimal": "optimal",
           "solved inaccurate": "optimal_inaccurate", "AlmostSolved": "optimal_inaccurate",
           "optimal_inaccurate": "optimal_inaccurate"}


@functools.lru_cache(maxsize=None)
def _known_settings(solver):
    """Setting names of a solver, read from the solver itself."""
    if solver == "osqp":
        import osqp
        work = osqp.OSQP()
        one = sp.csc_matrix(np.eye(1))
        work.setup(one, np.zeros(1), one, -np.ones(1), np.ones(1), verbose=False)
        return frozenset(k for k in dir(work.settings) if not k.startswith("_"))
    if solver == "clarabel":
        import clarabel
        return frozenset(k for k in dir(clarabel.DefaultSettings()) if not k.startswith("_"))
    import daqp
    return frozenset(daqp.Model().settings)


def _check_options(solver, opts):
    """Refuse misspelled solver settings when the problem is built, not at its first
    solve (cvxpy's and qpsolvers' keywords are theirs to check)."""
    if not opts or solver not in ("osqp", "clarabel", "daqp"):
        return
    bad = sorted(set(opts) - _known_settings(solver))
    if bad:
        raise ValueError(f"solver_opts: {solver} has no setting "
                         f"{', '.join(map(repr, bad))}")


class CompiledQP:
    """Solve a DPP quadratic program repeatedly with new Parameter values.

    Parameters
    ----------
    problem : cvxpy.Problem
        A DPP problem (``problem.is_dpp()``); refused otherwise.
    solver : {"auto", "osqp", "clarabel", "daqp", "qpsolvers:<name>", "cvxpy"}, default "auto"
        ``"osqp"``/``"clarabel"`` solve the compiled data directly (persistent OSQP
        workspace updated with ``update``; Clarabel with its data updates);
        ``"daqp"`` eliminates the equality rows onto the `keep` variables and solves
        the dense rest with DAQP, warm-started while only the bounds change
        (:mod:`.condensed`); ``"qpsolvers:<name>"`` gives that condensed problem to any
        solver of qpsolvers (cold starts); ``"cvxpy"`` calls ``problem.solve`` (the
        reference path).
        ``"auto"`` picks OSQP
        when P and A do not depend on the Parameters (its factorization and warm start
        carry over: 1.95 ms a sample for the linear MPC at N = 50 against 2.5 ms with
        Clarabel) and Clarabel otherwise (new matrices each sample, where an
        interior-point method needs no warm start).
    solver_opts : dict, optional
        Passed to the solver (OSQP, Clarabel or DAQP settings, or ``problem.solve``).
    keep : list of cvxpy.Variable, optional
        For the condensed solvers: the decision variables (inputs, mode variables, slacks); every
        other variable in an equality constraint is eliminated.

    After :meth:`solve`, the Variables of `problem` hold the solution, as after
    ``problem.solve()``.

    Examples
    --------
    A two-step MPC of x+ = 0.9 x + u with |u| <= 1, compiled once and re-solved for a
    new initial state; condensed onto u (the states are eliminated) for DAQP:

    >>> import cvxpy as cp, numpy as np
    >>> x, u = cp.Variable(3), cp.Variable(2)
    >>> x0 = cp.Parameter(value=2.0)
    >>> prob = cp.Problem(cp.Minimize(cp.sum_squares(x) + cp.sum_squares(u)),
    ...                   [x[0] == x0, x[1:] == 0.9 * x[:-1] + u, cp.abs(u) <= 1])
    >>> qp = CompiledQP(prob, "daqp", keep=[u])
    >>> x0.value = 10.0
    >>> res = qp.solve()
    >>> res.status, np.round(u.value, 3).tolist()
    ('optimal', [-1.0, -1.0])
    >>> bool(np.isclose(res.objective, CompiledQP(prob, "clarabel").solve().objective))
    True
    """

    def __init__(self, problem, solver="auto", solver_opts=None, keep=None):
        if not problem.is_dpp():
            raise ValueError("problem must be DPP (is_dpp() is False)")
        condensed = is_condensed(solver)
        if solver not in SOLVERS and not condensed:
            raise ValueError(f"solver must be one of {', '.join(map(repr, SOLVERS))} "
                             f"or 'qpsolvers:<name>' (got {solver!r})")
        if condensed and not keep:
            raise ValueError(f"solver {solver!r} needs keep: the Variables that stay "
                             "decision variables after the equality rows are eliminated")
        self.problem, self.solver = problem, solver
        self.opts = dict(solver_opts or {})
        self.params = problem.parameters()
        self._condensed = None               # the CondensedQP of a condensed solver
        self._osqp = self._clarabel = None   # persistent workspaces
        self.fallbacks = 0                   # condensed solves finished by Clarabel
        if solver == "cvxpy":
            return
        for p in self.params:
            if p.value is None:
                p.value = np.zeros(p.shape)
        # the SCIPY backend handles every atom used here (the C++ one warns and falls
        # back to it for reshape/vstack); enforce_dpp makes a non-DPP problem an error
        data, _, _ = problem.get_problem_data(
            cp.CLARABEL if solver == "clarabel" else cp.OSQP, enforce_dpp=True,
            canon_backend=cp.SCIPY_CANON_BACKEND)
        pp = data["param_prob"]
        self._pp = pp
        self.n_eq = pp.cone_dims.zero
        if pp.cone_dims.soc or pp.cone_dims.exp or pp.cone_dims.psd:
            raise ValueError("CompiledQP handles QPs only (zero and nonnegative cones)")
        self._vars = [(v, pp.var_id_to_col[v.id]) for v in problem.variables()
                      if v.id in pp.var_id_to_col]
        self._theta_index = [(p, pp.param_id_to_col[p.id]) for p in self.params]
        self.n_theta = pp.total_param_size
        n = self.nx = pp.x.size
        # cvxpy's tensors map theta1 = [theta; 1] to the data, column-major:
        # q tensor -> [q; d], A tensor -> [A | b] (rows x (n + 1)), P tensor -> P (n x n)
        Tq = sp.csr_matrix(pp.q)
        self._Tq = Tq
        TA = sp.csr_matrix(pp.A)
        rows = TA.shape[0] // (n + 1)
        self.n_rows = rows
        self._Tb = TA[rows * n:]
        self._A_shape = (rows, n)
        self._A_pat, self._TA = self._pattern(TA[:rows * n], rows, n)
        TP = sp.csr_matrix(pp.P) if pp.P is not None else sp.csr_matrix((n * n, self.n_theta + 1))
        self._P_pat, self._TP = self._pattern(TP, n, n, upper=True)
        self._fixed = self._TA[:, :-1].nnz == 0 and self._TP[:, :-1].nnz == 0
        # Parameters that enter P or A (the others change only vectors)
        in_mats = (self._TA[:, :-1].getnnz(axis=0) + self._TP[:, :-1].getnnz(axis=0)) > 0
        self._in_mats = {p.id: bool(in_mats[c:c + p.size].any()) for p, c in self._theta_index}
        self._th = None
        self.x = None
        if solver == "auto":
            self.solver = "osqp" if self._fixed else "clarabel"
        _check_options(self.solver, self.opts)
        if condensed:
            cols = np.zeros(n, bool)
            for v in keep:
                c = pp.var_id_to_col[v.id]
                cols[c:c + v.size] = True
            self._condensed = CondensedQP(self.n_eq, n, cols, self._A_pat, self.opts,
                                          backend=solver.split(":", 1)[-1])
        self._check_against_cvxpy()

    @staticmethod
    def _pattern(T, nrows, ncols, upper=False):
        """CSC pattern of the entries the tensor can make nonzero, and the tensor rows
        that give their values in CSC order (upper triangle only for P)."""
        flat = np.flatnonzero(T.getnnz(axis=1))
        r, c = flat % nrows, flat // nrows
        if upper:
            keep = r <= c
            flat, r, c = flat[keep], r[keep], c[keep]
            # P is symmetric: the upper entry carries the sum of both triangles' terms
        order = np.lexsort((r, c))
        flat, r, c = flat[order], r[order], c[order]
        pattern = sp.csc_matrix((np.ones(len(flat)), (r, c)), shape=(nrows, ncols))
        pattern.sort_indices()
        return pattern, T[flat]

    def _check_against_cvxpy(self):
        th = np.random.default_rng(0).standard_normal(self.n_theta)
        P, A, q, d, b = self._data(th)
        Pr, qr, dr, Ar, br = self._apply(th)
        Pr = sp.triu(sp.csc_matrix(Pr))
        ok = (np.allclose(q, qr) and np.isclose(d, dr) and np.allclose(b, br)
              and abs(A - sp.csc_matrix(Ar)).max() < 1e-9 and abs(P - Pr).max() < 1e-9)
        if not ok:
            raise RuntimeError("CompiledQP: cvxpy's tensor layout is not the expected one")

    def _apply(self, theta):
        values = {p.id: theta[c:c + p.size].reshape(p.shape, order="F")
                  for p, c in self._theta_index}
        P, q, d, A, b = self._pp.apply_parameters(values, quad_obj=True, keep_zeros=True)
        return P, q, float(d), A, b

    def _theta(self):
        th = np.empty(self.n_theta)
        for p, c in self._theta_index:
            th[c:c + p.size] = np.asarray(p.value, float).ravel(order="F")
        return th

    def _mats(self, th1):
        """(P, A) at theta1 (upper-triangular P), computed once when they are fixed."""
        if self._fixed and getattr(self, "_PA_fixed", None) is not None:
            return self._PA_fixed
        A = self._A_pat.copy()
        A.data = self._TA @ th1
        P = self._P_pat.copy()
        P.data = self._TP @ th1
        if self._fixed:
            self._PA_fixed = (P, A)
        return P, A

    def _data(self, theta=None, mats=None):
        th1 = np.append(self._theta() if theta is None else theta, 1.0)
        qd = self._Tq @ th1
        P, A = self._mats(th1) if mats is None else mats
        return P, A, qd[:-1], float(qd[-1]), self._Tb @ th1

    def solve(self, values=None, refresh=True, write=True):
        """Solve with the current Parameter values; returns a :class:`QPResult`.

        Parameters
        ----------
        values : dict {Parameter: value}, optional
            Values used for this solve in place of those Parameters' own (which are
            left as they are): a branch and bound's node bounds.
        refresh : bool, default True
            Read every Parameter's value. False reuses the values read at the last
            refreshed solve (the caller guarantees no Parameter changed since), so
            only `values` are new: cheap node re-solves.
        write : bool, default True
            Store the solution in the problem's Variables (else read it with
            :meth:`value`).

        Raises
        ------
        SolverError
            If the solver reports anything but an optimal (or solved-inaccurate) point.
        """
        t0 = time.perf_counter()
        if self.solver == "cvxpy":
            return self._solve_cvxpy(values, t0)
        if refresh or self._th is None:
            self._th = self._theta()
            self._base_mats = self._mats(np.append(self._th, 1.0))
        th, mats = self._th, self._base_mats
        if values:
            th = th.copy()
            for p, v in values.items():
                c = self._pp.param_id_to_col[p.id]
                th[c:c + p.size] = np.asarray(v, float).ravel(order="F")
                if self._in_mats[p.id]:
                    mats = None
        P, A, q, d, b = self._data(th, mats)
        obj, fallback = None, ""
        if self._condensed is not None:
            try:
                x, status, iters, obj = self._condensed.solve(P, A, q, d, b)
            except Unfinished as exc:
                # a rare degenerate node: the interior point method on the full data,
                # the documented fallback, recorded in the result
                x, status, iters = self._solve_clarabel(P, A, q, b)
                obj, fallback = None, f"{exc}: finished by Clarabel"
                self.fallbacks += 1
        elif self.solver == "osqp":
            try:
                x, status, iters = self._solve_osqp(P, A, q, b)
            except SolverError as exc:
                # OSQP's infeasibility detection is a first-order test that bad
                # scaling fools: the interior-point method decides, recorded
                x, status, iters = self._solve_clarabel(P, A, q, b)
                fallback = f"{exc}: finished by Clarabel"
                self.fallbacks += 1
        else:
            x, status, iters = self._solve_clarabel(P, A, q, b)
        if obj is None:
            obj = float(0.5 * x @ (P @ x + P.T @ x - P.diagonal() * x) + q @ x + d)
        self.x = x
        if write:
            for v, c in self._vars:
                v.value = x[c:c + v.size].reshape(v.shape, order="F")
        return QPResult(_STATUS[status], obj, time.perf_counter() - t0, iters, status,
                        fallback)

    def value(self, var):
        """A Variable's value at the last solution (also when ``write=False``)."""
        if self.solver == "cvxpy":
            return var.value
        c = self._pp.var_id_to_col[var.id]
        return self.x[c:c + var.size].reshape(var.shape, order="F")

    def _solve_cvxpy(self, values, t0):
        saved = {p: p.value for p in (values or {})}
        try:
            for p, v in (values or {}).items():
                p.value = v
            self.problem.solve(**{"canon_backend": cp.SCIPY_CANON_BACKEND, **self.opts})
        except cp.error.SolverError as exc:
            raise SolverError(str(exc)) from exc
        finally:
            for p, v in saved.items():
                p.value = v
        status = self.problem.status
        if status not in ("optimal", "optimal_inaccurate"):
            raise SolverError(f"cvxpy returned status {status!r}")
        return QPResult(_STATUS[status], float(self.problem.value),
                        time.perf_counter() - t0, -1, status)

    def _solve_osqp(self, P, A, q, b):
        import osqp
        ne = self.n_eq
        lo = -b
        up = np.concatenate([-b[:ne], np.full(len(b) - ne, np.inf)])
        if self._osqp is None:
            self._osqp = osqp.OSQP()
            opts = dict(verbose=False, eps_abs=1e-7, eps_rel=1e-7, polishing=True,
                        max_iter=20000)
            opts.update(self.opts)
            self._osqp.setup(P, q, A, lo, up, **opts)
            self._last_mats = (P.data, A.data)
        else:
            kw = dict(q=q, l=lo, u=up)
            if not self._fixed and not (np.array_equal(P.data, self._last_mats[0])
                                        and np.array_equal(A.data, self._last_mats[1])):
                kw.update(Px=P.data, Ax=A.data)      # same pattern, new values
                self._last_mats = (P.data, A.data)
            self._osqp.update(**kw)
        res = self._osqp.solve(raise_error=False)
        status = res.info.status
        if status not in ("solved", "solved inaccurate"):
            raise SolverError(f"OSQP returned status {status!r}")
        return res.x, status, res.info.iter

    def _solve_clarabel(self, P, A, q, b):
        import clarabel
        ne = self.n_eq
        cones = [clarabel.ZeroConeT(ne), clarabel.NonnegativeConeT(len(b) - ne)]
        cones = [c for c, k in zip(cones, (ne, len(b) - ne)) if k]
        Pm, Am = P, -A
        if self._clarabel is None:
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            for k, v in (self.opts if self.solver == "clarabel" else {}).items():
                setattr(settings, k, v)
            self._clarabel = clarabel.DefaultSolver(Pm, q, sp.csc_matrix(Am), b, cones,
                                                      settings)
        elif self._fixed:
            self._clarabel.update(q=q, b=b)
        else:
            self._clarabel.update(P=Pm, q=q, A=sp.csc_matrix(Am), b=b)
        res = self._clarabel.solve()
        status = str(res.status)
        if status not in ("Solved", "AlmostSolved"):
            raise SolverError(f"Clarabel returned status {status!r}")
        return np.asarray(res.x), status, res.iterations
