"""Valve laws (4)-(8): identities between models, describing function, inverses, errors."""
import numpy as np
import pytest

from stictiontools.valves import (HeStiction, HeStandardStiction, KanoStiction,
                                  StenmanStiction, SLIP_DOWN, SLIP_UP, STICK)


def random_walk(rng, T, m, scale=3.0, start=50.0):
    return start + np.cumsum(rng.normal(0.0, scale, (T, m)), axis=0)


@pytest.mark.parametrize("fs, fd", [([5.0, 3.0, 2.0], [2.0, 1.0, 2.0]),
                                    ([0.5, 8.0, 1.0], [0.0, 7.9, 0.3])])
def test_semiphysical_M1_equals_standard_residual_form(rng, fs, fd):
    u = random_walk(rng, 3000, 3)
    he = HeStiction(fs, fd, M=1.0, limits=None).simulate(u, x0=50.0)
    std = HeStandardStiction(fs, fd).simulate(u, x0=50.0)   # u_r(0) = u(0) - x(0)
    np.testing.assert_array_equal(he, std)
    assert np.mean(np.diff(he, axis=0) != 0) > 0.1          # the valve both sticks and slips
    assert np.mean(np.diff(he, axis=0) == 0) > 0.1


def test_standard_law_with_inconsistent_residual_differs(rng):
    u = random_walk(rng, 500, 1)
    he = HeStiction([5.0], [2.0], M=1.0, limits=None).simulate(u, x0=50.0)
    std = HeStandardStiction([5.0], [2.0]).simulate(u, x0=50.0, ur0=4.0)
    assert np.abs(he - std).max() > 1.0


@pytest.mark.parametrize("M", [1.0, 1.5, 1.99])
def test_healthy_valve_is_identity(rng, M):
    u = random_walk(rng, 1000, 2, start=50.0)
    chi = HeStiction([0.0, 0.0], [0.0, 0.0], M=M, limits=None).simulate(u, x0=[3.0, 90.0])
    np.testing.assert_array_equal(chi, u)


def test_semiphysical_fd0_M1_equals_stenman(rng):
    u = random_walk(rng, 2000, 2)
    he = HeStiction([4.0, 1.0], [0.0, 0.0], M=1.0, limits=None).simulate(u, 50.0)
    st = StenmanStiction([4.0, 1.0]).simulate(u, 50.0)
    np.testing.assert_array_equal(he, st)


def test_semiphysical_law_by_hand():
    v = HeStiction(5.0, 2.0, M=1.99)
    # e = 6 > fS: slip to 0 + 1.99 (6 - 2); then e = -1.96 within the band: stick
    np.testing.assert_allclose(v.simulate([6.0, 6.0, 0.0], x0=0.0), [7.96, 7.96, 0.0])
    # e = -7.96 < -fS: slip to 7.96 + 1.99 (-7.96 + 2) = -3.9004 -> travel limit 0
    assert v.mode(7.96, 0.0) == SLIP_DOWN and v.mode(0.0, 6.0) == SLIP_UP
    assert v.mode(0.0, 5.0) == STICK          # |e| = fS sticks: the inequality is strict


def test_scalar_fast_path_matches_vectorized(rng):
    v = HeStiction([6.0, 0.0, 2.0], [2.0, 0.0, 1.0])
    for _ in range(200):
        x, u = rng.uniform(-10, 110, 3), rng.uniform(-10, 110, 3)
        np.testing.assert_array_equal(v.step(x, u), v._clip(v._unclipped(x, u)))


def test_travel_limits_after_law():
    v = HeStiction(6.0, 2.0, M=1.99, limits=(0.0, 100.0))
    assert v.step(90.0, 99.0) == 100.0        # 90 + 1.99 * 7 = 103.93, clipped
    np.testing.assert_array_equal(v.partials(90.0, 99.0), (0.0, 0.0))
    np.testing.assert_allclose(v.partials(50.0, 57.0), (1 - 1.99, 1.99))
    np.testing.assert_allclose(v.partials(50.0, 52.0), (1.0, 0.0))


def kano_describing_function(a, S, J):
    """Choudhury, Thornhill and Shah (2005), written out in docs/facts.md."""
    phi = np.arcsin((a - S) / a)
    A = (a / 2) * np.sin(2 * phi) - 2 * a * np.cos(phi) - a * (np.pi / 2 + phi) \
        + 2 * (S - J) * np.cos(phi)
    B = -3 * a / 2 + (a / 2) * np.cos(2 * phi) + 2 * a * np.sin(phi) \
        - 2 * (S - J) * np.sin(phi)
    return -(A - 1j * B) / (np.pi * a)


def test_kano_describing_function():
    triples = np.array([(10.0, 5.0, 1.0), (8.0, 3.0, 2.0), (20.0, 6.0, 6.0),
                        (5.0, 4.0, 0.5)])
    a, S, J = triples.T
    assert kano_describing_function(10, 5, 1) == pytest.approx(0.8596 - 0.2069j, abs=1e-4)
    n = 20000                                    # samples per period
    theta = 2 * np.pi * np.arange(2 * n) / n
    y = KanoStiction(S, J).simulate(a * np.sin(theta)[:, None], x0=0.0)[-n:]
    th = theta[-n:, None]
    b1 = 2 / n * np.sum(y * np.sin(th), axis=0)
    a1 = 2 / n * np.sum(y * np.cos(th), axis=0)
    N = (b1 + 1j * a1) / a
    np.testing.assert_allclose(N.real, kano_describing_function(a, S, J).real, atol=5e-4)
    np.testing.assert_allclose(N.imag, kano_describing_function(a, S, J).imag, atol=5e-4)


