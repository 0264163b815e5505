"""Stiction-embedding MPC: mixed-integer valve modes, global optimality, warm starts."""
import itertools

import cvxpy as cp
import numpy as np
import pytest

from stictiontools import HeStiction, QuadrupleTank, hammerstein, third_order_plant, valve
from stictiontools.metrics import interval_stats
from stictiontools.mpc import (EmbeddingModel, HybridValveDynamics, ModeBranchAndBound,
                               PureWarmStartMPC, StictionEmbeddingMPC, StictionUnawareMPC)
from stictiontools.mpc.status import Status
from stictiontools.mpc.dynamic import DynamicOptimizer
from stictiontools.mpc.warmstart import four_move_sequence, optimal_four_moves
from stictiontools.simulate import closed_loop

P = third_order_plant()
LAW = HeStiction(5.0, 2.0, 1.99)


def xi_ss(chi):
    return np.linalg.solve(np.eye(3) - P.A, P.B[:, 0] * chi)


QXI = P.C.T @ P.C + 1e-6 * np.eye(3)
Q_SISO = np.block([[np.eye(1), np.zeros((1, 3))], [np.zeros((3, 1)), QXI]])


def siso_problem(N, Nb, mode, solver="clarabel"):
    """The SE dynamic problem on P(s): MIQP (SCIP), relaxed (B&B) or fixed modes."""
    model = EmbeddingModel(LAW, P)
    dyn = HybridValveDynamics(model, N, Nb, relaxed=(mode != "miqp"))
    opts = dict(solver=cp.SCIP) if mode == "miqp" else None
    opt = DynamicOptimizer(model, N, Q_SISO, R=np.eye(1), S=np.eye(1), QN=100 * Q_SISO,
                           du_min=-12.5, du_max=12.5, dynamics=dyn,
                           solver="cvxpy" if mode == "miqp" else solver,
                           solver_opts=opts)
    dyn.update(None, np.zeros(1), None)
    return opt, dyn


@pytest.mark.parametrize("N, chi0, chi_target", [(2, 50.0, 60.0), (3, 50.0, 53.0),
                                                 (4, 50.0, 60.0), (4, 60.0, 44.0)])
def test_miqp_equals_best_fixed_mode_qp(N, chi0, chi_target):
    """Global optimality: SCIP's MIQP optimum and our branch and bound (on either node
    solver) equal the best of the 3^N fixed-mode QPs, enumerated here."""
    x0, xss = np.r_[chi0, xi_ss(chi0)], np.r_[chi_target, xi_ss(chi_target)]
    args = (x0, [chi0], xss, [chi_target])
    miqp, mdyn = siso_problem(N, N, "miqp")
    res = miqp.solve(*args)
    fixed, fdyn = siso_problem(N, N, "fixed")
    fixed.x0.value, fixed.u_prev.value = x0, np.array([chi0])
    fixed.x_ss.value, fixed.u_ss.value = xss, np.array([chi_target])
    best = np.inf
    for modes in itertools.product((0, 1, -1), repeat=N):
        m = np.array(modes)[:, None]
        fdyn.lo_up.value = fdyn.hi_up.value = (m == 1).astype(float)
        fdyn.lo_dn.value = fdyn.hi_dn.value = (m == -1).astype(float)
        fixed.problem.solve(solver=cp.CLARABEL, canon_backend=cp.SCIPY_CANON_BACKEND)
        if fixed.problem.status == "optimal":
            best = min(best, fixed.problem.value)
    assert np.isfinite(best)
    assert res.objective == pytest.approx(best, rel=1e-6)
    for node_solver in ("clarabel", "daqp"):      # sparse interior point, condensed
        bnb_opt, _ = siso_problem(N, N, "relaxed", node_solver)
        plan = ModeBranchAndBound(bnb_opt).solve(*args)
        assert plan.status == "optimal"
        assert plan.objective == pytest.approx(best, rel=1e-6)
        # the plan is what the valve law does: its modes, step by step, equal the planned
        chi = LAW.simulate(plan.U[:, 0], chi0)
        moved = np.diff(np.r_[chi0, chi])
        np.testing.assert_array_equal(np.sign(np.round(moved, 9)), plan.modes[:, 0])
        np.testing.assert_allclose(chi, plan.X[1:, 0], atol=1e-6)


