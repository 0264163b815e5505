"""Offset-free MPC core (Section 3.2): models, EKF, target, dynamic optimizer, closed loop."""
import warnings

import cvxpy as cp
import numpy as np
import pytest

from stictiontools import (HeStiction, LinearProcess, QuadrupleTank, hammerstein,
                           valve)
from stictiontools.metrics import interval_stats, jcl, jcl_weights
from stictiontools.mpc import (EKF, CompiledQP, DynamicOptimizer, EmbeddingModel,
                               LinearModel, StictionInversionMPC, StictionUnawareMPC,
                               TargetOptimizer, UnawareModel, rest_target)
from stictiontools.mpc.status import Status
from stictiontools.simulate import closed_loop

TANK = QuadrupleTank()
PROC = TANK.discretize(5.0)
CHI0 = np.array([39.58, 38.15])
XI0 = TANK.steady_state(CHI0)
# Section 4.2 tuning of SU and SI
TUNING = dict(N=50, Q=np.diag([1, 1, 1e-6, 1e-6]), S=np.diag([10.0, 100.0]),
              R=np.diag([1e3, 1e3]), QN=100 * np.eye(4))


def tank_plant(fs1=0.0, fd1=0.0):
    return hammerstein([valve(fs1, fd1, dt=5.0, name="V1"),
                        valve(0.0, 0.0, dt=5.0, name="V2")], PROC)


def unaware(**kw):
    return StictionUnawareMPC(PROC, x0=XI0, u0=CHI0, **dict(TUNING, **kw))


def inversion(fs=0.0, fd=0.0, **kw):
    return StictionInversionMPC(PROC, HeStiction([fs, 0.0], [fd, 0.0]), chi_op=CHI0,
                                x0=XI0, u0=CHI0, **TUNING, **kw)


@pytest.mark.parametrize("make", [unaware, inversion], ids=["SU-nonlinear", "SI-linear"])
def test_offset_free_under_input_disturbance(make):
    """Healthy valves, +5 % unmeasured disturbance on valve 1: no offset after settling."""
    res = closed_loop(tank_plant(), make(), [12.0, 12.19], np.r_[CHI0, XI0], T=200,
                      input_disturbance=[5.0, 0.0])
    assert np.abs(res.outputs[0] - 12.0).max() > 1e-2      # the disturbance did move y1
    np.testing.assert_allclose(res.outputs[:, -10:].T, np.tile([12.0, 12.19], (10, 1)),
                               atol=1e-3)
    np.testing.assert_allclose(res.d_hat[:, -1], [5.0, 0.0], atol=1e-3)
    assert np.all(res.status_code == Status.OK)


@pytest.mark.parametrize("make", [unaware, lambda: inversion(6.0, 2.0)], ids=["SU", "SI"])
def test_sticky_valve_keeps_oscillating(make):
    """Valve 1 with fS = 6, fD = 2, M = 1.99: a sustained oscillation around the set point
    (the paper's Figure 14; measured 1.3 cm peak-to-peak for SU, 0.5 cm for SI)."""
    sp = np.vstack([np.tile([12.0, 12.19], (20, 1)), np.tile([13.0, 13.0], (280, 1))]).T
    res = closed_loop(tank_plant(6.0, 2.0), make(), sp, np.r_[CHI0, XI0])
    late = res.outputs[0, -80:]                 # the last 400 s
    assert np.ptp(late) > 0.2
    assert abs(late.mean() - 13.0) < 0.5        # around the set point, not away from it
    assert np.ptp(res.chi[0, -80:]) > 1.0       # the valve keeps slipping


def test_nonlinear_target_is_exact_equilibrium():
    tgt = TargetOptimizer(UnawareModel(PROC), u_min=0.0, u_max=100.0)
    d = np.array([1.5, -2.0])
    res = tgt.solve([13.0, 12.5], d, guess=(XI0, CHI0))
    x, u = res.x, res.u
    assert res.residual < 1e-9
    np.testing.assert_allclose(PROC.f(x, u + d), x, atol=1e-8)
    np.testing.assert_allclose(PROC.h(x), [13.0, 12.5], atol=1e-8)


