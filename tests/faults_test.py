"""Fault injection: no single bad sample, solver fault or target failure costs control.

Each controller (SU, SI, SE) runs on the quadruple tank, once clean and once with a
fault at one sample; the faulty run must end as close to its set point as the clean
one (within 0.05 cm, mean |e| over the last 20 samples), with finite estimates, and
the faulty sample's status must say what happened.
"""
import numpy as np
import pytest

from stictiontools import HeStiction, QuadrupleTank, hammerstein, valve
from stictiontools.mpc import (StictionEmbeddingMPC, StictionInversionMPC,
                               StictionUnawareMPC)
from stictiontools.mpc.errors import SolverError, TargetError
from stictiontools.mpc.status import Status

TANK = QuadrupleTank()
PROC = TANK.discretize(5.0)
CHI0 = np.array([39.58, 38.15])
XI0 = TANK.steady_state(CHI0)
SU_TUNING = dict(Q=np.diag([1, 1, 1e-6, 1e-6]), S=np.diag([10.0, 100.0]),
                 R=np.diag([1e3, 1e3]), QN=100 * np.eye(4))
SE_TUNING = dict(Q=np.diag([1e3, 1e3, 1, 1, 1e-6, 1e-6]), Qs=np.diag([10.0, 100.0]),
                 QN=100 * np.eye(6))
LAW = HeStiction([6.0, 0.0], [2.0, 0.0])
T, K = 160, 60                        # samples, the faulty one
SP = np.hstack([np.tile([[12.0], [12.19]], (1, 10)), np.tile([[13.0], [13.0]], (1, T - 10))])


def make(name, healthy=False):
    if name == "SU":
        return StictionUnawareMPC(PROC, N=20, x0=XI0, u0=CHI0, **SU_TUNING)
    if name == "SI":
        return StictionInversionMPC(PROC, LAW, N=20, x0=XI0, u0=CHI0, **SU_TUNING)
    return StictionEmbeddingMPC(PROC, LAW, N=20, Nb=3, x0=np.r_[CHI0, XI0], u0=CHI0,
                                warm_start="four_move", **SE_TUNING)


def plant(name):
    fs = 0.0 if name == "SU" else 6.0        # SU's loop would limit-cycle on a sticky valve
    return hammerstein([valve(fs, 2.0 if fs else 0.0, dt=5.0, name="V1"),
                        valve(0.0, 0.0, dt=5.0, name="V2")], PROC)


def run(name, fault=None):
    """The closed loop, with `fault(controller, k, y)` allowed to replace the call of
    sample K; returns (outputs, status of sample K, final estimate)."""
    pl, ctrl = plant(name).hammerstein, make(name)
    m = 2
    x = np.r_[CHI0, XI0]
    Y, status = [], None
    for k in range(T):
        y = PROC.h(x[m:])
        u = fault(ctrl, k, y) if (fault is not None and k == K) else None
        if u is None:
            u = ctrl.step(y, SP[:, k])
        if k == K:
            status = ctrl.last.status
        c = pl.valve_step(x[:m], u)
        x = np.r_[c, PROC.f(x[m:], c)]
        Y.append(PROC.h(x[m:]))
    return np.array(Y).T, status, ctrl.last


def measurement(value):
    def fault(ctrl, k, y):
        bad = y.copy()
        bad[0] = value if np.isscalar(value) else y[0] + value[0]
        return ctrl.step(bad, SP[:, k])
    return fault


def wrong_length(ctrl, k, y):
    with pytest.raises(ValueError, match=r"y must have shape \(2,\)"):
        ctrl.step(y[:1], SP[:, k])
    return ctrl.step(y, SP[:, k])                 # the refused call changed nothing


def solver_exception(ctrl, k, y):
    qp = ctrl.dynamic.qp
    solve = qp.solve

    def broken(*a, **kw):
        raise SolverError("injected solver fault")
    qp.solve = broken
    try:
        return ctrl.step(y, SP[:, k])
    finally:
        qp.solve = solve


def target_failure(ctrl, k, y):
    solve = ctrl.target.solve

    def broken(*a, **kw):
        raise TargetError("injected target failure")
    ctrl.target.solve = broken
    try:
        return ctrl.step(y, SP[:, k])
    finally:
        ctrl.target.solve = solve


FAULTS = {"nan": (measurement(np.nan), Status.REJECTED, "not finite"),
          "inf": (measurement(np.inf), Status.REJECTED, "not finite"),
          "spike": (measurement([50.0]), Status.REJECTED, "above the gate"),
          "wrong length": (wrong_length, None, ""),
          "solver exception": (solver_exception, Status.FAILED, "injected solver fault"),
          "target failure": (target_failure, Status.TARGET_NOT_REACHED,
                             "injected target failure")}
CLEAN = {}


def clean(name):
    if name not in CLEAN:
        CLEAN[name] = run(name)[0]
    return CLEAN[name]


@pytest.mark.parametrize("fault", list(FAULTS))
@pytest.mark.parametrize("name", ["SU", "SI", "SE"])
def test_one_fault_costs_no_control(name, fault):
    inject, code, words = FAULTS[fault]
    Y, status, last = run(name, inject)
    ref = clean(name)
    err = np.abs(Y[:, -20:] - SP[:, -20:]).mean()
    ref_err = np.abs(ref[:, -20:] - SP[:, -20:]).mean()
    assert err <= ref_err + 0.05, (err, ref_err)
    assert np.all(np.isfinite(last.x_hat)) and np.all(np.isfinite(last.d_hat))
    if code is not None:
        assert status.code == code and words in status.message
    assert not status.code == Status.OK or code is None


def test_a_real_jump_is_accepted_after_the_gate():
    """The gate rejects at most max_rejections samples in a row: a level that really
    moved by 50 cm is believed on the third sample."""
    ctrl = make("SU")
    y = PROC.h(XI0) + [50.0, 0.0]
    codes = []
    for _ in range(3):
        ctrl.step(y, [12.0, 12.19])
        codes.append(ctrl.last.status.code)
    assert codes[:2] == [Status.REJECTED] * 2 and codes[2] != Status.REJECTED
    assert ctrl.last.status.rejected == 0


def test_partly_failed_transmitter_corrects_with_the_other_output():
    ctrl = make("SU")
    ctrl.step([np.nan, 12.5], [12.0, 12.19])
    info = ctrl.last
    assert info.status.code == Status.REJECTED and "y[0]" in info.status.message
    assert info.x_hat[1] != pytest.approx(XI0[1])        # y[1] was used


def test_a_sample_with_a_fallback_and_the_time_limit_records_both():
    """Neither event hides the other in the status (a slow node finished by Clarabel
    in a search that also ran out of time)."""
    from stictiontools.mpc.controllers import OffsetFreeMPC
    from stictiontools.mpc.dynamic import PlanResult
    from stictiontools.mpc.status import StepStatus
    plan = PlanResult(None, None, "time_limit", 0.0, 4.0, nodes=900, fallbacks=1,
                      fallback="DAQP cycling: finished by Clarabel")
    st = OffsetFreeMPC._plan_status(None, StepStatus(), plan)
    assert st.code == Status.FALLBACK and st.nodes == 900 and st.fallbacks == 1
    assert "time limit" in st.message and "Clarabel" in st.message
