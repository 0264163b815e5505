"""Process models: quadruple tank (26)/(27), presets, RK4 sensitivities, SISO plant."""
import numpy as np
import pytest

from stictiontools.linearize import operating_point
from stictiontools.processes import QuadrupleTank, QuadrupleTankParams, third_order_plant

CHI_SS = [39.58, 38.15]


@pytest.mark.parametrize("preset, xi_expected", [
    ("paper", [11.99, 12.19, 1.51, 1.42]),
    ("table1", [12.77, 11.36, 1.20, 1.75]),     # Table 1's literal K (docs/facts.md)
])
def test_presets_steady_state(preset, xi_expected):
    np.testing.assert_allclose(QuadrupleTank(preset).steady_state(CHI_SS), xi_expected,
                               atol=0.02)


def test_johansson_time_constants():
    tank = QuadrupleTank("johansson")
    xi = tank.steady_state([3.0, 3.0])
    np.testing.assert_allclose(xi, [12.4, 12.7, 1.8, 1.4], atol=0.2)
    Fx, _ = tank.rhs_jacobians(xi, [3.0, 3.0])
    np.testing.assert_allclose(-1.0 / np.diag(Fx), [62, 90, 23, 30], atol=1.0)


@pytest.mark.parametrize("nsub", [1, 3])
def test_rk4_jacobians_match_finite_differences(rng, nsub):
    proc = QuadrupleTank().discretize(5.0, nsub=nsub)
    for _ in range(5):
        xi, chi = rng.uniform(1, 19, 4), rng.uniform(10, 90, 2)
        A, B = proc.jacobians(xi, chi)
        eps = 1e-6
        Afd = np.column_stack([(proc.f(xi + eps * e, chi) - proc.f(xi - eps * e, chi))
                               / (2 * eps) for e in np.eye(4)])
        Bfd = np.column_stack([(proc.f(xi, chi + eps * e) - proc.f(xi, chi - eps * e))
                               / (2 * eps) for e in np.eye(2)])
        np.testing.assert_allclose(A, Afd, atol=1e-8)
        np.testing.assert_allclose(B, Bfd, atol=1e-8)


def test_float_rk4_equals_generic(rng):
    for nsub in (1, 4):
        proc = QuadrupleTank().discretize(2.5, nsub=nsub)
        for _ in range(20):
            xi, chi = rng.uniform(-1, 19, 4), rng.uniform(-5, 100, 2)
            np.testing.assert_allclose(proc.f(xi, chi), proc.f_generic(xi, chi),
                                       rtol=1e-14, atol=1e-14)
            for fast, ref in zip(proc.jacobians(xi, chi), proc.jacobians_generic(xi, chi)):
                np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-14)


def test_levels_never_negative_or_nan():
    proc = QuadrupleTank().discretize(5.0)
    xi = np.array([0.5, 0.0, 0.01, 2.0])
    for chi in ([0.0, 0.0], [-50.0, -50.0]):     # drained tank, impossible negative inflow
        x = xi.copy()
        for _ in range(50):
            x = proc.f(x, chi)
            assert np.all(np.isfinite(x)) and np.all(x >= 0)
        A, B = proc.jacobians(x, chi)
        assert np.all(np.isfinite(A)) and np.all(np.isfinite(B))


def test_equilibrium_is_fixed_point_of_rk4():
    proc = QuadrupleTank().discretize(5.0)
    xi = QuadrupleTank().steady_state(CHI_SS)
    np.testing.assert_allclose(proc.f(xi, CHI_SS), xi, atol=1e-12)
    op = operating_point(proc, chi=CHI_SS)
    np.testing.assert_allclose(op.xi, xi, atol=1e-10)


def test_third_order_plant():
    P = third_order_plant(1.0)
    assert P.dt == 1.0 and P.n == 3
    # DC gain of P(s) is 1: steady state of the discrete model too
    xi = np.linalg.solve(np.eye(3) - P.A, P.B[:, 0] * 10.0)
    assert P.h(xi)[0] == pytest.approx(10.0)
    poles = np.sort(np.abs(np.linalg.eigvals(P.A)))
    np.testing.assert_allclose(poles, np.sort(np.exp(-1.0 / np.array([10, 5, 1]))), rtol=1e-9)


@pytest.mark.parametrize("kwargs, word", [
    (dict(gamma=(1.2, 0.6)), "gamma"),
    (dict(A=(28.0, 32.0, 28.0)), "A"),
    (dict(K=(-1.0, 1.0)), "K"),
    (dict(a=(0.071, np.nan, 0.071, 0.057)), "a"),
])
def test_bad_tank_parameters(kwargs, word):
    with pytest.raises(ValueError, match=word):
        QuadrupleTankParams(**kwargs)


def test_bad_preset_and_sample_time():
    with pytest.raises(ValueError, match="preset"):
        QuadrupleTank("nope")
    with pytest.raises(ValueError, match="dt"):
        QuadrupleTank().discretize(-1.0)
    with pytest.raises(ValueError, match="nsub"):
        QuadrupleTank().discretize(5.0, nsub=0)
