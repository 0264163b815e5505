"""The simulator: a plain loop over plant (3) that evaluates each block once per sample.

python-control's ``input_output_response`` re-evaluates every output function about
ten times a step to resolve the interconnection; this loop gives the same numbers
(to 1e-12) on a Hammerstein plant, many times faster (``benchmarks/open_loop.py``).
"""
from dataclasses import dataclass

import numpy as np

from ._checks import as_finite

__all__ = ["OpenLoopResult", "simulate_open_loop", "ClosedLoopResult", "closed_loop"]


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


@dataclass
class ClosedLoopResult:
    """Signals of a closed-loop run, sample k in row k.

    ``y`` measured outputs, ``y_sp`` set points, ``u`` controller outputs, ``chi``
    valve positions, ``xi`` process states, ``x_hat``/``d_hat`` estimates,
    ``x_ss``/``u_ss`` targets, ``solve_time`` [s] and ``status`` per sample.
    """

    t: np.ndarray
    y: np.ndarray
    y_sp: np.ndarray
    u: np.ndarray
    chi: np.ndarray
    xi: np.ndarray
    x_hat: np.ndarray
    d_hat: np.ndarray
    x_ss: np.ndarray
    u_ss: np.ndarray
    solve_time: np.ndarray
    status: list


def _noise(name, cov, size, T, rng):
    if cov is None:
        return np.zeros((T, size))
    cov = np.atleast_1d(np.asarray(cov, float))
    if np.any(~np.isfinite(cov)) or np.any(cov < 0):
        raise ValueError(f"{name} must be a finite covariance >= 0 (got {cov!r})")
    cov = np.diag(np.broadcast_to(cov, (size,))) if cov.ndim == 1 else cov
    if cov.shape != (size, size):
        raise ValueError(f"{name} must be a scalar, a vector of {size} or a "
                         f"{size}x{size} matrix")
    return rng.multivariate_normal(np.zeros(size), cov, T)


def closed_loop(plant, controller, setpoints, z0, T=None, *, w_cov=None, v_cov=None,
                input_disturbance=None, seed=None, progress=False):
    """Run plant (3) under a controller with ``step(y, y_sp) -> u``.

    One sample k: y_k = C xi_k + v_k -> u_k = controller.step(y_k, y_sp_k) ->
    chi_k = phi(chi_{k-1}, u_k) -> xi_{k+1} = f(xi_k, chi_k + d_k) + w_k.

    Parameters
    ----------
    plant : hammerstein() system or HammersteinPlant
    controller : object with ``step(y, y_sp)`` and ``last`` (a StepInfo)
    setpoints : array_like, shape (T, p) or (p,)
        Set point per sample (a constant if one row).
    z0 : array_like, shape (m + n,)
        Initial [chi_{-1}, xi_0].
    w_cov, v_cov : float, vector or matrix, optional
        Covariances of the process noise w (on xi) and output noise v.
    input_disturbance : array_like, shape (m,) or (T, m), optional
        Unmeasured disturbance added to the process input (after the valves).
    seed : int, optional
        Seed of the noise draws.
    progress : bool
        Show a tqdm progress bar.
    """
    hp = _plant(plant)
    proc = hp.process
    sp = as_finite("setpoints", setpoints)
    if sp.ndim == 1:
        if T is None:
            raise ValueError("T is needed with a constant set point")
        sp = np.tile(sp, (T, 1))
    T = sp.shape[0] if T is None else T
    if sp.shape != (T, proc.p):
        raise ValueError(f"setpoints must have shape (T, {proc.p}) (got {sp.shape})")
    z0 = as_finite("z0", z0, shape=(hp.nz,))
    rng = np.random.default_rng(seed)
    W = _noise("w_cov", w_cov, proc.n, T, rng)
    V = _noise("v_cov", v_cov, proc.p, T, rng)
    D = np.zeros((T, hp.m)) if input_disturbance is None else np.broadcast_to(
        as_finite("input_disturbance", input_disturbance), (T, hp.m))
    rec = {k: [] for k in ("y", "u", "chi", "xi", "x_hat", "d_hat", "x_ss", "u_ss",
                           "solve_time", "status")}
    c, x = z0[:hp.m], z0[hp.m:]
    steps = range(T)
    if progress:
        from tqdm.auto import tqdm
        steps = tqdm(steps, desc="closed loop")
    for k in steps:
        y = proc.h(x) + V[k]
        u = controller.step(y, sp[k])
        c = hp.valve_step(c, u)
        info = controller.last
        for key, val in (("y", y), ("u", u), ("chi", c), ("xi", x), ("x_hat", info.x_hat),
                         ("d_hat", info.d_hat), ("x_ss", info.x_ss), ("u_ss", info.u_ss),
                         ("solve_time", info.solve_time), ("status", info.status)):
            rec[key].append(val)
        x = proc.f(x, c + D[k]) + W[k]
        if getattr(proc, "lower", None) is not None:
            x = np.maximum(x, proc.lower)
    arrays = {k: np.array(v) for k, v in rec.items() if k != "status"}
    return ClosedLoopResult(t=np.arange(T) * proc.dt, y_sp=sp, status=rec["status"],
                            **arrays)