def test_linear_target_and_unreachable_set_point():
    model = LinearModel(PROC, CHI0)
    tgt = TargetOptimizer(model, u_min=0.0, u_max=100.0)
    res = tgt.solve([12.5, 12.5], np.zeros(2))
    assert res.residual < 1e-8
    np.testing.assert_allclose(model.C @ res.x, [12.5, 12.5], atol=1e-8)
    # too high for the valves: closest feasible equilibrium, valves at the limit
    res = tgt.solve([60.0, 60.0], np.zeros(2))
    x, u = res.x, res.u
    assert res.residual < 1e-8 and np.all(model.C @ x < 59.0)
    assert np.max(u) == pytest.approx(100.0, abs=1e-5)
    # brute force: no feasible equilibrium on a grid of inputs is closer to the set point
    grid = np.linspace(0, 100, 101)
    best = min(np.sum((model.C @ np.linalg.solve(np.eye(4) - model.A,
                                                 model.B @ [a, b] + model.offset)
                       - 60.0) ** 2) for a in grid for b in grid)
    assert np.sum((model.C @ x - 60.0) ** 2) <= best + 1e-6


def se_target(u_lo=0.0, u_hi=100.0):
    model = EmbeddingModel(HeStiction([6.0, 0.0], [2.0, 0.0]), PROC)
    return model, rest_target(model, [6.0 - 1e-4], u_min=u_lo, u_max=u_hi)  # (22)


def test_sticky_target_accepts_any_input_in_the_stick_band():
    model, tgt = se_target()
    z0 = np.r_[CHI0, XI0]
    d = np.zeros(2)
    res = tgt.solve([13.0, 13.0], d, guess=(z0, CHI0))
    x, u = res.x, res.u
    assert res.residual < 1e-8
    np.testing.assert_allclose(model.C @ x, [13.0, 13.0], atol=1e-8)
    chi_ss = x[0]
    for offset in (-5.5, 0.0, 5.5):   # inputs anywhere in the band keep the valve at rest
        _, tg = se_target(u_lo=[chi_ss + offset, 0.0], u_hi=[chi_ss + offset, 100.0])
        r2 = tg.solve([13.0, 13.0], d, guess=(x, u))
        assert r2.residual < 1e-8
        assert r2.u[0] == pytest.approx(chi_ss + offset, abs=1e-6)
        np.testing.assert_allclose(model.C @ r2.x, [13.0, 13.0], atol=1e-7)


def test_sticky_target_stays_within_the_travel():
    """[100, 100] is beyond reach: the valve target stays at its end stop (it was
    105.999 %, an input at the travel limit plus the stick band)."""
    model, tgt = se_target()
    res = tgt.solve([100.0, 100.0], np.zeros(2), guess=(np.r_[CHI0, XI0], CHI0))
    assert res.x[0] <= 100.0 + 1e-7 and res.residual < 1e-8


def all_problems():
    model = LinearModel(PROC, CHI0)
    yield TargetOptimizer(model).problem
    yield TargetOptimizer(UnawareModel(PROC)).problem
    tgt = se_target()[1]
    tgt.solve([13.0, 13.0], np.zeros(2), guess=(np.r_[CHI0, XI0], CHI0))
    yield tgt.problem
    yield DynamicOptimizer(model, 10, TUNING["Q"], R=TUNING["R"], S=TUNING["S"],
                           QN=TUNING["QN"], du_min=-15, du_max=15, y_min=0.0,
                           y_max=20.0).problem
    yield DynamicOptimizer(UnawareModel(PROC), 10, TUNING["Q"], R=TUNING["R"],
                           S=TUNING["S"]).problem
    yield DynamicOptimizer(EmbeddingModel(HeStiction(6.0, 2.0), PROC), 5,
                           np.diag([1e3, 1e3, 1, 1, 1e-6, 1e-6]), Qs=np.diag([10, 100]),
                           ltv=True).problem


