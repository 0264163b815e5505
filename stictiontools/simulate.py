"""The simulators: plant (3) in open loop and under a controller, each block once a sample.

python-control's ``input_output_response`` re-evaluates every output function about
ten times a step to resolve the interconnection; the plain loop here gives the same
numbers (to 1e-12) on a Hammerstein plant, many times faster, and returns
``control.TimeResponseData`` with signals in rows (signal, time), as python-control.
"""
import numpy as np

import control

from ._checks import as_finite
from .mpc.status import Status

__all__ = ["OpenLoopResponse", "ClosedLoopResponse", "simulate_open_loop", "closed_loop"]


def _plant(plant):
    """(HammersteinPlant or None, the python-control system) of a plant."""
    hp = getattr(plant, "hammerstein", None)
    if hp is None and hasattr(plant, "valve_step"):
        return plant, plant.iosys
    if hp is None and not isinstance(plant, control.NonlinearIOSystem):
        raise TypeError("plant must come from stictiontools.blocks.hammerstein(), be a "
                        "HammersteinPlant or a discrete python-control system "
                        f"(got {type(plant).__name__})")
    sys = plant if isinstance(plant, control.InputOutputSystem) else None
    if sys is not None and (not sys.isdtime(strict=True) or sys.dt is True):
        raise ValueError("plant must be a discrete-time system with a numeric dt")
    return hp, sys


def _signal_rows(labels, prefix):
    return [i for i, s in enumerate(labels) if s.startswith(prefix + "[")]


class OpenLoopResponse(control.TimeResponseData):
    """Open-loop response of plant (3) (a ``control.TimeResponseData``).

    ``outputs`` are the measured y (p, T), ``inputs`` the valve inputs u (m, T),
    ``states`` the plant states z = [chi_{k-1}, xi_k] (m + n, T); ``chi`` (m, T) are
    the valve positions chi_k and ``xi`` (n, T) the process states.

    Parameters
    ----------
    t : ndarray, shape (T,)
    y, u, z, chi : ndarray
        Signals in rows (T, .), stored transposed.
    m : int
        Number of valves.
    labels : dict
        Signal names (``outputs``, ``inputs``, ``states``).
    sysname : str, optional
    """

    def __init__(self, t, y, u, z, chi, m, labels, sysname=None):
        super().__init__(t, y, z, u, output_labels=labels[0], input_labels=labels[1],
                         state_labels=labels[2], sysname=sysname, issiso=False)
        self.chi, self.xi = chi, z[m:]


class ClosedLoopResponse(control.TimeResponseData):
    """Closed-loop response of plant (3) under a controller (``TimeResponseData``).

    ``outputs`` y (p, T) are the measurements the controller saw, ``inputs`` u (m, T)
    its outputs, ``states`` z (m + n, T) the plant's. Besides: ``y_sp`` (p, T),
    ``chi`` (m, T) valve positions, ``xi`` (n, T) process states, and every field of
    the controller's StepInfo per sample: ``x_hat``, ``d_hat``, ``x_ss``, ``u_ss``,
    ``v`` (rows), ``solve_time``, ``target_residual``, ``valve_mismatch``, ``nis``,
    ``nodes``, ``fallbacks``, ``rejected``, ``status_code`` (T,), ``plan`` (T, N, m)
    and ``status`` (the StepStatus objects, a list).

    Parameters
    ----------
    t : ndarray, shape (T,)
    y, u, z : ndarray
        Signals in rows (T, .), stored transposed.
    m : int
        Number of valves.
    labels : dict
        Signal names.
    signals : dict
        The per-sample StepInfo fields.
    sysname : str, optional
    """

    def __init__(self, t, y, u, z, m, labels, signals, sysname=None):
        super().__init__(t, y, z, u, output_labels=labels[0], input_labels=labels[1],
                         state_labels=labels[2], sysname=sysname, issiso=False)
        for k, v in signals.items():
            setattr(self, k, v)
        self.xi = z[m:]

    @property
    def ok(self):
        """True when no sample failed (OK or FALLBACK everywhere)."""
        return bool(np.all(self.status_code <= Status.FALLBACK))


def _inputs(name, value, m, T=None):
    """A signal as (m, T) from (m, T), (T,) when m == 1, or (m,) held for T samples."""
    arr = as_finite(name, value)
    if arr.ndim == 1 and T is not None and arr.shape == (m,):
        arr = np.tile(arr[:, None], (1, T))
    elif arr.ndim == 1 and m == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[0] != m:
        hint = " (signals are rows: transpose it)" if arr.ndim == 2 and \
            arr.shape[1] == m else ""
        raise ValueError(f"{name} must have shape ({m}, T) (got {arr.shape}){hint}")
    return arr


