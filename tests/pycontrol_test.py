"""python-control fluency: responses, any discrete plant, the backend, the quickstart."""
import re
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest

from stictiontools import (HeStiction, closed_loop, hammerstein,
                           linearize, operating_point, simulate_open_loop, valve)
from stictiontools.experiments import common
from stictiontools.mpc import (StictionEmbeddingMPC, StictionInversionMPC,
                               StictionUnawareMPC)

PROC, XI0 = common.tank()          # the studies' tank at the operating point of (28)
CHI0 = common.CHI0
SU = dict(N=10, Q=np.diag([1, 1, 1e-6, 1e-6]), S=np.diag([10.0, 100.0]),
          R=np.diag([1e3, 1e3]), QN=100 * np.eye(4))
SE = dict(N=10, Nb=3, Q=np.diag([1e3, 1e3, 1, 1, 1e-6, 1e-6]), Qs=np.diag([10.0, 100.0]),
          QN=100 * np.eye(6))
LAW = HeStiction([6.0, 0.0], [2.0, 0.0])
SP = np.tile([[12.5], [12.5]], (1, 12))


def test_importing_the_package_keeps_the_matplotlib_backend():
    code = ("import matplotlib; matplotlib.use('svg'); import stictiontools, "
            "stictiontools.plotting, stictiontools.experiments.fig14; "
            "print(matplotlib.get_backend())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "svg"


def tank_plant(process=PROC):
    return hammerstein([valve(6.0, 2.0, dt=5.0, name="V1"), valve(0.0, 0.0, dt=5.0, name="V2")],
                       process)


def test_closed_loop_returns_time_response_data():
    res = closed_loop(tank_plant(), StictionUnawareMPC(PROC, x0=XI0, u0=CHI0, **SU), SP,
                      np.r_[CHI0, XI0])
    assert isinstance(res, control.TimeResponseData)
    assert res.outputs.shape == (2, 12) and res.inputs.shape == (2, 12)
    assert res.states.shape == (6, 12)
    assert res.output_labels == ["y[0]", "y[1]"] and res.input_labels == ["u[0]", "u[1]"]
    for key, shape in (("x_hat", (4, 12)), ("d_hat", (2, 12)), ("x_ss", (4, 12)),
                       ("u_ss", (2, 12)), ("v", (2, 12)), ("chi", (2, 12))):
        assert getattr(res, key).shape == shape, key
    for key in ("solve_time", "target_residual", "valve_mismatch", "nis", "nodes",
                "fallbacks", "rejected", "status_code"):
        assert getattr(res, key).shape == (12,), key
    assert res.plan.shape == (12, 10, 2) and len(res.status) == 12
    import matplotlib
    matplotlib.use("Agg", force=True)
    assert res.plot() is not None                      # python-control's plot works


def linear_tank():
    op = operating_point(PROC, chi=CHI0)
    return linearize(PROC, op.xi, op.chi)                 # a control.StateSpace, dt = 5


@pytest.mark.parametrize("make", [
    lambda P: StictionUnawareMPC(P, x0=XI0, u0=CHI0, **SU),
    lambda P: StictionInversionMPC(P, LAW, x0=XI0, u0=CHI0, **SU),
    lambda P: StictionEmbeddingMPC(P, LAW, x0=np.r_[CHI0, XI0], u0=CHI0, **SE),
], ids=["SU", "SI", "SE"])
def test_a_state_space_process_serves_every_mpc(make):
    """A control.StateSpace is the process of the MPCs and of the plant (it failed
    with AttributeError 'StateSpace' object has no attribute 'm')."""
    ss = linear_tank()
    assert isinstance(ss, control.StateSpace)
    res = closed_loop(tank_plant(ss), make(ss), SP, np.r_[CHI0, XI0])
    assert res.ok
    assert np.abs(res.outputs[:, -1] - 12.0).max() < 1.0      # moving toward 12.5


def test_a_nonlinear_iosystem_process_matches_the_native_one():
    sys_ = PROC.to_iosys()                                # control.NonlinearIOSystem
    assert isinstance(sys_, control.NonlinearIOSystem)
    a = closed_loop(tank_plant(), StictionUnawareMPC(PROC, x0=XI0, u0=CHI0, **SU), SP,
                    np.r_[CHI0, XI0])
    b = closed_loop(tank_plant(sys_), StictionUnawareMPC(sys_, x0=XI0, u0=CHI0, **SU), SP,
                    np.r_[CHI0, XI0])
    np.testing.assert_allclose(b.outputs, a.outputs, atol=1e-4)   # finite-difference Jacobians


def test_simulators_take_a_plant_interconnected_by_hand():
    V = valve([6.0, 0.0], [2.0, 0.0], dt=5.0, name="V")
    P = PROC.to_iosys(name="P")
    plant = control.interconnect(
        [V, P], connections=[["P.chi[0]", "V.chi[0]"], ["P.chi[1]", "V.chi[1]"]],
        inplist=["V.u[0]", "V.u[1]"], outlist=["P.y[0]", "P.y[1]", "V.chi[0]", "V.chi[1]"],
        inputs=["u[0]", "u[1]"], outputs=["y[0]", "y[1]", "chi[0]", "chi[1]"], dt=5.0)
    U = np.tile([[44.0], [40.0]], (1, 20))
    ours = simulate_open_loop(plant, U, np.r_[CHI0, XI0])
    ref = simulate_open_loop(tank_plant(), U, np.r_[CHI0, XI0])
    np.testing.assert_allclose(ours.outputs, ref.outputs, atol=1e-12)
    np.testing.assert_allclose(ours.chi, ref.chi, atol=1e-12)
    res = closed_loop(plant, StictionUnawareMPC(PROC, x0=XI0, u0=CHI0, **SU), SP,
                      np.r_[CHI0, XI0])
    ref = closed_loop(tank_plant(), StictionUnawareMPC(PROC, x0=XI0, u0=CHI0, **SU), SP,
                      np.r_[CHI0, XI0])
    np.testing.assert_allclose(res.outputs, ref.outputs, atol=1e-9)


def test_readme_quickstart_runs():
    text = (Path(__file__).parent.parent / "README.md").read_text()
    block = re.search(r"## Quickstart.*?```python\n(.*?)```", text, re.S)
    assert block, "README has a Quickstart with a python block"
    code = block.group(1)
    assert len(code.strip().splitlines()) <= 15
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    env = {}
    exec(compile(code, "README quickstart", "exec"), env)
    plt.close("all")
    res = env["res"]
    assert isinstance(res, control.TimeResponseData) and res.ok
