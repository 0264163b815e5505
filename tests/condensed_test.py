"""Condensed dense QP (DAQP) against the sparse interior-point path on the same data."""
import cvxpy as cp
import numpy as np
import pytest

from stictiontools.mpc.compiled import CompiledQP, SolverError


def mpc_problem(ltv, seed, N=8, n=3, m=2):
    """A small MPC QP: dynamics as equalities (Parameters in A, B when ltv), box and
    rate bounds; returns (problem, the Parameter lo, U, draw(rng) for new values)."""
    rng = np.random.default_rng(seed)
    X, U = cp.Variable((N + 1, n), name="x"), cp.Variable((N, m), name="u")
    x0 = cp.Parameter(n, name="x0")
    lo = cp.Parameter(m, name="lo")
    if ltv:
        A = [cp.Parameter((n, n), name=f"A{i}") for i in range(N)]
        B = [cp.Parameter((n, m), name=f"B{i}") for i in range(N)]
    else:
        A0 = 0.9 * np.linalg.qr(rng.standard_normal((n, n)))[0]
        B0 = rng.standard_normal((n, m))
        A, B = [A0] * N, [B0] * N
    cons = [X[0] == x0] + [X[i + 1] == A[i] @ X[i] + B[i] @ U[i] for i in range(N)]
    cons += [U >= np.ones((N, 1)) @ cp.reshape(lo, (1, m), order="F"), U <= 2.0,
             cp.abs(U[1:] - U[:-1]) <= 0.5, X[1:, 0] >= -10.0]
    cost = cp.sum_squares(X) + 0.1 * cp.sum_squares(U)
    prob = cp.Problem(cp.Minimize(cost), cons)

    def draw(r):
        x0.value = 2 * r.standard_normal(n)
        lo.value = -r.uniform(0.5, 2.0, m)
        if ltv:
            for Ai, Bi in zip(A, B):
                Ai.value = 0.9 * np.linalg.qr(r.standard_normal((n, n)))[0]
                Bi.value = r.standard_normal((n, m))
    draw(rng)
    return prob, lo, U, draw


@pytest.mark.parametrize("ltv", [False, True], ids=["LTI", "LTV"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_daqp_equals_clarabel(ltv, seed):
    """Same optimum and inputs over several Parameter draws (warm-started re-solves)."""
    prob, lo, U, draw = mpc_problem(ltv, seed)
    tight = dict(tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)
    ref = CompiledQP(prob, "clarabel", solver_opts=tight)
    dq = CompiledQP(prob, "daqp", keep=[U])
    rng = np.random.default_rng(100 + seed)
    for _ in range(5):
        draw(rng)
        r1 = ref.solve()
        u1 = U.value.copy()
        r2 = dq.solve()
        assert r2.status == "optimal"
        assert r2.objective == pytest.approx(r1.objective, rel=1e-6, abs=1e-8)
        np.testing.assert_allclose(U.value, u1, atol=1e-5)


def test_node_values_equal_setting_the_parameters():
    """solve(values, refresh=False) is the solve with those Parameter values, and it
    leaves the Parameters themselves as they were."""
    prob, lo, U, _ = mpc_problem(True, 3)
    dq = CompiledQP(prob, "daqp", keep=[U])
    dq.solve()
    before = lo.value.copy()
    node = dq.solve({lo: np.array([0.5, -0.2])}, refresh=False, write=False)
    np.testing.assert_array_equal(lo.value, before)
    u_node = dq.value(U).copy()
    lo.value = np.array([0.5, -0.2])
    fresh = CompiledQP(prob, "clarabel").solve()
    assert node.objective == pytest.approx(fresh.objective, rel=1e-6)
    np.testing.assert_allclose(u_node, U.value, atol=1e-5)


def test_infeasible_is_a_solver_error():
    prob, lo, U, _ = mpc_problem(False, 4)
    dq = CompiledQP(prob, "daqp", keep=[U])
    lo.value = np.array([3.0, 0.0])              # above the upper bound 2
    with pytest.raises(SolverError, match="infeasible"):
        dq.solve()


def test_fallback_on_iteration_limit_is_recorded():
    """A node DAQP cannot finish goes to Clarabel on the full data; the status says so."""
    prob, lo, U, _ = mpc_problem(True, 5)
    ref = CompiledQP(prob, "clarabel").solve()
    dq = CompiledQP(prob, "daqp", solver_opts=dict(iter_limit=1), keep=[U])
    res = dq.solve()
    assert dq.fallbacks == 1
    assert res.fallback.startswith("DAQP iteration limit") and res.status == "optimal"
    assert res.objective == pytest.approx(ref.objective, rel=1e-6)


def test_non_finite_daqp_answer_falls_back_instead_of_passing(monkeypatch):
    """NaN passes every comparison of the row check: it must be caught before it, or a
    node with objective NaN becomes the branch and bound's incumbent."""
    prob, lo, U, _ = mpc_problem(True, 5)
    ref = CompiledQP(prob, "clarabel").solve()
    dq = CompiledQP(prob, "daqp", keep=[U])
    import types

    import daqp

    class NanModel(daqp.Model):
        def solve(self):
            v, obj, flag, info = super().solve()
            return np.full_like(v, np.nan), obj, flag, info
    monkeypatch.setattr(dq._condensed, "_daqp", types.SimpleNamespace(Model=NanModel))
    res = dq.solve()
    assert dq.fallbacks == 1 and res.fallback.startswith("DAQP returned a non-finite")
    assert np.isfinite(res.objective)
    assert res.objective == pytest.approx(ref.objective, rel=1e-6)


def test_keep_is_required_and_checked():
    prob, lo, U, _ = mpc_problem(False, 6)
    with pytest.raises(ValueError, match="keep"):
        CompiledQP(prob, "daqp")
    X = [v for v in prob.variables() if v.name() == "x"][0]
    with pytest.raises(ValueError, match="keep"):
        CompiledQP(prob, "daqp", keep=[U, X])      # nothing left to eliminate


@pytest.mark.filterwarnings("ignore:The default value of raise_error")   # qpsolvers' OSQP call
@pytest.mark.parametrize("name", ["clarabel", "osqp"])
def test_condensed_problem_through_qpsolvers(name):
    """Any solver of qpsolvers on the condensed problem gives the same optimum."""
    prob, lo, U, _ = mpc_problem(True, 7)
    ref = CompiledQP(prob, "daqp", keep=[U]).solve()
    opts = dict(eps_abs=1e-9, eps_rel=1e-9) if name == "osqp" else None
    res = CompiledQP(prob, f"qpsolvers:{name}", solver_opts=opts, keep=[U]).solve()
    assert res.objective == pytest.approx(ref.objective, rel=1e-5)


def test_unknown_qpsolvers_solver_is_a_solver_error():
    prob, lo, U, _ = mpc_problem(False, 8)
    with pytest.raises(SolverError, match="no solver 'nosuch'"):
        CompiledQP(prob, "qpsolvers:nosuch", keep=[U])