def simulate_open_loop(plant, U, X0):
    """Run plant (3) on a valve-input sequence.

    Parameters
    ----------
    plant : hammerstein() system, HammersteinPlant or a discrete python-control system
        A Hammerstein plant runs on its fast path; any other discrete system is
        stepped through its own update and output functions.
    U : array_like, shape (m, T)
        Valve inputs u_k (signals in rows, as python-control; (T,) for one input).
    X0 : array_like
        Initial state ([chi_{-1}, xi_0] for a Hammerstein plant).

    Returns
    -------
    OpenLoopResponse

    Examples
    --------
    >>> from stictiontools.blocks import valve, hammerstein
    >>> from stictiontools.processes import third_order_plant
    >>> plant = hammerstein(valve(5.0, 2.0, dt=1.0, name="V"), third_order_plant())
    >>> res = simulate_open_loop(plant, np.full(30, 60.0), np.r_[50.0, 0, 0, 0])
    >>> res.chi[0, :3].round(4).tolist()   # M = 1.99: overshoot, then slip back
    [65.92, 58.1192, 58.1192]
    """
    hp, sys = _plant(plant)
    m = hp.m if hp is not None else sys.ninputs
    U = _inputs("U", U, m)
    T = U.shape[1]
    if hp is None:
        X0 = as_finite("X0", X0, shape=(sys.nstates,))
        z, y = np.empty((sys.nstates, T)), np.empty((sys.noutputs, T))
        x = X0
        for k in range(T):
            z[:, k] = x
            y[:, k] = sys._out(k * sys.dt, x, U[:, k])
            x = sys._rhs(k * sys.dt, x, U[:, k])
        rows = _signal_rows(sys.output_labels, "chi")
        chi = y[rows] if rows else np.full((m, T), np.nan)
        keep = [i for i in range(sys.noutputs) if i not in rows] or list(range(sys.noutputs))
        labels = ([sys.output_labels[i] for i in keep], sys.input_labels, sys.state_labels)
        return OpenLoopResponse(np.arange(T) * sys.dt, y[keep], U, z, chi, 0, labels,
                                sys.name)
    X0 = as_finite("X0", X0, shape=(hp.nz,))
    proc = hp.process
    chi, xi = [], []
    c, x = X0[:hp.m].tolist(), X0[hp.m:].tolist()
    # lists of floats: one block call per sample, no array round trips
    for uk in U.T.tolist():
        c = hp.valve_step_list(c, uk)
        chi.append(c)
        xi.append(x)
        x = proc.f_list(x, c)
    chi, xi = np.array(chi).T, np.array(xi).T
    y = proc.C @ xi          # y_k = C xi_k, all samples at once
    chi_prev = np.hstack([X0[:hp.m, None], chi[:, :-1]])
    return OpenLoopResponse(np.arange(T) * proc.dt, y, U, np.vstack([chi_prev, xi]), chi,
                            hp.m, _labels(hp), getattr(plant, "name", None))


def _labels(hp):
    proc, m = hp.process, hp.m
    return (list(proc.output_labels), [f"u[{i}]" for i in range(m)],
            [f"chi_prev[{i}]" for i in range(m)] + list(proc.state_labels))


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


#: StepInfo fields recorded per sample, with how to stack them
_ROWS = ("x_hat", "d_hat", "x_ss", "u_ss", "v")
_SCALARS = ("solve_time", "target_residual", "valve_mismatch", "nis")