@pytest.mark.parametrize("problem", list(all_problems()))
def test_problems_are_dpp_and_solve_without_warnings(problem):
    assert problem.is_dpp()
    for p in problem.parameters():
        if p.value is not None:
            continue                 # set by the problem's owner (bounds, a real solve)
        p.value = np.ones(p.shape) if "A" not in p.name() else np.eye(*p.shape[:1])
    with warnings.catch_warnings():
        warnings.simplefilter("error")           # "not DPP" and friends fail the test
        problem.solve(solver=cp.CLARABEL, canon_backend=cp.SCIPY_CANON_BACKEND)
        CompiledQP(problem, "clarabel").solve()


@pytest.mark.parametrize("solver", ["osqp", "clarabel"])
def test_compiled_solve_equals_cvxpy(rng, solver):
    model = LinearModel(PROC, CHI0)
    dyn = DynamicOptimizer(model, 20, TUNING["Q"], R=TUNING["R"], S=TUNING["S"],
                           QN=TUNING["QN"], du_min=-15.0, du_max=15.0, solver=solver)
    ref = CompiledQP(dyn.problem, "cvxpy", dict(solver=cp.CLARABEL))
    for _ in range(3):
        x0 = XI0 + rng.normal(0, 1, 4)
        dyn.dynamics.update(x0, rng.normal(0, 2, 2), None)
        plan = dyn.solve(x0, CHI0 + rng.normal(0, 5, 2), XI0 + 0.5, CHI0 + 2)
        U = plan.U
        obj = ref.solve().objective
        np.testing.assert_allclose(U, dyn.U.value, atol=1e-5)
        np.testing.assert_allclose(plan.objective, obj, rtol=1e-5)


def test_ekf_covariance_stays_symmetric_positive_definite(rng):
    for model, x0 in [(LinearModel(PROC, CHI0), XI0), (UnawareModel(PROC), XI0),
                      (EmbeddingModel(HeStiction([6.0, 0.0], [2.0, 0.0]), PROC),
                       np.r_[CHI0, XI0])]:
        ekf = EKF(model, x0, R=1e-9 * np.eye(2))     # tiny R: the hard case for P
        u = CHI0.copy()
        for k in range(10_000 if model.linear else 2_000):
            ekf.correct(model.C @ ekf.x + rng.normal(0, 1e-3, 2))
            u = np.clip(u + rng.normal(0, 1.0, 2), 20, 60)
            ekf.predict(u)
            if k % 500 == 0:
                np.testing.assert_array_equal(ekf.P, ekf.P.T)
                assert np.linalg.eigvalsh(ekf.P).min() > 0


def test_undetectable_disturbance_model_is_refused():
    sys = PROC and LinearModel(PROC, CHI0)
    import control
    one_output = LinearProcess(control.ss(sys.A, sys.B, [[1.0, 0, 0, 0]], 0, dt=5.0))
    with pytest.raises(ValueError, match="detectable"):
        StictionUnawareMPC(one_output, N=5, Q=np.eye(4), x0=XI0, u0=CHI0)


@pytest.mark.parametrize("kwargs, word", [(dict(N=0), "N"), (dict(Q=np.eye(3)), "Q"),
                                          (dict(S=-np.eye(2)), "S"),
                                          (dict(u_min=50.0, u_max=10.0), "u_min")])
def test_bad_controller_arguments(kwargs, word):
    args = dict(TUNING, **kwargs)
    with pytest.raises(ValueError, match=word):
        StictionUnawareMPC(PROC, x0=XI0, u0=CHI0, **args)


def test_inversion_requires_a_greater_than_two():
    with pytest.raises(ValueError, match="a must be > 2"):
        inversion(6.0, 2.0, a=2.0)


def test_solver_failure_is_recorded_not_swallowed():
    mpc = unaware(solver_opts=dict(max_iter=1))
    u = mpc.step(XI0[:2], [13.0, 13.0])
    assert mpc.last.status.code == Status.FAILED and "Clarabel" in mpc.last.status.message
    np.testing.assert_allclose(u, CHI0)          # documented fallback: the shifted plan


