"""python-control blocks: valve blocks, plant (3), parameters per instance, dt checks."""
import control
import numpy as np
import pytest

from stictiontools.blocks import ValveBlock, hammerstein, valve
from stictiontools.processes import QuadrupleTank, third_order_plant
from stictiontools.simulate import simulate_open_loop
from stictiontools.valves import HeStiction


def tank_plant(fs1=6.0, fs2=0.0, fd1=2.0, fd2=0.0):
    proc = QuadrupleTank().discretize(5.0)
    return hammerstein([valve(fs1, fd1, dt=5.0, name="V1"),
                        valve(fs2, fd2, dt=5.0, name="V2")], proc)


def test_two_valves_keep_their_own_parameters():
    plant = tank_plant(fs1=6.0, fd1=2.0, fs2=1.0, fd2=0.5)
    z0 = np.r_[40.0, 40.0, 12.0, 12.2, 1.5, 1.4]
    u = np.tile([44.0, 44.0], (3, 1)).T        # e = 4: sticks in V1 (fS 6), slips in V2
    res = control.input_output_response(plant, np.array([0.0, 5.0, 10.0]), u, z0)
    chi = res.outputs[2:, 0]
    assert chi[0] == 40.0
    assert chi[1] == pytest.approx(40.0 + 1.99 * (4.0 - 0.5))


def test_valve_block_has_feedthrough_and_state():
    v = valve(5.0, 2.0, dt=1.0, name="V")
    assert v.nstates == 1 and v.state_labels == ["chi_prev[0]"]
    assert v.output(0, [0.0], [6.0])[0] == pytest.approx(1.99 * 4.0)
    assert v.dynamics(0, [0.0], [6.0])[0] == pytest.approx(1.99 * 4.0)


@pytest.mark.parametrize("u, A, B", [(2.0, 1.0, 0.0), (9.0, 1 - 1.99, 1.99)])
def test_mode_aware_linearize(u, A, B):
    v = valve(5.0, 2.0, dt=1.0, name="V")
    lin = v.linearize([0.0], [u])
    assert lin.dt == 1.0
    np.testing.assert_allclose([lin.A[0, 0], lin.B[0, 0], lin.C[0, 0], lin.D[0, 0]],
                               [A, B, A, B])


def test_healthy_valve_block_linearizes_to_identity():
    lin = valve(0.0, 0.0, dt=1.0).linearize([10.0], [20.0])
    np.testing.assert_allclose([lin.A[0, 0], lin.D[0, 0]], [0.0, 1.0])


def test_hammerstein_signals_any_number_of_valves():
    plant = tank_plant()
    assert plant.input_labels == ["u[0]", "u[1]"]
    assert plant.output_labels == ["y[0]", "y[1]", "chi[0]", "chi[1]"]
    assert plant.nstates == 6 and plant.dt == 5.0
    one_bank = hammerstein(valve([6.0, 0.0], [2.0, 0.0], dt=5.0, name="V"),
                           QuadrupleTank().discretize(5.0))
    z0 = np.r_[40.0, 38.0, 12.0, 12.2, 1.5, 1.4]
    u = np.tile([47.0, 39.0], (20, 1)).T
    a = simulate_open_loop(plant, u, z0)
    b = simulate_open_loop(one_bank, u, z0)
    np.testing.assert_array_equal(a.outputs, b.outputs)


def test_open_loop_matches_input_output_response(rng):
    """The plain loop and python-control agree to 1e-12 on plant (3)."""
    for plant, m, T, dt in [(tank_plant(), 2, 300, 5.0),
                            (hammerstein(valve(5.0, 2.0, dt=1.0, name="V"),
                                         third_order_plant()), 1, 300, 1.0)]:
        u = np.clip(45 + np.cumsum(rng.normal(0, 2, (m, T)), axis=1), 0, 100)
        z0 = np.r_[np.full(m, 40.0), np.full(plant.nstates - m, 1.0)]
        ours = simulate_open_loop(plant, u, z0)
        ref = control.input_output_response(plant, np.arange(T) * dt, u, z0)
        np.testing.assert_allclose(ours.outputs, ref.outputs[:-m], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.chi, ref.outputs[-m:], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours.states, ref.states, rtol=0, atol=1e-12)
        assert isinstance(ours, control.TimeResponseData)