def closed_loop(plant, controller, setpoints, X0, T=None, *, w_cov=None, v_cov=None,
                input_disturbance=None, faults=None, seed=None, progress=False):
    """Run plant (3) under a controller with ``step(y, y_sp) -> u``.

    One sample k: y_k = C xi_k + v_k -> u_k = controller.step(y_k, y_sp_k) ->
    chi_k = phi(chi_{k-1}, u_k) -> xi_{k+1} = f(xi_k, chi_k + d_k) + w_k.

    Parameters
    ----------
    plant : hammerstein() system, HammersteinPlant or a discrete python-control system
        With its measured outputs first (or labelled ``y[i]``) and, if it has them,
        the valve positions labelled ``chi[i]``.
    controller : object with ``step(y, y_sp)`` and ``last`` (a StepInfo)
        Its sample time (``controller.model.dt``) must be the plant's.
    setpoints : array_like, shape (p, T) or (p,)
        Set point per sample (a constant if one column; then give T).
    X0 : array_like
        Initial plant state ([chi_{-1}, xi_0] for a Hammerstein plant).
    T : int, optional
        Number of samples (default: from `setpoints`).
    w_cov, v_cov : float, vector or matrix, optional
        Covariances of the process noise w (on xi; Hammerstein plants) and of the
        output noise v.
    input_disturbance : array_like, shape (m,) or (m, T), optional
        Unmeasured disturbance added to the process input after the valves
        (Hammerstein plants).
    faults : callable ``(k, y) -> y``, optional
        Changes the measurement the controller sees at sample k (fault injection:
        NaN, spikes); the recorded outputs are what the controller saw.
    seed : int, optional
        Seed of the noise draws.
    progress : bool, default False
        Show a tqdm progress bar.

    Returns
    -------
    ClosedLoopResponse
    """
    hp, sys = _plant(plant)
    dt = hp.process.dt if hp is not None else sys.dt
    cdt = getattr(getattr(controller, "model", None), "dt", dt)
    if not np.isclose(cdt, dt):
        raise ValueError(f"the controller's sample time ({cdt:g} s) differs from the "
                         f"plant's ({dt:g} s)")
    if hp is not None:
        m, p, nz = hp.m, hp.process.p, hp.nz
    else:
        chi_rows = _signal_rows(sys.output_labels, "chi")
        y_rows = _signal_rows(sys.output_labels, "y") or [
            i for i in range(sys.noutputs) if i not in chi_rows]
        m, p, nz = sys.ninputs, len(y_rows), sys.nstates
        if w_cov is not None or input_disturbance is not None:
            raise ValueError("w_cov and input_disturbance need a Hammerstein plant (the "
                             "process state and input are not known in this system)")
    sp = as_finite("setpoints", setpoints)
    if sp.ndim == 1:
        if T is None:
            raise ValueError("T is needed with a constant set point")
        sp = np.tile(sp[:, None], (1, T))
    T = sp.shape[1] if T is None else T
    if sp.shape != (p, T):
        hint = " (signals are rows: transpose it)" if sp.shape == (T, p) else ""
        raise ValueError(f"setpoints must have shape ({p}, T) (got {sp.shape}){hint}")
    X0 = as_finite("X0", X0, shape=(nz,))
    rng = np.random.default_rng(seed)
    W = _noise("w_cov", w_cov, nz - m, T, rng)
    V = _noise("v_cov", v_cov, p, T, rng)
    D = np.zeros((m, T)) if input_disturbance is None else _inputs(
        "input_disturbance", input_disturbance, m, T)
    Y, Uu, Z, C = (np.empty((k, T)) for k in (p, m, nz, m))
    infos = []
    x = X0.copy()
    steps = range(T)
    if progress:
        from tqdm.auto import tqdm
        steps = tqdm(steps, desc="closed loop")
    for k in steps:
        Z[:, k] = x
        if hp is not None:
            y = hp.process.h(x[m:]) + V[k]
        else:
            out = np.asarray(sys._out(k * dt, x, Uu[:, k - 1] if k else np.zeros(m)))
            y = out[y_rows] + V[k]
        if faults is not None:
            y = np.asarray(faults(k, y.copy()), float)
        u = np.asarray(controller.step(y, sp[:, k]), float)
        if u.shape != (m,) or not np.all(np.isfinite(u)):
            raise ValueError(f"the controller returned u = {u.tolist()} at sample {k}: "
                             f"need {m} finite values")
        Y[:, k], Uu[:, k] = y, u
        infos.append(controller.last)
        if hp is not None:
            c = hp.valve_step(x[:m], u)
            xi = hp.process.f(x[m:], c + D[:, k]) + W[k]
            lower = getattr(hp.process, "lower", None)
            x = np.r_[c, xi if lower is None else np.maximum(xi, lower)]
            C[:, k] = c
        else:
            out = np.asarray(sys._out(k * dt, x, u))
            C[:, k] = out[chi_rows] if chi_rows else np.nan
            x = np.asarray(sys._rhs(k * dt, x, u), float)
    signals = dict(y_sp=sp, chi=C, status=[i.status for i in infos],
                   status_code=np.array([int(i.status.code) for i in infos]),
                   nodes=np.array([i.status.nodes for i in infos]),
                   fallbacks=np.array([i.status.fallbacks for i in infos]),
                   rejected=np.array([i.status.rejected for i in infos]),
                   plan=np.array([i.plan for i in infos]))
    for key in _ROWS:
        signals[key] = np.array([getattr(i, key) for i in infos]).T
    for key in _SCALARS:
        signals[key] = np.array([getattr(i, key) for i in infos], float)
    if hp is not None:
        labels = _labels(hp)
    else:
        labels = ([sys.output_labels[i] for i in y_rows], sys.input_labels,
                  sys.state_labels)
    return ClosedLoopResponse(np.arange(T) * dt, Y, Uu, Z, m if hp is not None else 0,
                              labels, signals, getattr(plant, "name", None))