def test_jcl_by_hand():
    # signals in rows, samples in columns (python-control's layout)
    y = np.array([[1.0, 2.0], [2.0, 2.0]]).T
    sp = np.array([[1.0, 1.0], [1.0, 1.0]]).T
    chi = np.array([[10.0, 5.0], [12.0, 5.0]]).T
    chi_se = np.array([[10.0, 4.0], [10.0, 4.0]]).T
    S_p, R_p = jcl_weights("SU", dict(S=np.diag([10.0, 100.0]), R=np.diag([1e3, 1e3])))
    # errors 1 + 1 + 1 = 3; dchi: [2, 0] -> 10 * 4 = 40; deviation: 1e3 (1 + 4 + 1) = 6000
    assert jcl(y, sp, chi, chi_se, S_p, R_p) == pytest.approx(6043.0)
    S_se, R_se = jcl_weights("SE", dict(Qs=np.diag([10.0, 100.0]),
                                        Q=np.diag([1e3, 1e3, 1, 1, 1e-6, 1e-6])))
    np.testing.assert_array_equal(R_se, np.diag([1e3, 1e3]))
    ptp, off = interval_stats(np.array([[0.0, 1.0, 0.5, 3.0]]),
                              np.array([[0.0, 0.0, 3.0, 3.0]]), dt=1.0, window=2)
    np.testing.assert_allclose(ptp, [[1.0], [2.5]])
    np.testing.assert_allclose(off, [[1.0], [0.0]])


def block_loop(mpc, T=30):
    import control
    block = mpc.to_iosys()
    loop = control.interconnect(
        [tank_plant(6.0, 2.0), block],
        connections=[["plant.u[0]", "mpc.u[0]"], ["plant.u[1]", "mpc.u[1]"],
                     ["mpc.y[0]", "plant.y[0]"], ["mpc.y[1]", "plant.y[1]"]],
        inplist=["mpc.y_sp[0]", "mpc.y_sp[1]"],
        outlist=["plant.y[0]", "plant.y[1]", "plant.chi[0]", "plant.chi[1]",
                 "mpc.u[0]", "mpc.u[1]"], dt=5.0)
    return block, loop


def test_controller_as_python_control_block_matches_simulator():
    """As a block the controller solves once per sample despite python-control's
    repeated output evaluations: the interconnected loop equals closed_loop exactly;
    and its memory is reset at the first sample, so a second run is the same run."""
    import control
    kw = dict(TUNING, N=20)
    make = lambda: StictionInversionMPC(PROC, HeStiction([6.0, 0.0], [2.0, 0.0]),
                                        chi_op=CHI0, x0=XI0, u0=CHI0, **kw)
    T = 30
    sp = np.tile([13.0, 13.0], (T, 1)).T
    ref = closed_loop(tank_plant(6.0, 2.0), make(), sp, np.r_[CHI0, XI0])
    mpc = make()
    calls = []
    step = mpc.step
    mpc.step = lambda y, ysp: calls.append(1) or step(y, ysp)
    block, loop = block_loop(mpc, T)
    evals = []
    outfcn = block.outfcn
    block.outfcn = lambda t, x, u, p: evals.append(1) or outfcn(t, x, u, p)
    X0 = np.r_[CHI0, XI0, 0.0]                      # the block's state: sample counter
    io = control.input_output_response(loop, np.arange(T) * 5.0, sp, X0)
    np.testing.assert_array_equal(io.outputs[:2], ref.outputs)
    np.testing.assert_array_equal(io.outputs[4:], ref.inputs)
    assert len(calls) < 0.5 * len(evals)   # memoised: not one solve per output evaluation
    again = control.input_output_response(loop, np.arange(T) * 5.0, sp, X0)
    np.testing.assert_allclose(again.outputs, io.outputs, atol=1e-9, rtol=0)


def test_block_outputs_estimates_and_status():
    import control
    mpc = unaware(N=10)
    block = mpc.to_iosys(outputs=("u", "d_hat", "status"))
    assert block.output_labels == ["u[0]", "u[1]", "d_hat[0]", "d_hat[1]", "status"]
    out = block.output(0.0, [0.0], np.r_[XI0[:2], 12.5, 12.5])
    assert out[-1] == int(Status.OK) and out.shape == (5,)
    with pytest.raises(ValueError, match="outputs"):
        mpc.to_iosys(outputs=("u", "bogus"))
    assert isinstance(block, control.NonlinearIOSystem)
