"""A compiled QP condensed onto its decision variables and solved by a dense active set.

The equality rows A_eq x + b_eq = 0 of an MPC QP (the model (9)-(11) and cvxpy's own
auxiliary definitions) fix the states given the inputs: x = T w + t0. What is left,
min 1/2 w'Hw + f'w s.t. C w >= l, is small and dense (about 100 variables for the tank
at N = 50), and within one sample of the branch and bound only l changes from node to
node, so DAQP re-solves it from the previous active set in about a millisecond.
Any other solver qpsolvers knows can take the condensed problem instead (cold starts).
"""
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import SolverError, Unfinished

__all__ = ["CondensedQP"]

#: DAQP exit flags that are not an optimum (its documentation)
_FLAGS = {2: "soft optimal", -1: "infeasible", -2: "cycling", -3: "unbounded",
          -4: "iteration limit", -5: "nonconvex", -6: "initial point overdetermined",
          -7: "time limit"}


class CondensedQP:
    """Eliminate the dependent variables of a compiled QP and solve the rest densely.

    Parameters
    ----------
    n_eq : int
        Number of equality rows (cvxpy's zero cone, first in A).
    nx : int
        Number of variables of the compiled problem.
    keep : ndarray of bool (nx,)
        Columns that stay decision variables. Every other column that appears in an
        equality row is eliminated, and those must be as many as the equality rows.
    pattern : scipy.sparse matrix
        Pattern of [A_eq; A_in] (to check the split once).
    settings : dict, optional
        Solver settings (DAQP: ``primal_tol``, ``iter_limit`` (default 1000), ...).
    backend : str, default "daqp"
        ``"daqp"`` (warm-started workspace) or a solver name of
        ``qpsolvers.solve_qp`` (``"osqp"``, ``"clarabel"``, ``"highs"``, ...).
    """

    def __init__(self, n_eq, nx, keep, pattern, settings=None, backend="daqp"):
        if backend == "daqp":
            import daqp                  # an import error here names the missing package
            self._daqp = daqp
        else:
            import qpsolvers
            if backend not in qpsolvers.available_solvers:
                raise SolverError(f"qpsolvers has no solver {backend!r} installed "
                                  f"(available: {', '.join(qpsolvers.available_solvers)})")
        self.backend = backend
        self.ne, self.nx = n_eq, nx
        in_eq = np.zeros(nx, bool)
        in_eq[np.unique(sp.csr_matrix(pattern)[:n_eq].indices)] = True
        dep = in_eq & ~np.asarray(keep, bool)
        self.dep, self.free = np.flatnonzero(dep), np.flatnonzero(~dep)
        if len(self.dep) != n_eq:
            raise ValueError(f"condensing needs as many eliminated variables as equality "
                             f"rows: {len(self.dep)} variables for {n_eq} rows (pass "
                             f"the decision variables as keep)")
        self.settings = ({"iter_limit": 1000} if backend == "daqp" else {}) | dict(settings or {})
        self._A = self._P = self._vec = None    # data of the current condensation
        self._new_mats, self._shape = True, None   # H, C not yet given to DAQP
        self._blocks = None                        # gathers of A's blocks (_split)
        self._absA = None                          # (A, |A|) of the last check
        self._Ain = self._Aobj = self._Pobj = None
        self.model = None

    def _split(self, A):
        """Where each block of A (equality rows on the eliminated and on the free
        columns, inequality rows) takes its entries from A.data: A's pattern is fixed,
        so each sample's blocks are gathers, not sparse slicing."""
        ne = self.ne
        pos = A.copy()
        pos.data = np.arange(1, A.nnz + 1, dtype=float)      # no entry is 0
        eq = pos[:ne].tocsc()
        blocks = [eq[:, self.dep].tocsc(), eq[:, self.free].tocoo(), pos[ne:].tocsr()]
        self._blocks = [(b, b.data.astype(int) - 1) for b in blocks]
        self._pattern_of = (A.indptr.copy(), A.indices.copy())

    def _block(self, k, A):
        b, take = self._blocks[k]
        out = b.copy()
        out.data = A.data[take]
        return out

    def _eliminate(self, A):
        """T, t0's factor and the condensed constraint rows: depend on A only."""
        ne, free = self.ne, self.free
        if self._blocks is None or not (np.array_equal(A.indptr, self._pattern_of[0])
                                        and np.array_equal(A.indices, self._pattern_of[1])):
            self._split(A)
        Ain = self._block(2, A)
        T = np.zeros((self.nx, len(free)))
        T[free, np.arange(len(free))] = 1.0
        self._lu = None
        if ne:
            try:
                self._lu = spla.splu(self._block(0, A))
            except RuntimeError as exc:           # singular: the states are not fixed
                raise SolverError(f"condensing: the equality rows do not fix the "
                                  f"eliminated variables ({exc})") from exc
            T[self.dep] = -self._lu.solve(self._block(1, A).toarray())
        self._T = T
        if self._Ain is None or not np.array_equal(Ain.data, self._Ain.data):
            self._group_rows(Ain)
        self._Ain = Ain
        C = self._Ain_g @ T
        live = np.abs(C).max(axis=1) > 0 if C.size else np.zeros(self._ng, bool)
        self._live, self._dead = np.flatnonzero(live), np.flatnonzero(~live)
        self._C = np.ascontiguousarray(C[live])

    def _group_rows(self, Ain):
        """Group the rows a'x + b >= 0 by direction: cvxpy writes lo <= a'x <= hi as
        two opposite rows, and a fixed mode as two that are both active; DAQP takes one
        two-sided row (the degenerate pair made it cycle). The inequality rows of the
        MPC do not change from sample to sample, so this runs once."""
        scale = abs(Ain).max(axis=1).toarray().ravel()
        if np.any(scale == 0):
            raise ValueError("condensing: an inequality row has no variables")
        D = sp.diags(1.0 / scale) @ Ain
        D.sort_indices()
        sign = np.sign(D.data[D.indptr[:-1]])        # of each row's first entry
        keys = {}
        group = np.empty(D.shape[0], int)
        for i in range(D.shape[0]):
            lo, hi = D.indptr[i], D.indptr[i + 1]
            key = (D.indices[lo:hi].tobytes(), np.round(D.data[lo:hi] * sign[i], 12).tobytes())
            group[i] = keys.setdefault(key, len(keys))
        rep = np.zeros(len(keys), int)
        rep[group[::-1]] = np.arange(D.shape[0])[::-1]   # first row of each group
        self._Ain_g = sp.diags(sign[rep]) @ D[rep]       # a'x of each group
        self._group, self._gscale, self._ng = group, scale * sign, len(keys)

    def _bounds(self, lo):
        """(lower, upper) of the grouped rows a'w from the one-sided bounds lo."""
        lo = lo / np.abs(self._gscale)
        L, U = np.full(self._ng, -np.inf), np.full(self._ng, np.inf)
        pos = self._gscale > 0
        np.maximum.at(L, self._group[pos], lo[pos])
        np.minimum.at(U, self._group[~pos], -lo[~pos])
        return L, U

    def _objective(self, P):
        """The full symmetric P and its block on the variables the objective touches
        (half of them for the tank's SE-MPC); P changes far less often than T."""
        self._Pf = Pf = (P + P.T - sp.diags(P.diagonal())).tocsr()
        self._rows = np.unique(Pf.indices)
        self._Pr = Pf[self._rows][:, self._rows]

    def _hessian(self):
        """H = T' P T over the variables the objective touches only."""
        Ts = self._T[self._rows]
        H = Ts.T @ (self._Pr @ Ts)
        self._H = H = 0.5 * (H + H.T)
        self._scale(H)

    def _scale(self, H):
        """Jacobi scaling w = D v (diag(D H D) = 1) and unit rows of C D.

        The tank's node QPs weigh the valve moves 1e6 times more than the inputs;
        unscaled, DAQP needs thousands of iterations or stops at its limit, scaled a
        few dozen. A variable the objective does not see is scaled by its largest
        constraint coefficient instead."""
        h = np.diag(H).copy()
        col = np.abs(self._C).max(axis=0) if self._C.size else np.ones(len(h))
        seen = h > 1e-12 * max(h.max(initial=0.0), 1.0)
        D = np.where(seen, 1.0 / np.sqrt(np.where(seen, h, 1.0)),
                     1.0 / np.where(col > 0, col, 1.0))
        Cs = self._C * D
        r = np.abs(Cs).max(axis=1) if Cs.size else np.ones(0)
        r = np.where(r > 0, r, 1.0)          # a row emptied by the elimination
        self._D, self._r = D, r
        self._Hs = np.ascontiguousarray(D[:, None] * H * D[None, :])
        self._Cs = np.ascontiguousarray(Cs / r[:, None])

    def _vectors(self, q, d, b):
        t0 = np.zeros(self.nx)
        if self.ne:
            t0[self.dep] = -self._lu.solve(b[:self.ne])
        Pt = self._Pf @ t0
        self._t0 = t0
        self._f = self._T.T @ (Pt + q)
        self._c = float(0.5 * t0 @ Pt + q @ t0 + d)
        self._Ain_t0 = self._Ain @ t0

    def solve(self, P, A, q, d, b):
        """Optimum of the compiled QP; returns (x, status, iterations, objective).

        Raises
        ------
        SolverError
            Infeasible bounds; :class:`~.errors.Unfinished` when DAQP reports the
            QP infeasible (for Clarabel to decide) or stops without an
            answer (iteration limit, cycling), for the caller's fallback.
        """
        new_A = self._A is None or not (A is self._Aobj or np.array_equal(A.data, self._A))
        self._Aobj = A
        if new_A:
            self._eliminate(A)
            self._A = A.data.copy()
        new_P = self._P is None or not (P is self._Pobj or np.array_equal(P.data, self._P))
        self._Pobj = P
        if new_P:
            self._objective(P)
            self._P = P.data.copy()
        if new_P or new_A:
            self._hessian()
            self._new_mats = True
        vec = (q, d, b[:self.ne])
        new_f = new_P or new_A or not (np.array_equal(q, self._vec[0]) and d == self._vec[1]
                              and np.array_equal(vec[2], self._vec[2]))
        if new_f:
            self._vectors(q, d, b)
            self._vec = (q.copy(), d, vec[2].copy())
        L, U = self._bounds(-(self._Ain_t0 + b[self.ne:]))
        if np.any(L > U + 1e-9 * (1 + np.abs(L))):
            raise SolverError("condensed QP: infeasible (crossed bounds)")
        # rows the decision variables cannot move: 0 must lie within their bounds
        dead = self._dead
        if len(dead) and (L[dead].max() > 1e-9 or U[dead].min() < -1e-9):
            raise SolverError("condensed QP: infeasible (a constraint on eliminated variables "
                              "only is violated)")
        L, U = L[self._live] / self._r, np.maximum(U, L)[self._live] / self._r
        if self.backend != "daqp":
            return self._solve_qpsolvers(L, U)
        fs = self._D * self._f
        warm = self.model is not None and (not self._new_mats
                                           or self._Cs.shape == self._shape)
        if warm:
            # the next sample's matrices keep the workspace and its working set (a
            # new setup cost more than the node QPs of a two-valve sample)
            mats = dict(H=self._Hs, A=self._Cs) if self._new_mats else {}
            self.model.update(f=fs if new_f else None, bupper=U, blower=L, **mats)
            self._new_mats = False
            v, _, flag, info = self.model.solve()
            if flag not in (1, -1):   # a stale working set can cycle: once more, cold
                self.model, warm = None, False
        if not warm:
            self.model = self._daqp.Model()
            s = dict(self.model.settings)
            s.update(self.settings)
            self.model.settings = s
            flag, _ = self.model.setup(self._Hs, fs, self._Cs, U, L)
            self._shape, self._new_mats = self._Cs.shape, False
            if flag < 0:
                self.model = None
                raise SolverError(f"DAQP setup failed (exit flag {flag})")
            v, _, flag, info = self.model.solve()
        w = self._D * v
        if flag == -1:
            # not trusted (Clarabel decides): on the SE's node QPs, whose Hessian the
            # inputs of a stuck valve and the mode variables do not enter, DAQP
            # reported feasible nodes infeasible, cold or warm, every one of 230 such
            # verdicts in a two-valve tank run; a branch and bound must not prune them
            raise Unfinished("DAQP reported infeasible")
        if flag != 1:
            self.model = None              # start the next solve from scratch
            raise Unfinished(f"DAQP {_FLAGS.get(flag, flag)}")
        x = self._T @ w + self._t0
        if not np.all(np.isfinite(x)):
            self.model = None              # NaN passes every comparison of _verify
            raise Unfinished("DAQP returned a non-finite solution")
        self._verify(A, b, x)
        obj = float(0.5 * w @ (self._H @ w) + self._f @ w + self._c)
        return x, "optimal", int(info["iterations"]), obj

    def _verify(self, A, b, x, tol=1e-4):
        """An answer counts only if it satisfies the full problem's rows (to `tol`
        relative to each row's size): a badly scaled Hessian can make the dense solve
        drift, and that must not pass as an optimum (the caller falls back to the
        sparse interior-point solve)."""
        r = A @ x + b
        if self._absA is None or self._absA[0] is not A:
            self._absA = (A, abs(A))          # once a sample, not once a node
        scale = 1.0 + np.abs(b) + self._absA[1] @ np.abs(x)
        ne = self.ne
        worst = max(np.max(np.abs(r[:ne]) / scale[:ne], initial=0.0),
                    np.max(-r[ne:] / scale[ne:], initial=0.0))
        if worst > tol:
            raise Unfinished(f"DAQP answer violates the constraints by {worst:.1e}")

    def _solve_qpsolvers(self, L, U):
        from qpsolvers import dense_solvers, solve_qp, sparse_solvers

        up, lo = np.isfinite(U), np.isfinite(L)
        G = np.vstack([self._Cs[up], -self._Cs[lo]])
        h = np.concatenate([U[up], -L[lo]])
        H = self._Hs
        if self.backend in sparse_solvers and self.backend not in dense_solvers:
            H, G = sp.csc_matrix(H), sp.csc_matrix(G)
        v = solve_qp(H, self._D * self._f, G, h, solver=self.backend, **self.settings)
        if v is None:
            raise SolverError(f"qpsolvers/{self.backend} found no solution")
        w = self._D * v
        x = self._T @ w + self._t0
        obj = float(0.5 * w @ (self._H @ w) + self._f @ w + self._c)
        return x, "optimal", -1, obj
