"""The simulator: a plain loop over plant (3) that evaluates each block once per sample.

python-control's ``input_output_response`` re-evaluates every output function about
ten times a step to resolve the interconnection; this loop gives the same numbers
(to 1e-12) on a Hammerstein plant, many times faster (``benchmarks/open_loop.py``).
"""
from dataclasses import dataclass

import numpy as np

from ._checks import as_finite

__all__ = ["OpenLoopResult", "simulate_open_loop"]


@dataclass
class OpenLoopResult:
    """Signals of an open-loop run, sample k in row k.

    ``t`` (T,), ``u`` (T, m) valve inputs, ``chi`` (T, m) valve positions chi_k,
    ``xi`` (T, n) process states xi_k, ``y`` (T, p) outputs y_k = h(xi_k).
    """

    t: np.ndarray
    u: np.ndarray
    chi: np.ndarray
    xi: np.ndarray
    y: np.ndarray


def _plant(plant):
    hp = getattr(plant, "hammerstein", plant)
    if not hasattr(hp, "valve_step"):
        raise ValueError("plant must come from stictiontools.blocks.hammerstein() "
                         "or be a HammersteinPlant")
    return hp


def simulate_open_loop(plant, u, z0):
    """Run plant (3) on a valve-input sequence.

    Parameters
    ----------
    plant : control.InterconnectedSystem from :func:`~stictiontools.blocks.hammerstein`,
        or a :class:`~stictiontools.blocks.HammersteinPlant`.
    u : array_like, shape (T, m)
        Valve inputs u_k.
    z0 : array_like, shape (m + n,)
        Initial state [chi_{-1}, xi_0].

    Returns
    -------
    OpenLoopResult

    Examples
    --------
    >>> from stictiontools.blocks import valve, hammerstein
    >>> from stictiontools.processes import third_order_plant
    >>> plant = hammerstein(valve(5.0, 2.0, dt=1.0, name="V"), third_order_plant())
    >>> res = simulate_open_loop(plant, np.full((30, 1), 60.0), np.r_[50.0, 0, 0, 0])
    >>> res.chi[:3, 0].round(4).tolist()   # M = 1.99: overshoot, then slip back
    [65.92, 58.1192, 58.1192]
    """
    hp = _plant(plant)
    u = as_finite("u", u)
    if u.ndim == 1 and hp.m == 1:
        u = u[:, None]
    if u.ndim != 2 or u.shape[1] != hp.m:
        raise ValueError(f"u must have shape (T, {hp.m}) (got {u.shape})")
    z0 = as_finite("z0", z0, shape=(hp.nz,))
    proc = hp.process
    T = u.shape[0]
    chi, xi = [], []
    c, x = z0[:hp.m].tolist(), z0[hp.m:].tolist()
    # lists of floats: one block call per sample, no array round trips
    for uk in u.tolist():
        c = hp.valve_step_list(c, uk)
        chi.append(c)
        xi.append(x)
        x = proc.f_list(x, c)
    chi, xi = np.array(chi), np.array(xi)
    y = xi @ proc.C.T          # y_k = C xi_k, all samples at once
    return OpenLoopResult(np.arange(T) * proc.dt, u, chi, xi, y)
