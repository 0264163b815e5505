"""Every speed-up gives the closed loop it replaced (to 1e-9): the float RK4
sensitivities, the Hessian over the objective's variables only, one BLAS thread."""
import contextlib

import numpy as np
import pytest

import stictiontools.mpc.controllers as controllers
from stictiontools import HeStiction, closed_loop
from stictiontools.experiments import common
from stictiontools.mpc import StictionEmbeddingMPC, StictionUnawareMPC
from stictiontools.mpc.condensed import CondensedQP

PROC, XI0 = common.tank()
Z0 = np.r_[common.CHI0, XI0]
SP = common.setpoint_schedule(scale=0.25)


def se_loop():
    se = StictionEmbeddingMPC(PROC, HeStiction([6.0, 0.0], [2.0, 0.0], 1.99), N=50, Nb=3,
                              x0=Z0, u0=common.CHI0, warm_start="four_move",
                              **common.TUNING["SE"])
    return closed_loop(common.plant(), se, SP, Z0)


def su_loop():
    su = StictionUnawareMPC(PROC, N=50, x0=XI0, u0=common.CHI0, **common.TUNING["SU"])
    return closed_loop(common.plant(0.0, 0.0), su, SP, Z0)


def same(a, b):
    """The levels to 1e-9 relative and the sticky valve's path to 1e-9 (% of travel);
    the healthy valve's input, a continuous QP variable, agrees to the node QPs'
    precision (measured 5e-8)."""
    np.testing.assert_allclose(a.outputs, b.outputs, rtol=1e-9, atol=0)
    np.testing.assert_allclose(a.chi[0], b.chi[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.inputs, b.inputs, rtol=0, atol=1e-6)


@pytest.mark.parametrize("loop", [se_loop, su_loop], ids=["SE", "NMPC-SF"])
def test_float_rk4_sensitivities_give_the_same_closed_loop(loop, monkeypatch):
    fast = loop()
    cls = type(PROC)
    monkeypatch.setattr(cls, "jacobians", cls.jacobians_generic)
    monkeypatch.setattr(cls, "jacobians_batch", lambda self, X, C: tuple(
        np.array(v) for v in zip(*(self.jacobians_generic(x, c) for x, c in zip(X, C)))))
    same(fast, loop())


def test_batched_sensitivities_equal_the_pointwise_ones_exactly(rng):
    X = rng.uniform(0.0, 25.0, (50, 4))
    X[3, 2] = X[7, 0] = 0.0                      # empty tanks: the clipped branch
    C = rng.uniform(0.0, 100.0, (50, 2))
    A, B = PROC.jacobians_batch(X, C)
    for i in range(50):
        a, b = PROC.jacobians(X[i], C[i])
        assert np.array_equal(A[i], a) and np.array_equal(B[i], b)


def test_batched_sensitivities_give_the_same_closed_loop(monkeypatch):
    batched = se_loop()
    cls = type(PROC)
    monkeypatch.setattr(cls, "jacobians_batch", lambda self, X, C: tuple(
        np.array(v) for v in zip(*(self.jacobians(x, c) for x, c in zip(X, C)))))
    same(batched, se_loop())


def test_one_blas_thread_gives_the_same_closed_loop(monkeypatch):
    limited = se_loop()

    monkeypatch.setattr(controllers, "one_blas_thread", contextlib.nullcontext)
    same(limited, se_loop())


def test_hessian_over_the_objective_variables_equals_the_full_one(rng):
    import scipy.sparse as sp
    nx, nfree = 60, 12
    cols = np.zeros(nx, bool)
    cols[:nfree] = True
    Aeq = sp.random(nx - nfree, nx, density=0.2, random_state=1) + sp.hstack(
        [sp.csr_matrix((nx - nfree, nfree)), sp.eye(nx - nfree)])
    cq = CondensedQP(nx - nfree, nx, cols, Aeq.tocsr())
    cq._eliminate(sp.vstack([Aeq, sp.eye(nx)]).tocsr())
    d = np.zeros(nx)
    d[rng.choice(nx, 20, replace=False)] = rng.uniform(1, 5, 20)
    P = sp.triu(sp.diags(d)).tocsc()
    cq._objective(P)
    cq._hessian()
    full = cq._T.T @ (np.diag(d) @ cq._T)
    np.testing.assert_allclose(cq._H, full, rtol=1e-12, atol=1e-12)


def test_lazy_rest_bound_gives_the_same_closed_loop(monkeypatch):
    lazy = se_loop()
    from stictiontools.mpc.hybrid import ModeBranchAndBound
    monkeypatch.setattr(ModeBranchAndBound, "REST_AFTER", 0)    # the bound at once
    same(lazy, se_loop())


def test_working_set_kept_across_samples_gives_the_same_closed_loop(monkeypatch):
    kept = se_loop()
    orig = CondensedQP.solve

    def cold(self, *args):
        if self._A is not None and not np.array_equal(args[1].data, self._A):
            self.model = None               # a new sample's matrices: a fresh workspace
        return orig(self, *args)
    monkeypatch.setattr(CondensedQP, "solve", cold)
    same(kept, se_loop())


def test_one_solve_per_leaf_gives_the_same_closed_loop(monkeypatch):
    cached = se_loop()
    from stictiontools.mpc.hybrid import ModeBranchAndBound
    orig = ModeBranchAndBound._relax

    def fresh(self, fixed, extra=None):
        self._leaves = {}                  # every leaf solved again, as before
        return orig(self, fixed, extra)
    monkeypatch.setattr(ModeBranchAndBound, "_relax", fresh)
    same(cached, se_loop())


def test_gathered_blocks_equal_the_sliced_ones(rng):
    import scipy.sparse as sp
    nx, nfree, nin = 40, 10, 25
    keep = np.zeros(nx, bool)
    keep[rng.choice(nx, nfree, replace=False)] = True
    Aeq = sp.random(nx - nfree, nx, density=0.15, random_state=3, format="csr")
    Aeq = Aeq + sp.csr_matrix((np.ones(nx - nfree), (np.arange(nx - nfree),
                                                     np.flatnonzero(~keep))), Aeq.shape)
    A = sp.vstack([Aeq, sp.random(nin, nx, density=0.2, random_state=4)]).tocsc()
    cq = CondensedQP(nx - nfree, nx, keep, A)
    cq._split(A)
    A.data = rng.standard_normal(A.nnz)          # a later sample: same pattern
    eq = A[:cq.ne].tocsc()
    for got, ref in ((cq._block(0, A), eq[:, cq.dep]), (cq._block(1, A), eq[:, cq.free]),
                     (cq._block(2, A), A[cq.ne:])):
        assert np.array_equal(got.toarray(), ref.toarray())


def test_valve_path_equals_the_step_by_step_loop(rng):
    law = HeStiction([6.0, 0.0, 3.0], [2.0, 0.0, 3.0], 1.99)
    U = np.cumsum(rng.normal(0, 3, (300, 3)), axis=0) + 50.0
    chi, ref = np.array([40.0, 50.0, 60.0]), []
    for u in U:
        chi = law._clip(law._unclipped(chi, u))
        ref.append(chi)
    assert np.array_equal(law.simulate(U, [40.0, 50.0, 60.0]), np.array(ref))
