"""Property tests (hypothesis, seeded): the valve laws, the exact inverse at the edge of
its domain (7), and the quadruple tank over long runs of arbitrary valve inputs."""
import numpy as np
from hypothesis import given, settings, strategies as st

from stictiontools import HeStiction, HeStandardStiction, QuadrupleTank
from stictiontools.valves import STICK

FRICTION = st.tuples(st.floats(0.01, 20.0), st.floats(0.0, 1.0)).map(
    lambda t: (t[0], t[0] * t[1]))                     # fs > 0, 0 <= fd <= fs
SIGNAL = st.lists(st.floats(-20.0, 120.0), min_size=2, max_size=200)


EIGHTHS = st.integers(-160, 960).map(lambda i: i / 8.0)    # exact in binary


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.integers(1, 160), st.integers(0, 160), st.lists(EIGHTHS, min_size=2, max_size=200),
       EIGHTHS)
def test_semiphysical_M1_is_the_standard_law(fs8, fd8, u, x0):
    """On numbers exact in binary (eighths) both recursions do exact arithmetic: their
    identity is then bit for bit, whatever the input."""
    fs, fd = fs8 / 8.0, min(fd8, fs8) / 8.0
    u = np.array(u)
    he = HeStiction(fs, fd, M=1.0, limits=None).simulate(u, x0)
    np.testing.assert_array_equal(he, HeStandardStiction(fs, fd).simulate(u, x0))


@settings(max_examples=200, deadline=None, derandomize=True)
@given(FRICTION, st.floats(0.05, 1.99), SIGNAL, st.floats(0.0, 100.0))
def test_law_sticks_exactly_in_its_band_and_stays_in_travel(friction, M, u, x0):
    fs, fd = friction
    law = HeStiction(fs, fd, M)
    x = x0
    for v in u:
        chi = float(law.step(x, v))
        assert 0.0 <= chi <= 100.0
        if law.mode(x, v) == STICK:
            assert chi == x
        else:
            assert abs(v - x) > fs
        x = chi


@settings(max_examples=300, deadline=None, derandomize=True)
@given(FRICTION, st.floats(0.05, 1.99), st.floats(10.0, 90.0), st.sampled_from([1, -1]),
       st.integers(-4, 4))
def test_inverse_and_domain_agree_at_the_edge(friction, M, ut_prev, sign, ulps):
    """Right at |u~ - u~_prev| = M (fS - fD), within a few ulps: the domain test (7)
    says True exactly when the law, fed the exact inverse (6), lands on u~."""
    fs, fd = friction
    law = HeStiction(fs, fd, M, limits=None)
    w = M * (fs - fd)
    ut = ut_prev + sign * w
    ut = ut + ulps * np.spacing(ut)
    u = law.inverse(ut, ut_prev, method="exact")
    inside = bool(law.in_domain(ut, ut_prev))
    if inside:
        assert np.isfinite(u)
        assert abs(float(law.step(ut_prev, u)) - ut) <= 1e-9 * max(1.0, abs(ut))
    else:
        assert np.isnan(u)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(0.0, 100.0), st.floats(0.0, 100.0)), min_size=20,
                max_size=40), st.integers(20, 100))
def test_tank_stays_finite_nonnegative_and_bounded(moves, hold):
    """2000-odd samples of arbitrary valve positions: the levels stay finite, >= 0 and
    below the full-open equilibrium, and the float fast path equals the numpy one."""
    tank = QuadrupleTank()
    proc = tank.discretize(5.0)
    top = tank.steady_state([100.0, 100.0]) * 1.0001 + 1e-9
    x = tank.steady_state([39.58, 38.15])
    for chi in moves:
        for _ in range(hold):
            x = proc.f(x, chi)
        assert np.all(np.isfinite(x)) and np.all(x >= 0) and np.all(x <= top)
        np.testing.assert_allclose(proc.f(x, chi), proc.f_generic(x, chi), rtol=1e-13,
                                   atol=1e-13)
