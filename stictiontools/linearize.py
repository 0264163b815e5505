"""Operating points and discrete Jacobians of the process and of plant (3): matrix (28).

:func:`operating_point` solves f(xi, chi) = xi for given valve positions (or for given
output targets), :func:`linearize` returns the Jacobians there as a discrete
``control.StateSpace``, :func:`plant_jacobians` those of the whole plant z = [chi_{k-1}, xi]
in the active valve modes (what the EKF (13) of the stiction-embedding MPC needs).
"""
from dataclasses import dataclass

import control
import numpy as np

from ._checks import as_finite

__all__ = ["OperatingPoint", "operating_point", "linearize", "linearize_plant",
           "plant_jacobians", "stack_jacobians"]


@dataclass(frozen=True)
class OperatingPoint:
    """An equilibrium xi = f(xi, chi) with its output y = C xi.

    Attributes
    ----------
    xi : ndarray, shape (n,)
        Process state at equilibrium.
    chi : ndarray, shape (m,)
        Valve positions that hold it.
    y : ndarray, shape (p,)
        Output C xi.
    residual : float
        |f(xi, chi) - xi|, how exactly the equilibrium holds.
    """

    xi: np.ndarray
    chi: np.ndarray
    y: np.ndarray
    residual: float


def _newton(residual, jacobian, w0, tol, maxiter):
    """Damped Newton on residual(w) = 0 (halving the step until |r| decreases)."""
    w = np.array(w0, dtype=float)
    r = residual(w)
    for _ in range(maxiter):
        if np.linalg.norm(r, np.inf) < tol:
            break
        step = np.linalg.lstsq(jacobian(w), -r, rcond=None)[0]
        t = 1.0
        while t > 1e-8:
            w_new = w + t * step
            r_new = residual(w_new)
            if np.linalg.norm(r_new) < np.linalg.norm(r):
                break
            t *= 0.5
        w, r = w_new, r_new
    return w, float(np.linalg.norm(r, np.inf))


def operating_point(process, chi=None, y=None, xi0=None, chi0=None, tol=1e-12,
                    maxiter=100, limits=(0.0, 100.0)):
    """Equilibrium of a discrete process for valve positions `chi` or outputs `y`.

    Parameters
    ----------
    process : DiscreteProcess
    chi : array_like, shape (m,), optional
        Valve positions; the levels follow.
    y : array_like, shape (p,), optional
        Output targets (p = m); valve positions and levels follow.
    xi0, chi0 : array_like, optional
        Starting guesses for Newton's method (default: 10 and 50 everywhere).
    tol : float
        Tolerance on the equilibrium residual (inf-norm).
    limits : (float, float) or None, default (0, 100)
        Valve travel: valve positions outside it are refused (given or found).

    Returns
    -------
    OperatingPoint

    Raises
    ------
    ValueError
        Valve positions outside the travel, or an equilibrium on the process's lower
        bound (an empty tank), where the linearization is degenerate.
    RuntimeError
        Newton's method found no equilibrium.

    Examples
    --------
    >>> from stictiontools.processes import QuadrupleTank
    >>> op = operating_point(QuadrupleTank().discretize(5.0), chi=[39.58, 38.15])
    >>> np.round(op.xi, 2).tolist()
    [12.0, 12.19, 1.51, 1.42]
    """
    n, m = process.n, process.m
    xi0 = np.full(n, 10.0) if xi0 is None else as_finite("xi0", xi0, shape=(n,))
    if (chi is None) == (y is None):
        raise ValueError("give exactly one of chi (valve positions) or y (outputs)")
    if chi is not None:
        chi = as_finite("chi", chi, shape=(m,))
        _in_travel("chi", chi, limits)
        xi, res = _newton(lambda x: process.f(x, chi) - x,
                          lambda x: process.jacobians(x, chi)[0] - np.eye(n),
                          xi0, tol, maxiter)
    else:
        y = as_finite("y", y, shape=(process.p,))
        chi0 = np.full(m, 50.0) if chi0 is None else as_finite("chi0", chi0, shape=(m,))

        def residual(w):
            x, c = w[:n], w[n:]
            return np.concatenate([process.f(x, c) - x, process.h(x) - y])

        def jac(w):
            A, B = process.jacobians(w[:n], w[n:])
            return np.block([[A - np.eye(n), B], [process.C, np.zeros((process.p, m))]])

        w, res = _newton(residual, jac, np.concatenate([xi0, chi0]), tol, maxiter)
        xi, chi = w[:n], w[n:]
    if not res < max(tol, 1e-8):
        raise RuntimeError(f"no equilibrium found: residual {res:.3g} after {maxiter} "
                           "Newton steps (is the target reachable?)")
    if y is not None:
        _in_travel("the valve positions for y", chi, limits)
    lower = getattr(process, "lower", None)
    if lower is not None and np.any(xi <= lower + 1e-12):
        raise ValueError(f"the equilibrium xi = {np.round(xi, 6).tolist()} has states at "
                         f"their lower bound {lower} (an empty tank): no linearization "
                         "there; choose other valve positions")
    return OperatingPoint(xi, chi, process.h(xi), res)


def _in_travel(name, chi, limits):
    if limits is not None and (np.any(chi < limits[0]) or np.any(chi > limits[1])):
        raise ValueError(f"{name} = {np.round(chi, 4).tolist()} lies outside the valve "
                         f"travel [{limits[0]:g}, {limits[1]:g}]")