def test_sample_time_mismatch_is_refused():
    with pytest.raises(ValueError, match="dt"):
        hammerstein(valve(6.0, 2.0, dt=1.0, name="V1"),
                    QuadrupleTank().discretize(5.0))


def test_wrong_number_of_valves_and_names():
    proc = QuadrupleTank().discretize(5.0)
    with pytest.raises(ValueError, match="valves"):
        hammerstein(valve(6.0, 2.0, dt=5.0), proc)
    with pytest.raises(ValueError, match="names"):
        hammerstein([valve(6.0, 2.0, dt=5.0, name="V"),
                     valve(0.0, 0.0, dt=5.0, name="V")], proc)
    with pytest.raises(ValueError, match="dt"):
        ValveBlock(HeStiction(1.0, 0.5), dt=0.0)


def test_simulate_shape_errors():
    plant = tank_plant()
    with pytest.raises(ValueError, match="U"):
        simulate_open_loop(plant, np.zeros((3, 10)), np.zeros(6))
    with pytest.raises(ValueError, match="transpose"):
        simulate_open_loop(plant, np.zeros((10, 2)), np.zeros(6))
    with pytest.raises(ValueError, match="X0"):
        simulate_open_loop(plant, np.zeros((2, 10)), np.zeros(5))


def test_hammerstein_wires_valves_by_position():
    """Two one-valve blocks, default names: 2 inputs u[0], u[1] and chi[0], chi[1]
    (it used to build one input label for two inputs without offset=1)."""
    proc = QuadrupleTank().discretize(5.0)
    plant = hammerstein([valve(6.0, 2.0, dt=5.0, name="V1"),
                         valve(0.0, 0.0, dt=5.0, name="V2")], proc)
    assert plant.ninputs == 2 and plant.input_labels == ["u[0]", "u[1]"]
    assert plant.output_labels[-2:] == ["chi[0]", "chi[1]"]
    res = simulate_open_loop(plant, np.tile([[44.0], [45.0]], (1, 3)),
                             np.r_[40.0, 40.0, 12.0, 12.2, 1.5, 1.4])
    np.testing.assert_allclose(res.chi[:, 0], [40.0, 45.0])    # V1 sticks, V2 follows
    with pytest.raises(ValueError, match="3 valves"):
        hammerstein([valve([6.0, 0.0], [2.0, 0.0], dt=5.0, name="V1"),
                     valve(0.0, 0.0, dt=5.0, name="V2")], proc)


@pytest.mark.parametrize("u1, dx, du", [(43.0, 1.0, 0.0), (46.0 + 1e-9, 1 - 1.99, 1.99),
                                        (46.0, 1.0, 0.0)])
def test_mode_aware_plant_linearization(u1, dx, du):
    """control.linearize of the plant at (and just past) a stick-band edge gives the
    stick or slip Jacobians, never the 1e6 of a finite difference across the jump."""
    plant = tank_plant()
    z = np.r_[40.0, 38.0, 12.0, 12.2, 1.5, 1.4]
    lin = control.linearize(plant, z, [u1, 38.5])
    assert isinstance(lin, control.StateSpace) and lin.dt == 5.0
    proc = QuadrupleTank().discretize(5.0)
    chi = np.array([plant.hammerstein.valve_step(z[:2], [u1, 38.5])[0], 38.5])
    A, B = proc.jacobians(z[2:], chi)
    np.testing.assert_allclose(lin.A[0, 0], dx)
    np.testing.assert_allclose(lin.B[0], [du, 0.0])
    np.testing.assert_allclose(lin.B[2:, 0], B[:, 0] * du, atol=1e-14)   # through the valve
    np.testing.assert_allclose(lin.A[2:, 2:], A)
    np.testing.assert_allclose(lin.D[2:], np.diag([du, 1.0]))            # chi = phi(., u)
    assert np.abs(lin.B).max() < 10