def test_kano_equals_he_only_when_fs_equals_fd(rng):
    u = random_walk(rng, 2000, 1)[:, 0]
    fs = fd = 3.0
    he = HeStiction(fs, fd, M=1.0, limits=None).simulate(u, 50.0)
    kano = KanoStiction(fs + fd, fs - fd).simulate(u, 50.0)
    # Kano starts at rest with no lag, He's law with lag 0 < fD: equal once both moved
    first = np.argmax((np.abs(np.diff(he)) > 0) & (np.abs(np.diff(kano)) > 0)) + 1
    np.testing.assert_allclose(he[first:], kano[first:], atol=1e-9)
    he2 = HeStiction(5.0, 1.0, M=1.0, limits=None).simulate(u, 50.0)
    kano2 = KanoStiction(6.0, 4.0).simulate(u, 50.0)
    assert np.abs(he2 - kano2).max() > 1.0


def figure9_signal(fs=3.0, fd=1.5, M=1.99, T=3000):
    """Steps larger than M (fS - fD), every 100 s, until 1500 s, then a sine (Figure 9):
    the first part lies in the domain (7) of the exact inverse, the sine does not."""
    t = np.arange(T)
    w = M * (fs - fd)
    signs = np.array([1, 1, -1, 1, -1, -1, 1, 1])
    jumps = 1.5 * w * signs[(t // 100) % len(signs)] * (t % 100 == 0) * (t > 0)
    steps = 50.0 + np.cumsum(jumps)
    return np.where(t < 1500, steps, steps[1499] + 5.0 * np.sin(2 * np.pi * (t - 1500) / 300))


@pytest.mark.parametrize("method", ["exact", "linear", "sigmoid"])
def test_inverse_inside_domain_is_exact(method):
    v = HeStiction(3.0, 1.5, M=1.99)
    ut = figure9_signal()[:1500]
    assert v.in_domain(ut[1:], ut[:-1]).all()
    chi, x = np.empty_like(ut), ut[0]
    for k in range(len(ut)):
        u = v.inverse(ut[k], ut[k - 1] if k else ut[0], method=method)
        x = chi[k] = v.step(x, u)
    np.testing.assert_allclose(chi, ut, atol=1e-12)


def test_inverse_mismatch_outside_domain():
    v = HeStiction(3.0, 1.5, M=1.99)
    ut = figure9_signal()
    dom = v.in_domain(ut[1:], ut[:-1])
    assert dom[:1499].all() and not dom[1499:].all()
    chi, x = np.empty_like(ut), ut[0]
    for k in range(len(ut)):
        x = chi[k] = v.step(x, v.inverse(ut[k], ut[k - 1] if k else ut[0]))
    assert np.abs(chi[1500:] - ut[1500:]).max() > 1.0
    assert np.isnan(v.inverse(ut[1600], ut[1599], method="exact"))


def test_approximate_inverse_is_continuous_and_special_case():
    v = HeStiction(3.0, 1.5, M=1.99)
    w = 1.99 * 1.5
    for edge in (w, -w):
        inner = v.inverse(50.0 + edge * (1 - 1e-12), 50.0)
        outer = v.inverse(50.0 + edge * (1 + 1e-12), 50.0)
        assert inner == pytest.approx(outer, abs=1e-9)
    dz = HeStiction(2.0, 2.0, M=1.99)                # fS = fD: pure deadband
    assert dz.inverse(50.0, 50.0) == pytest.approx(50.0)   # U~ = u~ when u~ = u~_prev


@pytest.mark.parametrize("kwargs, word", [
    (dict(fs=1.0, fd=2.0), "fd"),
    (dict(fs=-1.0, fd=0.0), "fs"),
    (dict(fs=np.nan, fd=0.0), "fs"),
    (dict(fs=1.0, fd=0.5, M=2.0), "M"),
    (dict(fs=1.0, fd=0.5, M=0.0), "M"),
    (dict(fs=[1.0, 2.0], fd=[0.5, 0.5, 0.5]), "fs"),
    (dict(fs=1.0, fd=0.5, limits=(10.0, 0.0)), "limits"),
])
def test_bad_parameters(kwargs, word):
    with pytest.raises(ValueError, match=word):
        HeStiction(**kwargs)


def test_bad_signal_shapes():
    v = HeStiction([1.0, 2.0], [0.5, 0.5])
    with pytest.raises(ValueError, match="u"):
        v.simulate(np.zeros((10, 3)), x0=0.0)
    with pytest.raises(ValueError, match="x0"):
        v.simulate(np.zeros((10, 2)), x0=[0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="NaN"):
        v.simulate(np.full((3, 2), np.nan), x0=0.0)
    with pytest.raises(ValueError, match="method"):
        v.inverse([1.0, 1.0], [0.0, 0.0], method="bogus")
