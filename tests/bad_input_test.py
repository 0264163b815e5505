"""Bad input, table-driven: each is a ValueError/TypeError (API) or exit status 2 with
one line (CLI), whose message names the parameter and is raised by this package (never
a traceback from inside numpy or cvxpy), and none is silent."""
import traceback

import numpy as np
import pytest

from stictiontools import (HeStiction, QuadrupleTank, QuadrupleTankParams, closed_loop,
                           hammerstein, operating_point, simulate_open_loop, valve)
from stictiontools.cli import main
from stictiontools.mpc import (EKF, StictionEmbeddingMPC, StictionInversionMPC,
                               StictionUnawareMPC, UnawareModel)

TANK = QuadrupleTank()
PROC = TANK.discretize(5.0)
CHI0 = np.array([39.58, 38.15])
XI0 = TANK.steady_state(CHI0)
SU = dict(N=5, Q=np.diag([1, 1, 1e-6, 1e-6]), x0=XI0, u0=CHI0)
SE = dict(N=5, Q=np.diag([1e3, 1e3, 1, 1, 1e-6, 1e-6]), Qs=np.diag([10.0, 100.0]),
          x0=np.r_[CHI0, XI0], u0=CHI0)
LAW = HeStiction([6.0, 0.0], [2.0, 0.0])


def plant(dt=5.0):
    return hammerstein([valve(6.0, 2.0, dt=dt, name="V1"), valve(0.0, 0.0, dt=dt, name="V2")],
                       TANK.discretize(dt))


def su(**kw):
    return StictionUnawareMPC(PROC, **dict(SU, **kw))


def se(**kw):
    return StictionEmbeddingMPC(PROC, kw.pop("law", LAW), **dict(SE, **kw))


API = [
    (lambda: HeStiction(fs=1.0, fd=2.0), ValueError, "fd"),
    (lambda: HeStiction(fs=-1.0, fd=0.0), ValueError, "fs"),
    (lambda: HeStiction(fs=np.nan, fd=0.0), ValueError, "fs"),
    (lambda: HeStiction(1.0, 0.5, M=2.0), ValueError, "M"),
    (lambda: HeStiction(1.0, 0.5, limits=(10.0, 0.0)), ValueError, "limits"),
    (lambda: HeStiction([1.0, 2.0], [0.5, 0.5, 0.5]), ValueError, "fs"),
    (lambda: LAW.simulate(np.zeros((5, 3)), 0.0), ValueError, "u"),
    (lambda: LAW.simulate(np.full((3, 2), np.nan), 0.0), ValueError, "NaN"),
    (lambda: LAW.inverse([1.0, 1.0], [0.0, 0.0], method="bogus"), ValueError, "method"),
    (lambda: QuadrupleTank("nope"), ValueError, "preset"),
    (lambda: QuadrupleTankParams(gamma=(1.2, 0.6)), ValueError, "gamma"),
    (lambda: TANK.discretize(-1.0), ValueError, "dt"),
    (lambda: TANK.discretize(5.0, nsub=0), ValueError, "nsub"),
    (lambda: TANK.discretize(1e6), ValueError, "dt"),
    (lambda: operating_point(PROC), ValueError, "exactly one"),
    (lambda: operating_point(PROC, chi=[1.0, 2.0, 3.0]), ValueError, "chi"),
    (lambda: operating_point(PROC, y=[50.0, 1.0]), ValueError, "travel"),
    (lambda: operating_point(PROC, chi=[-5.0, -5.0]), ValueError, "travel"),
    (lambda: PROC.f(XI0, [np.nan, 1.0]), ValueError, "chi"),
    (lambda: hammerstein(valve(6.0, 2.0, dt=1.0, name="V1"), PROC), ValueError, "dt"),
    (lambda: hammerstein(valve(6.0, 2.0, dt=5.0, name="V1"), PROC), ValueError, "valves"),
    (lambda: hammerstein([valve(6.0, 2.0, dt=5.0, name="V"), valve(0.0, 0.0, dt=5.0, name="V")],
                         PROC), ValueError, "names"),
    (lambda: hammerstein("V1", PROC), TypeError, "valves"),
    (lambda: simulate_open_loop(plant(), np.zeros((3, 10)), np.zeros(6)), ValueError, "U"),
    (lambda: simulate_open_loop(plant(), np.zeros((2, 10)), np.zeros(5)), ValueError, "X0"),
    (lambda: closed_loop(plant(2.0), su(), [12.0, 12.0], np.r_[CHI0, XI0], T=3),
     ValueError, "sample time"),
    (lambda: closed_loop(plant(), su(), np.zeros((3, 4)), np.r_[CHI0, XI0]),
     ValueError, "setpoints"),
    (lambda: closed_loop(plant(), su(), [12.0, 12.0], np.r_[CHI0, XI0]), ValueError, "T"),
    (lambda: closed_loop(plant(), su(), [12.0, 12.0], np.r_[CHI0, XI0], T=3, v_cov=-1.0),
     ValueError, "v_cov"),
    (lambda: su(N=0), ValueError, "N"),
    (lambda: su(Q=np.eye(3)), ValueError, "Q"),
    (lambda: su(S=-np.eye(2)), ValueError, "S"),
    (lambda: su(u_min=50.0, u_max=10.0), ValueError, "u_min"),
    (lambda: su(x0=XI0[:3]), ValueError, "x0"),
    (lambda: su(Q=1e12 * np.diag([1, 1, 1e-6, 1e-6])), ValueError, "weights"),
    (lambda: su(solver="nosuch"), ValueError, "solver"),
    (lambda: su(solver="clarabel", solver_opts=dict(max_itr=5)), ValueError, "solver_opts"),
    (lambda: su().step(XI0[:1], [12.0, 12.0]), ValueError, "y"),
    (lambda: su().step("12, 12", [12.0, 12.0]), TypeError, "y"),
    (lambda: su().step(XI0[:2], [np.nan, 12.0]), ValueError, "y_sp"),
    (lambda: su().step(XI0[:2], [12.0, 12.0, 12.0]), ValueError, "y_sp"),
    (lambda: StictionInversionMPC(PROC, LAW, a=2.0, **SU), ValueError, "a"),
    (lambda: StictionInversionMPC(PROC, "valve", **SU), TypeError, "valve"),
    (lambda: StictionInversionMPC(PROC, LAW, inverse="bogus", **SU), ValueError, "inverse"),
    (lambda: se(R=np.eye(2)), ValueError, "R and S"),
    (lambda: se(cost="standard"), ValueError, "Qs"),
    (lambda: StictionEmbeddingMPC(PROC, LAW, N=5, Q=SE["Q"], x0=SE["x0"], u0=CHI0),
     ValueError, "Qs"),
    (lambda: se(Nb=6), ValueError, "Nb"),
    (lambda: se(time_limit=-1.0), ValueError, "time_limit"),
    (lambda: se(law=HeStiction([5e-4, 0.0], [0.0, 0.0])), ValueError, "stick margin"),
    (lambda: se(miqp="scip", solver="daqp"), ValueError, "solver"),
    (lambda: se(estimator="bogus"), ValueError, "estimator"),
    (lambda: se(hold=-1.0), ValueError, "hold"),
    (lambda: se(settle=0), ValueError, "settle"),
    (lambda: se(friction_tolerance=-0.1), ValueError, "friction_tolerance"),
    (lambda: se(target_filter=0.0), ValueError, r"target_filter must be in \(0, 1\]"),
    (lambda: se(target_filter=1.5), ValueError, "target_filter"),
    (lambda: se(target_filter=np.nan), ValueError, "target_filter"),
    (lambda: EKF(UnawareModel(PROC), XI0, R=np.zeros((2, 2))), ValueError, "R"),
    (lambda: EKF(UnawareModel(PROC), XI0, gate=0.0), ValueError, "gate"),
    (lambda: su().to_iosys(outputs=("u", "bogus")), ValueError, "outputs"),
]