def linearize(process, xi, chi, name=None):
    """Jacobians of a process, or of plant (3), as a discrete ``control.StateSpace``.

    For the quadruple tank at the operating point of Section 4.2 this is matrix (28).

    Parameters
    ----------
    process : DiscreteProcess, or a plant from :func:`~stictiontools.blocks.hammerstein`
        For a plant, `xi` is its state z = [chi_{k-1}, xi_k] and `chi` its input u:
        see :func:`linearize_plant`.
    xi, chi : array_like
        The point: process state and valve positions.

    Returns
    -------
    control.StateSpace
        A = df/dxi, B = df/dchi, C, D = 0, with ``dt`` and the process's signal names.

    Examples
    --------
    >>> from stictiontools.processes import QuadrupleTank
    >>> proc = QuadrupleTank().discretize(5.0)
    >>> op = operating_point(proc, chi=[39.58, 38.15])
    >>> np.round(linearize(proc, op.xi, op.chi).A[0], 4).tolist()   # row 1 of (28)
    [0.9221, 0.0, 0.1957, 0.0]
    """
    if hasattr(process, "hammerstein") or hasattr(process, "valve_step"):
        return linearize_plant(process, xi, chi, name=name)
    xi = as_finite("xi", xi, shape=(process.n,))
    chi = as_finite("chi", chi, shape=(process.m,))
    A, B = process.jacobians(xi, chi)
    return control.ss(A, B, process.C, 0, dt=process.dt, name=name,
                      states=process.state_labels, inputs=process.input_labels,
                      outputs=process.output_labels)


def stack_jacobians(dx, du, A, B):
    """Jacobians of z+ = [chi; f(xi, chi)], chi = phi(chi_prev, u), from the valve
    partials (diagonals dx = dchi/dchi_prev, du = dchi/du) and the process's (A, B).

    Parameters
    ----------
    dx, du : array_like, shape (m,)
        Valve partials of the active mode (:meth:`HeStiction.partials`).
    A, B : ndarray, shapes (n, n), (n, m)
        Process Jacobians at (xi, chi).

    Returns
    -------
    Az, Bz : ndarray, shapes (m + n, m + n), (m + n, m)
    """
    m, n = len(dx), A.shape[0]
    Az = np.block([[np.diag(dx), np.zeros((m, n))], [B * dx, A]])
    Bz = np.vstack([np.diag(du), B * du])
    return Az, Bz


def plant_jacobians(plant, z, u):
    """Jacobians of plant (3), z+ = [phi(chi_prev, u); f(xi, phi(chi_prev, u))].

    Parameters
    ----------
    plant : HammersteinPlant
    z : array_like, shape (m + n,)
        [chi_{k-1}, xi_k].
    u : array_like, shape (m,)

    Returns
    -------
    Az, Bz : ndarray
        dz+/dz and dz+/du in the valve modes active at (z, u).
    """
    m = plant.m
    z = np.asarray(z, float)
    u = np.asarray(u, float)
    chi = plant.valve_step(z[:m], u)
    dx, du = plant.valve_partials(z[:m], u)
    return stack_jacobians(dx, du, *plant.process.jacobians(z[m:], chi))


def linearize_plant(plant, z, u, name=None):
    """Plant (3) as a ``control.StateSpace`` in the valve modes active at (z, u).

    The valves' Jacobians are those of their active branch of (5): stuck
    (dchi/dchi_prev = 1, dchi/du = 0), slipping (1 - M, M), healthy (0, 1), at a travel
    limit (0, 0); a finite difference across the stick-band edge would give 1e6.
    Outputs are the plant's [y; chi]: chi_k = phi(chi_{k-1}, u_k) feeds u through.

    Parameters
    ----------
    plant : hammerstein() system or HammersteinPlant
    z : array_like, shape (m + n,)
        [chi_{k-1}, xi_k].
    u : array_like, shape (m,)

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> from stictiontools.blocks import hammerstein, valve
    >>> from stictiontools.processes import third_order_plant
    >>> plant = hammerstein(valve(5.0, 2.0, dt=1.0, name="V"), third_order_plant())
    >>> linearize_plant(plant, [50.0, 0, 0, 0], [53.0]).D.ravel().tolist()   # stuck
    [0.0, 0.0]
    >>> linearize_plant(plant, [50.0, 0, 0, 0], [56.0]).D.ravel().tolist()   # slipping
    [0.0, 1.99]
    """
    hp = getattr(plant, "hammerstein", plant)
    m, proc = hp.m, hp.process
    z = as_finite("z", z, shape=(hp.nz,))
    u = as_finite("u", np.broadcast_to(np.asarray(u, float), (m,)), shape=(m,))
    Az, Bz = plant_jacobians(hp, z, u)
    dx, du = hp.valve_partials(z[:m], u)
    C = np.block([[np.zeros((proc.p, m)), proc.C],
                  [np.diag(dx), np.zeros((m, proc.n))]])
    D = np.vstack([np.zeros((proc.p, m)), np.diag(du)])
    iosys = getattr(hp, "iosys", None)
    names = {} if iosys is None else dict(states=iosys.state_labels,
                                          inputs=iosys.input_labels,
                                          outputs=iosys.output_labels)
    return control.ss(Az, Bz, C, D, dt=proc.dt, name=name, **names)