def test_branch_and_bound_is_exact_under_the_revised_cost():
    """The revised cost (25) leaves u out of the Hessian (singular): there DAQP called
    feasible nodes infeasible and the search pruned the optimum (this sample: 1.19e7
    found against 2.16e6). Clarabel now decides each such verdict: the controller's
    plan costs the best of the 3^5 fixed-mode QPs of its own problem."""
    z0 = np.r_[50.0, xi_ss(50.0)]
    se = StictionEmbeddingMPC(P, HeStiction(5.0, 2.0), N=10, Nb=5,
                              Q=np.diag([1.0, 1.0, 1e-6, 1e-6]), Qs=np.eye(1), x0=z0,
                              u0=[50.0])
    found = {}
    search = se.bnb.solve
    se.bnb.solve = lambda *a, **k: found.setdefault("plan", search(*a, **k))
    se.step(P.h(z0[1:]), [60.0])
    d, best = se._dyn, np.inf
    for modes in itertools.product((0, 1, -1), repeat=se.Nb):
        m = np.array(modes)[:, None]
        d.lo_up.value = d.hi_up.value = (m == 1).astype(float)
        d.lo_dn.value = d.hi_dn.value = (m == -1).astype(float)
        se.dynamic.problem.solve(solver=cp.CLARABEL, canon_backend=cp.SCIPY_CANON_BACKEND)
        if se.dynamic.problem.status == "optimal":
            best = min(best, se.dynamic.problem.value)
    assert found["plan"].status == "optimal"
    assert found["plan"].objective == pytest.approx(best, rel=1e-6)


def test_healthy_valves_get_no_binaries():
    model = EmbeddingModel(HeStiction([6.0, 0.0], [2.0, 0.0]),
                           QuadrupleTank().discretize(5.0))
    dyn = HybridValveDynamics(model, 10, 4)
    assert dyn.d_up.shape == (4, 1) and list(dyn.sticky) == [0]


def test_switching_horizon_checks():
    model = EmbeddingModel(LAW, P)
    with pytest.raises(ValueError, match="Nb"):
        HybridValveDynamics(model, 5, 6)
    with pytest.raises(ValueError, match="Nb"):
        HybridValveDynamics(model, 5, 0)


SP = np.r_[np.full(10, 50.0), np.full(150, 60.0), np.full(150, 55.0)][None, :]
Z0 = np.r_[50.0, xi_ss(50.0)]


def siso_plant():
    return hammerstein(valve(5.0, 2.0, dt=1.0, name="V"), P)


def final_offsets(res):
    ends = [159, 309]
    return [abs(res.outputs[0, k] - SP[0, k]) for k in ends]


@pytest.mark.parametrize("kwargs", [pytest.param(dict(cost="standard", R=np.eye(1),
                                                  S=np.eye(1)), marks=pytest.mark.slow),
                                    dict(cost="revised", Qs=np.eye(1),
                                         warm_start="four_move")],
                         ids=["mixed-integer, no warm start", "improved (25), warm start"])
def test_se_reaches_each_set_point(kwargs):
    """The 10 and 5 unit steps end with |offset| < 1 % of the step (0.1 and 0.05)."""
    se = StictionEmbeddingMPC(P, LAW, N=30, Q=Q_SISO, QN=100 * Q_SISO, x0=Z0, u0=[50.0],
                              Nb=10, **kwargs)
    res = closed_loop(siso_plant(), se, SP, Z0)
    off = final_offsets(res)
    assert off[0] < 0.1 and off[1] < 0.05
    assert res.ok                          # optimal, DAQP nodes finished by Clarabel at worst


def test_unaware_mpc_does_not_reach_the_set_points():
    su = StictionUnawareMPC(P, N=30, Q=QXI, QN=100 * QXI, R=np.eye(1), S=np.eye(1),
                            x0=xi_ss(50.0), u0=[50.0])
    res = closed_loop(siso_plant(), su, SP, Z0)
    ptp, _ = interval_stats(res.outputs, res.y_sp, 1.0, window=50)
    assert ptp[1, 0] > 0.2 and ptp[2, 0] > 0.2          # a stick-slip limit cycle


def test_pure_warm_start_reaches_targets_open_loop():
    se = PureWarmStartMPC(P, LAW, N=30, Q=Q_SISO, QN=100 * Q_SISO, x0=Z0, u0=[50.0],
                          Qs=np.eye(1))
    res = closed_loop(siso_plant(), se, SP, Z0)
    # the valve is parked exactly on its target; y follows with the process's lag
    np.testing.assert_allclose(res.chi[0, [159, 309]], SP[0, [159, 309]], atol=1e-9)
    np.testing.assert_allclose(final_offsets(res), 0.0, atol=1e-3)
    assert {s.message for s in res.status} == {"pure warm start (24)"}


@pytest.mark.parametrize("chi0, target", [(50.0, 60.0), (50.0, 53.0), (60.0, 44.0),
                                          (50.0, 80.0)])