@pytest.mark.parametrize("call, kind, word", API, ids=[f"api{i}" for i in range(len(API))])
def test_api_bad_input(call, kind, word):
    with pytest.raises(kind, match=word) as info:
        call()
    last = traceback.extract_tb(info.value.__traceback__)[-1].filename
    assert "stictiontools" in last, f"raised inside {last}"


def cli_cases(tmp):
    csv = tmp / "u.csv"
    csv.write_text("40\n41\n43\n")
    empty = tmp / "empty.csv"
    empty.write_text("")
    text = tmp / "text.csv"
    text.write_text("40\nabc\n")
    out = ["--output", str(tmp / "o.csv")]
    blocker = tmp / "file"
    blocker.write_text("x")
    return [
        (["linearize", "--Ts", "1e6"], "dt"),
        (["linearize", "--chi", "-5", "-5"], "travel"),
        (["linearize", "--Ts", "-1"], "dt"),
        (["linearize", "--chi", "0", "0"], "empty tank"),
        (["valve", "--fs", "1", "--fd", "2", "--input", str(csv)] + out, "fd"),
        (["valve", "--fs", "1", "--fd", "0", "--input", str(empty)] + out, "no data"),
        (["valve", "--fs", "1", "--fd", "0", "--x0", "inf", "--input", str(csv)] + out, "x0"),
        (["valve", "--fs", "1", "--fd", "0", "--input", str(tmp / "nope.csv")] + out, "input"),
        (["valve", "--fs", "1", "--fd", "0", "--input", str(text)] + out, "non-numeric"),
        (["valve", "--fs", "1", "2", "--fd", "0", "--input", str(csv)] + out, "fs"),
        (["reproduce", "fig99", "--out", str(tmp / "r")], "unknown study"),
        (["reproduce", "table2", "--noise-levels", "-1", "--out", str(tmp / "r")],
         "noise levels"),
        (["reproduce", "fig9", "--out", str(blocker / "sub")], "writable"),
    ]


@pytest.mark.parametrize("i", range(13))
def test_cli_bad_input(tmp_path, capsys, i):
    args, word = cli_cases(tmp_path)[i]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0], err
    assert not (tmp_path / "o.csv").exists()


def test_there_are_at_least_forty_cases():
    assert len(API) + 13 >= 40
