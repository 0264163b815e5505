"""Operating point and matrix (28), in Python and through the command line."""
import json
import subprocess
import sys

import numpy as np
import pytest

from stictiontools.blocks import hammerstein, valve
from stictiontools.linearize import linearize, operating_point, plant_jacobians
from stictiontools.processes import QuadrupleTank

XI_PAPER = [11.99, 12.19, 1.51, 1.42]
A28 = [[0.9222, 0, 0.1958, 0], [0, 0.9451, 0, 0.1479], [0, 0, 0.7958, 0],
       [0, 0, 0, 0.8477]]
B28 = [[0.0304, 0.0019], [0.0009, 0.0231], [0, 0.0162], [0.0110, 0]]


def test_matrix_28_in_python():
    proc = QuadrupleTank().discretize(5.0)
    op = operating_point(proc, chi=[39.58, 38.15])
    np.testing.assert_allclose(op.xi, XI_PAPER, atol=0.02)
    sys = linearize(proc, op.xi, op.chi)
    assert sys.dt == 5.0
    np.testing.assert_allclose(sys.A, A28, atol=3e-4)
    np.testing.assert_allclose(sys.B, B28, atol=3e-4)


def test_table1_preset_does_not_reproduce_28():
    proc = QuadrupleTank("table1").discretize(5.0)
    op = operating_point(proc, chi=[39.58, 38.15])
    assert np.abs(op.xi - XI_PAPER).max() > 0.5


def test_linearize_cli_json():
    out = subprocess.run([sys.executable, "-m", "stictiontools", "linearize", "--json"],
                         capture_output=True, text=True, check=True).stdout
    data = json.loads(out)
    np.testing.assert_allclose(data["chi"], [39.58, 38.15])
    np.testing.assert_allclose(data["xi"], XI_PAPER, atol=0.02)
    np.testing.assert_allclose(data["A"], A28, atol=3e-4)
    np.testing.assert_allclose(data["B"], B28, atol=3e-4)


def test_operating_point_from_outputs():
    proc = QuadrupleTank().discretize(5.0)
    op = operating_point(proc, y=[13.0, 13.0])
    assert op.residual < 1e-9
    np.testing.assert_allclose(op.y, [13.0, 13.0], atol=1e-9)
    np.testing.assert_allclose(proc.f(op.xi, op.chi), op.xi, atol=1e-9)
    back = operating_point(proc, chi=op.chi)
    np.testing.assert_allclose(back.xi, op.xi, atol=1e-8)


def test_operating_point_arguments():
    proc = QuadrupleTank().discretize(5.0)
    with pytest.raises(ValueError, match="exactly one"):
        operating_point(proc)
    with pytest.raises(ValueError, match="chi"):
        operating_point(proc, chi=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="travel"):       # it gave chi2 = -46 %
        operating_point(proc, y=[50.0, 1.0])
    with pytest.raises(ValueError, match="travel"):
        operating_point(proc, chi=[-5.0, -5.0])
    with pytest.raises(ValueError, match="empty tank"):   # all-zero Jacobians there
        operating_point(proc, chi=[0.0, 0.0])


@pytest.mark.parametrize("Ts", [5.0, 60.0, 300.0])
def test_any_sample_time_gives_the_true_equilibrium_and_a_stable_model(Ts):
    """RK4 steps follow the tank's time constants: at Ts = 60 s one step was unstable
    (spurious operating point, unstable linear model)."""
    tank = QuadrupleTank()
    proc = tank.discretize(Ts)
    op = operating_point(proc, chi=[39.58, 38.15])
    np.testing.assert_allclose(op.xi, tank.steady_state([39.58, 38.15]), atol=1e-6)
    A = linearize(proc, op.xi, op.chi).A
    assert np.abs(np.linalg.eigvals(A)).max() < 1.0


def test_plant_jacobians_modes(rng):
    proc = QuadrupleTank().discretize(5.0)
    plant = hammerstein([valve(6.0, 2.0, dt=5.0, name="V1"),
                         valve(0.0, 0.0, dt=5.0, name="V2")], proc).hammerstein
    z = np.r_[40.0, 38.0, 12.0, 12.2, 1.5, 1.4]
    for u1, (dx, du) in [(43.0, (1.0, 0.0)), (50.0, (1 - 1.99, 1.99))]:
        Az, Bz = plant_jacobians(plant, z, [u1, 38.5])
        assert Az[0, 0] == pytest.approx(dx) and Bz[0, 0] == pytest.approx(du)
        assert Az[1, 1] == 0.0 and Bz[1, 1] == 1.0    # healthy valve: chi = u
        # away from the band edges the mode is locally constant: finite differences agree
        eps = 1e-6

        def step(zz, uu):
            c = plant.valve_step(zz[:2], uu)
            return np.r_[c, proc.f(zz[2:], c)]
        Afd = np.column_stack([(step(z + eps * e, [u1, 38.5]) - step(z - eps * e, [u1, 38.5]))
                               / (2 * eps) for e in np.eye(6)])
        np.testing.assert_allclose(Az, Afd, atol=1e-7)