def test_warm_starts_park_the_valve_on_target(chi0, target):
    law = HeStiction(5.0, 2.0, 1.99, limits=None)
    u = four_move_sequence(chi0, chi0, target, 5.0, 2.0, 1.99, a=2.5, N=8)
    np.testing.assert_allclose(law.simulate(u, chi0)[-5:], target, atol=1e-9)
    u = optimal_four_moves(chi0, target, 5.0, 2.0, 1.99)
    chi = law.simulate(np.r_[u, np.full(3, u[-1])], chi0)
    np.testing.assert_allclose(chi[2:], target, atol=1e-9)
    # (20): the spread path is no worse than the paper's four moves
    steps = np.diff(np.r_[chi0, chi[:3]])
    fm = np.diff(np.r_[chi0, law.simulate(four_move_sequence(chi0, chi0, target, 5.0, 2.0,
                                                             1.99), chi0)[:3]])
    assert np.sum(steps ** 2) <= np.sum(fm ** 2) + 1e-9


TANK = QuadrupleTank()
PROC = TANK.discretize(5.0)
CHI0 = np.array([39.58, 38.15])
XI0 = TANK.steady_state(CHI0)


@pytest.mark.parametrize("solver", [pytest.param("clarabel", marks=pytest.mark.slow), "daqp"])
def test_quadruple_tank_se_tracks_without_oscillation_or_offset(solver):
    """Valve 1 sticky: [12.00, 12.19] -> [13, 13] -> back, 1500 s each (paper tuning),
    with either node solver of the branch and bound."""
    sp = np.vstack([np.tile([12.0, 12.19], (20, 1)), np.tile([13.0, 13.0], (300, 1)),
                    np.tile([12.0, 12.19], (300, 1))]).T
    plant = hammerstein([valve(6.0, 2.0, dt=5.0, name="V1"),
                         valve(0.0, 0.0, dt=5.0, name="V2")], PROC)
    se = StictionEmbeddingMPC(PROC, HeStiction([6.0, 0.0], [2.0, 0.0]), N=50,
                              Q=np.diag([1e3, 1e3, 1, 1, 1e-6, 1e-6]), Qs=np.diag([10.0, 100.0]),
                              QN=100 * np.eye(6), x0=np.r_[CHI0, XI0], u0=CHI0, Nb=5,
                              warm_start="four_move", solver=solver)
    res = closed_loop(plant, se, sp, np.r_[CHI0, XI0])
    ptp, off = interval_stats(res.outputs, res.y_sp, 5.0, window=200.0)
    assert ptp[1:, 0].max() < 0.05
    assert off[1:].max() < 0.02
    assert res.valve_mismatch.max() < 1e-6
    assert np.ptp(res.chi[0]) > 1.0               # the sticky valve did move


def test_se_block_snapshot_restores_its_warm_start():
    """As a python-control block the SE-MPC re-steps a sample from a snapshot: the
    warm start in progress must be part of it, or a re-step would skip moves."""
    se = PureWarmStartMPC(P, LAW, N=10, Q=Q_SISO, QN=100 * Q_SISO, x0=Z0, u0=[50.0],
                          Qs=np.eye(1))
    y = P.h(Z0[1:])
    snap = se.snapshot()
    first = se.step(y, [60.0])
    se.restore(snap)
    np.testing.assert_array_equal(se.step(y, [60.0]), first)
    second = se.step(y, [60.0])
    assert not np.array_equal(second, first)        # the sequence went on


def test_first_move_of_a_stuck_valve_is_centered():
    """The revised cost leaves a stuck valve's input anywhere in the band; the applied
    move is the one at the valve position, within the bounds on u and Delta u."""
    se = StictionEmbeddingMPC(P, LAW, N=4, Q=Q_SISO, QN=100 * Q_SISO, x0=Z0, u0=[50.0],
                              Qs=np.eye(1))
    X = np.full((5, 4), 50.0)                       # the valve stays at 50: stuck
    se.state.v_prev = np.array([54.0])
    U = np.array([[54.9], [55.0], [55.0], [55.0]])
    np.testing.assert_allclose(se._center_first_move(U, X, np.array([50.0]))[:, 0],
                               [50.0, 55.0, 55.0, 55.0])
    # Delta u bound a fS = 12.5 to u_1 = 63 keeps u_0 >= 50.5
    U[1:] = 63.0
    assert se._center_first_move(U, X, np.array([50.0]))[0, 0] == pytest.approx(50.5)
    X[1, 0] = 57.0                                  # a slip: u_0 sets chi_0, untouched
    np.testing.assert_array_equal(se._center_first_move(U, X, np.array([50.0])), U)


def test_overestimated_static_friction_does_not_make_the_valve_hunt():
    """fS_hat = 8 for a valve with fS = 6 (Figure 15, e_S = -2): a first move on the
    band edge of the model would slip the real valve every sample."""
    from stictiontools.experiments import common
    res = common.run("SE", fs_hat=8.0, scale=0.3)
    moves = np.count_nonzero(np.abs(np.diff(res.chi[0])) > 1e-9)
    assert moves <= 12              # 6 here (two moves per set point); 140 of 140 samples
                                    # when the band-edge first move was applied
