"""Process models behind the valves: the quadruple tank (26)/(27) and the SISO plant of 3.3.

A process is a discrete map xi_{k+1} = f(xi_k, chi_k), y_k = C xi_k with its exact
Jacobians (the RK4 sensitivities for the tank), which the EKF (13), the target (14)-(16)
and the real-time-iteration MPC all use.
"""
from dataclasses import dataclass, field, replace
from math import ceil, isfinite, sqrt

import control
import numpy as np

from ._checks import as_finite, as_int

__all__ = ["QuadrupleTankParams", "QuadrupleTank", "DiscreteProcess", "RK4Process",
           "LinearProcess", "IOSystemProcess", "as_process", "third_order_plant", "PRESETS"]

#: most RK4 steps one sample may take (a sample time beyond it is refused)
MAX_SUBSTEPS = 10_000

_G = 981.0
_XI_MAX = 20.0


def _pump_gain(area):
    """Table 1's K = q_max/100 for an outlet area (q_max = area·sqrt(2 g xi_max))."""
    return area * np.sqrt(2 * _G * _XI_MAX) / 100.0


@dataclass(frozen=True)
class QuadrupleTankParams:
    """Every quantity of Table 1 (units: cm, s, %): areas, split factors, valve gains.

    The inlet flow of valve i is K_i chi_i (cm^3/s) with chi_i in % of travel (or in
    volts for Johansson's pump voltages).
    """

    A: tuple = (28.0, 32.0, 28.0, 32.0)        #: tank cross-sections A_i [cm^2]
    a: tuple = (0.071, 0.057, 0.071, 0.057)    #: outlet holes a_i [cm^2]
    gamma: tuple = (0.7, 0.6)                  #: flow splitting factors in (0, 1)
    K: tuple = (_pump_gain(0.071 + 0.057),) * 2   #: valve gains K_i [cm^3/(s %)] (paper preset)
    g: float = _G                              #: gravity [cm/s^2]
    xi_max: tuple = (_XI_MAX, _XI_MAX)         #: maximum levels of tanks 1, 2 [cm]

    def __post_init__(self):
        for name, n in (("A", 4), ("a", 4), ("gamma", 2), ("K", 2), ("xi_max", 2)):
            value = as_finite(name, getattr(self, name), shape=(n,), positive=True)
            object.__setattr__(self, name, tuple(value.tolist()))
        if not all(0 < gm < 1 for gm in self.gamma):
            raise ValueError(f"gamma must lie in (0, 1) (got {self.gamma})")
        as_finite("g", self.g, positive=True)


#: Named parameter sets. ``paper`` reproduces the operating point and matrix (28):
#: Table 1's formula for K with the mean outlet area (a1 + a2)/2 (docs/facts.md);
#: ``table1`` is Table 1's literal K_i = 2 a_i sqrt(2 g 20)/100, which does not;
#: ``johansson`` is Johansson's (2000) lab process at P-, inputs in volts.
PRESETS = {
    "paper": QuadrupleTankParams(),
    "table1": QuadrupleTankParams(K=(_pump_gain(2 * 0.071), _pump_gain(2 * 0.057))),
    "johansson": QuadrupleTankParams(K=(3.33, 3.35)),
}


class DiscreteProcess:
    """A discrete-time process xi+ = f(xi, chi), y = C xi, with exact Jacobians.

    Subclasses set ``n, m, p, dt, C`` and the signal names and implement
    :meth:`f` and :meth:`jacobians`.
    """

    linear = False

    def _names(self, states, inputs, outputs):
        self.state_labels = list(states or [f"xi[{i}]" for i in range(self.n)])
        self.input_labels = list(inputs or [f"chi[{i}]" for i in range(self.m)])
        self.output_labels = list(outputs or [f"y[{i}]" for i in range(self.p)])

    def h(self, xi):
        """Measured output y = C xi."""
        return self.C @ xi

    def f(self, xi, chi):
        raise NotImplementedError

    def f_list(self, xi, chi):
        """:meth:`f` on lists of floats, returning a list (the simulator's fast path)."""
        return self.f(np.array(xi), np.array(chi)).tolist()

    def jacobians(self, xi, chi):
        """(df/dxi, df/dchi) at (xi, chi)."""
        raise NotImplementedError

    def jacobians_batch(self, XI, CHI):
        """:meth:`jacobians` at K points: XI (K, n), CHI (K, m) -> A (K, n, n),
        B (K, n, m), point by point (a subclass may vectorize it, with equal results)."""
        A, B = zip(*(self.jacobians(x, c) for x, c in
                     zip(np.asarray(XI, float), np.asarray(CHI, float))))
        return np.array(A), np.array(B)

    def to_iosys(self, name="process"):
        """This process as a discrete python-control system with named signals."""
        return control.nlsys(
            lambda t, x, u, params: self.f(x, u),
            lambda t, x, u, params: self.h(x),
            states=self.state_labels, inputs=self.input_labels,
            outputs=self.output_labels, dt=self.dt, name=name)


class RK4Process(DiscreteProcess):
    """Fixed-step RK4 discretization (27) of dxi/dt = F(xi, chi), chi held over a sample.

    :meth:`jacobians` differentiates the RK4 recursion itself (chain rule through the
    four stages), so the EKF and the MPC see the derivative of the map they predict
    with, not a finite-difference approximation.

    Parameters
    ----------
    rhs : callable ``rhs(xi, chi) -> dxi/dt``
    rhs_jac : callable ``rhs_jac(xi, chi) -> (dF/dxi, dF/dchi)``
    n, m : int
        State and input dimensions.
    C : array_like, shape (p, n)
    dt : float
        Sample time Ts.
    nsub : int, default 1
        RK4 steps per sample (at most MAX_SUBSTEPS).
    lower : float or None
        States are clipped from below after each sample (tank levels at 0).
    """

    def __init__(self, rhs, rhs_jac, n, m, C, dt, nsub=1, lower=None,
                 states=None, inputs=None, outputs=None, fast_f=None, fast_jac=None,
                 batch_jac=None):
        self.rhs, self.rhs_jac = rhs, rhs_jac
        self._fast_f, self._fast_jac, self._batch_jac = fast_f, fast_jac, batch_jac
        self.n, self.m = n, m
        self.C = as_finite("C", C)
        self.p = self.C.shape[0]
        self.dt = float(as_finite("dt", dt, positive=True))
        self.nsub = as_int("nsub", nsub, 1)
        if self.nsub > MAX_SUBSTEPS:
            raise ValueError(f"nsub must be <= {MAX_SUBSTEPS} (got {nsub}): a sample "
                             "time that long is not a sampled-data controller")
        self.lower = lower
        self._names(states, inputs, outputs)

    def f(self, xi, chi):
        if self._fast_f is not None:
            return np.array(self.f_list(np.asarray(xi, float).tolist(),
                                        np.asarray(chi, float).tolist()))
        return self.f_generic(xi, chi)

    def f_list(self, xi, chi):
        if self._fast_f is not None:
            if not all(isfinite(c) for c in chi):
                raise ValueError(f"chi must be finite (got {list(chi)})")
            return self._fast_f(xi, chi, self.dt / self.nsub, self.nsub)
        return self.f_generic(np.array(xi), np.array(chi)).tolist()

    def f_generic(self, xi, chi):
        """The RK4 map evaluated with :attr:`rhs` (reference for any fast path)."""
        if not np.all(np.isfinite(chi)):
            raise ValueError(f"chi must be finite (got {np.asarray(chi).tolist()})")
        h = self.dt / self.nsub
        x = np.asarray(xi, dtype=float)
        for _ in range(self.nsub):
            k1 = self.rhs(x, chi)
            k2 = self.rhs(x + 0.5 * h * k1, chi)
            k3 = self.rhs(x + 0.5 * h * k2, chi)
            k4 = self.rhs(x + h * k3, chi)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x if self.lower is None else np.maximum(x, self.lower)

    def jacobians(self, xi, chi):
        if self._fast_jac is not None:
            x, A, B = self._fast_jac(np.asarray(xi, float).tolist(),
                                     np.asarray(chi, float).tolist(), self.dt / self.nsub,
                                     self.nsub)
            A, B = np.array(A), np.array(B)
            if self.lower is not None:
                held = np.array(x) <= self.lower
                A[held], B[held] = 0.0, 0.0
            return A, B
        return self.jacobians_generic(xi, chi)

    def jacobians_batch(self, XI, CHI):
        """:meth:`jacobians` at K points at once, vectorized when the process has a
        batched sensitivity (the same arithmetic, element by element, as the
        one-point call, not reordered: the results are equal)."""
        if self._batch_jac is None:
            return super().jacobians_batch(XI, CHI)
        XI, CHI = np.asarray(XI, float), np.asarray(CHI, float)
        x, A, B = self._batch_jac(XI, CHI, self.dt / self.nsub, self.nsub)
        if self.lower is not None:
            held = x <= self.lower
            A[held], B[held] = 0.0, 0.0
        return A, B

    def jacobians_generic(self, xi, chi):
        """The RK4 sensitivities computed with :attr:`rhs_jac` (reference for any
        fast path)."""
        h = self.dt / self.nsub
        x = np.asarray(xi, dtype=float)
        I = np.eye(self.n)
        Ax, Bx = I, np.zeros((self.n, self.m))
        for _ in range(self.nsub):
            stages, dX, dU = [], [], []
            xs, dxs, dus = x, I, np.zeros((self.n, self.m))
            for c in (0.5, 0.5, 1.0, None):
                Fx, Fu = self.rhs_jac(xs, chi)
                k = self.rhs(xs, chi)
                dk_x, dk_u = Fx @ dxs, Fx @ dus + Fu
                stages.append(k), dX.append(dk_x), dU.append(dk_u)
                if c is not None:
                    xs, dxs, dus = x + c * h * k, I + c * h * dk_x, c * h * dk_u
            w = (1.0, 2.0, 2.0, 1.0)
            x = x + h / 6.0 * sum(wi * k for wi, k in zip(w, stages))
            Sx = I + h / 6.0 * sum(wi * d for wi, d in zip(w, dX))
            Su = h / 6.0 * sum(wi * d for wi, d in zip(w, dU))
            Ax, Bx = Sx @ Ax, Sx @ Bx + Su
        if self.lower is not None:
            held = x <= self.lower
            Ax, Bx = Ax.copy(), Bx.copy()
            Ax[held], Bx[held] = 0.0, 0.0
        return Ax, Bx


class LinearProcess(DiscreteProcess):
    """A linear discrete process xi+ = A xi + B chi, y = C xi (e.g. matrix (28)).

    Parameters
    ----------
    sys : control.StateSpace
        Discrete system with ``dt`` set and D = 0.
    """

    linear = True

    def __init__(self, sys):
        if not isinstance(sys, control.StateSpace) or not sys.isdtime(strict=True):
            raise ValueError("sys must be a discrete-time control.StateSpace with dt > 0")
        if np.any(sys.D != 0):
            raise ValueError("sys must have D = 0 (the valve position acts through the state)")
        if sys.dt is True:
            raise ValueError("sys must have a numeric sample time dt")
        self.sys = sys
        self.A, self.B, self.C = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C))
        self.n, self.m, self.p = sys.nstates, sys.ninputs, sys.noutputs
        self.dt = float(sys.dt)
        self._names(sys.state_labels, sys.input_labels, sys.output_labels)

    def f(self, xi, chi):
        if not np.all(np.isfinite(chi)):
            raise ValueError(f"chi must be finite (got {np.asarray(chi).tolist()})")
        return self.A @ xi + self.B @ chi

    def jacobians(self, xi, chi):
        return self.A, self.B

    def to_iosys(self, name="process"):
        return control.ss(self.A, self.B, self.C, 0, dt=self.dt, name=name,
                          states=self.state_labels, inputs=self.input_labels,
                          outputs=self.output_labels)


class IOSystemProcess(DiscreteProcess):
    """A discrete python-control ``NonlinearIOSystem`` (or interconnection) as a process.

    The update function is the map f; the output must be linear in the state with no
    feedthrough, y = C xi (C is read off the system and checked at random points).
    Jacobians are central differences of the update function, which is smooth for a
    process (never use this for a valve: its law jumps).

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        Discrete (dt > 0, numeric).
    """

    def __init__(self, sys, seed=0):
        if not isinstance(sys, control.NonlinearIOSystem) or not sys.isdtime(strict=True) \
                or sys.dt is True:
            raise ValueError("sys must be a discrete python-control system with a "
                             "numeric dt > 0")
        self.sys = sys
        self.n, self.m, self.p = sys.nstates, sys.ninputs, sys.noutputs
        self.dt = float(sys.dt)
        rng = np.random.default_rng(seed)
        out = lambda x, u: np.asarray(sys._out(0.0, x, u), float).reshape(-1)
        self.C = np.column_stack([out(e, np.zeros(self.m)) for e in np.eye(self.n)]) \
            if self.n else np.zeros((self.p, 0))
        for _ in range(3):
            x, u = rng.normal(0, 10, self.n), rng.normal(0, 10, self.m)
            if not np.allclose(out(x, u), self.C @ x, rtol=1e-9, atol=1e-9):
                raise ValueError("the process output must be y = C x, linear in the state "
                                 "and without feedthrough from the input")
        self._names(sys.state_labels, sys.input_labels, sys.output_labels)

    def f(self, xi, chi):
        if not np.all(np.isfinite(chi)):
            raise ValueError(f"chi must be finite (got {np.asarray(chi).tolist()})")
        return np.asarray(self.sys._rhs(0.0, np.asarray(xi, float),
                                        np.asarray(chi, float)), float).reshape(-1)

    def jacobians(self, xi, chi):
        xi, chi = np.asarray(xi, float), np.asarray(chi, float)

        def fd(fun, z):
            cols = []
            for e in np.eye(len(z)):
                h = 1e-6 * (1.0 + np.abs(z @ e))
                cols.append((fun(z + h * e) - fun(z - h * e)) / (2 * h))
            return np.column_stack(cols) if cols else np.zeros((self.n, 0))
        return fd(lambda x: self.f(x, chi), xi), fd(lambda c: self.f(xi, c), chi)

    def to_iosys(self, name=None):
        return self.sys


def as_process(process):
    """A process for the MPCs and simulators from what a user has.

    Parameters
    ----------
    process : DiscreteProcess, control.StateSpace or control.NonlinearIOSystem
        A ``StateSpace`` needs dt > 0 and D = 0 (:class:`LinearProcess`); a nonlinear
        or interconnected discrete system becomes an :class:`IOSystemProcess`.

    Returns
    -------
    DiscreteProcess

    Examples
    --------
    >>> import control
    >>> sys = control.ss([[0.9]], [[0.1]], [[1.0]], 0, dt=1.0)
    >>> proc = as_process(sys)
    >>> type(proc).__name__, proc.n, proc.m, proc.p
    ('LinearProcess', 1, 1, 1)
    """
    if isinstance(process, DiscreteProcess):
        return process
    if isinstance(process, control.StateSpace):
        return LinearProcess(process)
    if isinstance(process, control.NonlinearIOSystem):
        return IOSystemProcess(process)
    raise TypeError("process must be a DiscreteProcess, a discrete control.StateSpace or "
                    f"a discrete control.NonlinearIOSystem (got {type(process).__name__})")


@dataclass(frozen=True)
class QuadrupleTank:
    """Johansson's quadruple tank (26) as adapted in Section 4.1.

    Levels cannot go negative: each outflow is a_i sqrt(2 g max(xi_i, 0)), so an empty
    tank has no outflow and the square root is always defined, and the sampled levels
    are clipped at 0 (only a negative inflow, which an unlimited valve could ask for,
    would otherwise push them below). The Jacobian of a tank at level <= 0 has no
    outflow term; near 0 the level is floored at 1e-9 cm inside the derivative.

    Parameters
    ----------
    preset : {"paper", "table1", "johansson"}, default "paper"
        Named parameter set, see :data:`PRESETS`.
    params : QuadrupleTankParams, optional
        Explicit parameters (overrides `preset`).

    Examples
    --------
    >>> tank = QuadrupleTank()
    >>> xi = tank.steady_state([39.58, 38.15])
    >>> np.round(xi, 2).tolist()
    [12.0, 12.19, 1.51, 1.42]
    """

    preset: str = "paper"
    params: QuadrupleTankParams = field(default=None)

    def __post_init__(self):
        if self.params is None:
            if self.preset not in PRESETS:
                raise ValueError(f"preset must be one of {sorted(PRESETS)} (got {self.preset!r})")
            object.__setattr__(self, "params", PRESETS[self.preset])
        P = self.params
        A, a = np.array(P.A), np.array(P.a)
        g1, g2 = P.gamma
        K1, K2 = P.K
        object.__setattr__(self, "_out", a / A)
        object.__setattr__(self, "_in", np.array([
            [g1 * K1 / A[0], 0.0],
            [0.0, g2 * K2 / A[1]],
            [0.0, (1 - g2) * K2 / A[2]],
            [(1 - g1) * K1 / A[3], 0.0]]))
        object.__setattr__(self, "_in_gains", (self._in[0, 0], self._in[1, 1],
                                               self._in[2, 1], self._in[3, 0]))
        # tanks 3 and 4 drain into tanks 1 and 2
        object.__setattr__(self, "_cross", np.array([
            [0, 0, a[2] / A[0], 0], [0, 0, 0, a[3] / A[1]], [0] * 4, [0] * 4], float))

    def with_params(self, **changes):
        """A copy with some parameters changed, e.g. ``tank.with_params(gamma=(0.6, 0.7))``."""
        return QuadrupleTank(params=replace(self.params, **changes))

    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])

    def rhs(self, xi, chi):
        """dxi/dt of (26)."""
        q = np.sqrt(2 * self.params.g * np.maximum(xi, 0.0))
        return -self._out * q + self._cross @ q + self._in @ np.asarray(chi, float)

    def rhs_jacobians(self, xi, chi):
        """(dF/dxi, dF/dchi) of (26)."""
        g = self.params.g
        xi = np.asarray(xi, float)
        dq = np.where(xi > 0, g / np.sqrt(2 * g * np.maximum(xi, 1e-9)), 0.0)
        return (-np.diag(self._out) + self._cross) * dq, self._in

    def steady_state(self, chi):
        """Levels at equilibrium for constant valve positions chi (closed form)."""
        chi = as_finite("chi", chi, shape=(2,))
        g = self.params.g
        infl = self._in @ chi
        q = np.zeros(4)
        q[2:] = infl[2:] / self._out[2:]
        q[:2] = (infl[:2] + self._cross[:2, 2:] @ q[2:]) / self._out[:2]
        return np.maximum(q, 0.0) ** 2 / (2 * g)

    def _rk4_floats(self, xi, chi, h, nsub):
        """RK4 of (26) in plain floats: the same arithmetic as :meth:`rhs`, without
        numpy's per-call cost on 4-vectors (tested equal to RK4Process.f_generic)."""
        c = 2 * self.params.g
        o1, o2, o3, o4 = self._out.tolist()
        x13, x24 = self._cross[0, 2], self._cross[1, 3]
        u1, u2 = chi
        i1, i2, i3, i4 = self._in_gains
        b1, b2, b3, b4 = i1 * u1, i2 * u2, i3 * u2, i4 * u1
        h2, h6 = 0.5 * h, h / 6.0

        def F(x1, x2, x3, x4):
            q1 = sqrt(c * x1) if x1 > 0 else 0.0
            q2 = sqrt(c * x2) if x2 > 0 else 0.0
            q3 = sqrt(c * x3) if x3 > 0 else 0.0
            q4 = sqrt(c * x4) if x4 > 0 else 0.0
            return (-o1 * q1 + x13 * q3 + b1, -o2 * q2 + x24 * q4 + b2,
                    -o3 * q3 + b3, -o4 * q4 + b4)

        x1, x2, x3, x4 = xi
        for _ in range(nsub):
            a1, a2, a3, a4 = F(x1, x2, x3, x4)
            b1_, b2_, b3_, b4_ = F(x1 + h2 * a1, x2 + h2 * a2, x3 + h2 * a3, x4 + h2 * a4)
            c1, c2, c3, c4 = F(x1 + h2 * b1_, x2 + h2 * b2_, x3 + h2 * b3_, x4 + h2 * b4_)
            d1, d2, d3, d4 = F(x1 + h * c1, x2 + h * c2, x3 + h * c3, x4 + h * c4)
            x1 = x1 + h6 * (a1 + 2 * b1_ + 2 * c1 + d1)
            x2 = x2 + h6 * (a2 + 2 * b2_ + 2 * c2 + d2)
            x3 = x3 + h6 * (a3 + 2 * b3_ + 2 * c3 + d3)
            x4 = x4 + h6 * (a4 + 2 * b4_ + 2 * c4 + d4)
        return [v if v > 0.0 else 0.0 for v in (x1, x2, x3, x4)]

    def time_constants(self, level=1.0):
        """Linearized time constants T_i = (A_i/a_i) sqrt(2 h/g) of the tanks at `level`
        cm (they shrink with the level: 1 cm is the reference of :meth:`discretize`)."""
        P = self.params
        return np.array(P.A) / np.array(P.a) * np.sqrt(2 * level / P.g)

    def _rk4_jac_floats(self, xi, chi, h, nsub):
        """The RK4 map of (26) and its sensitivities (dx/dx0, dx/dchi) in plain floats,
        with the sparsity of dF/dxi written out (tested equal to the numpy version)."""
        g = self.params.g
        g2 = 2 * g
        o1, o2, o3, o4 = self._out.tolist()
        x13, x24 = self._cross[0, 2], self._cross[1, 3]
        i1, i2, i3, i4 = self._in_gains
        u1, u2 = chi
        b1, b2, b3, b4 = i1 * u1, i2 * u2, i3 * u2, i4 * u1

        def qd(v):
            return (sqrt(g2 * v), g / sqrt(g2 * max(v, 1e-9))) if v > 0 else (0.0, 0.0)

        x = list(xi)
        S = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]
        W = [[0.0, 0.0] for _ in range(4)]
        h6 = h / 6.0
        for _ in range(nsub):
            stages, xs, dS, dW = [], x, S, W
            for c in (0.5, 0.5, 1.0, None):
                (q1, d1), (q2, d2), (q3, d3), (q4, d4) = (qd(v) for v in xs)
                k = (-o1 * q1 + x13 * q3 + b1, -o2 * q2 + x24 * q4 + b2,
                     -o3 * q3 + b3, -o4 * q4 + b4)
                a00, a02, a11, a13 = -o1 * d1, x13 * d3, -o2 * d2, x24 * d4
                a22, a33 = -o3 * d3, -o4 * d4
                kS = [[a00 * dS[0][j] + a02 * dS[2][j] for j in range(4)],
                      [a11 * dS[1][j] + a13 * dS[3][j] for j in range(4)],
                      [a22 * dS[2][j] for j in range(4)],
                      [a33 * dS[3][j] for j in range(4)]]
                kW = [[a00 * dW[0][0] + a02 * dW[2][0] + i1, a00 * dW[0][1] + a02 * dW[2][1]],
                      [a11 * dW[1][0] + a13 * dW[3][0], a11 * dW[1][1] + a13 * dW[3][1] + i2],
                      [a22 * dW[2][0], a22 * dW[2][1] + i3],
                      [a33 * dW[3][0] + i4, a33 * dW[3][1]]]
                stages.append((k, kS, kW))
                if c is not None:
                    ch = c * h
                    xs = [x[i] + ch * k[i] for i in range(4)]
                    dS = [[S[i][j] + ch * kS[i][j] for j in range(4)] for i in range(4)]
                    dW = [[W[i][j] + ch * kW[i][j] for j in range(2)] for i in range(4)]
            (k1, S1, W1), (k2, S2, W2), (k3, S3, W3), (k4, S4, W4) = stages
            x = [x[i] + h6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(4)]
            S = [[S[i][j] + h6 * (S1[i][j] + 2 * S2[i][j] + 2 * S3[i][j] + S4[i][j])
                  for j in range(4)] for i in range(4)]
            W = [[W[i][j] + h6 * (W1[i][j] + 2 * W2[i][j] + 2 * W3[i][j] + W4[i][j])
                  for j in range(2)] for i in range(4)]
        return [v if v > 0.0 else 0.0 for v in x], S, W

    def _rk4_jac_batch(self, XI, CHI, h, nsub):
        """:meth:`_rk4_jac_floats` vectorized over K points (XI (K, 4), CHI (K, 2)):
        every element sees the same operations in the same order (tested equal)."""
        g = self.params.g
        g2 = 2 * g
        o1, o2, o3, o4 = self._out.tolist()
        x13, x24 = self._cross[0, 2], self._cross[1, 3]
        i1, i2, i3, i4 = self._in_gains
        u1, u2 = CHI[:, 0], CHI[:, 1]
        b = (i1 * u1, i2 * u2, i3 * u2, i4 * u1)
        K = len(XI)

        def qd(v):
            pos = v > 0
            q = np.where(pos, np.sqrt(g2 * np.where(pos, v, 1.0)), 0.0)
            d = np.where(pos, g / np.sqrt(g2 * np.maximum(v, 1e-9)), 0.0)
            return q, d

        x = XI.T.copy()                                  # (4, K)
        S = np.broadcast_to(np.eye(4)[:, :, None], (4, 4, K)).copy()
        W = np.zeros((4, 2, K))
        h6 = h / 6.0
        for _ in range(nsub):
            stages, xs, dS, dW = [], x, S, W
            for c in (0.5, 0.5, 1.0, None):
                (q1, d1), (q2, d2), (q3, d3), (q4, d4) = (qd(v) for v in xs)
                k = np.array([-o1 * q1 + x13 * q3 + b[0], -o2 * q2 + x24 * q4 + b[1],
                              -o3 * q3 + b[2], -o4 * q4 + b[3]])
                a00, a02, a11, a13 = -o1 * d1, x13 * d3, -o2 * d2, x24 * d4
                a22, a33 = -o3 * d3, -o4 * d4
                kS = np.array([a00 * dS[0] + a02 * dS[2], a11 * dS[1] + a13 * dS[3],
                               a22 * dS[2], a33 * dS[3]])
                kW = np.array([[a00 * dW[0, 0] + a02 * dW[2, 0] + i1,
                                a00 * dW[0, 1] + a02 * dW[2, 1]],
                               [a11 * dW[1, 0] + a13 * dW[3, 0],
                                a11 * dW[1, 1] + a13 * dW[3, 1] + i2],
                               [a22 * dW[2, 0], a22 * dW[2, 1] + i3],
                               [a33 * dW[3, 0] + i4, a33 * dW[3, 1]]])
                stages.append((k, kS, kW))
                if c is not None:
                    ch = c * h
                    xs, dS, dW = x + ch * k, S + ch * kS, W + ch * kW
            (k1, S1, W1), (k2, S2, W2), (k3, S3, W3), (k4, S4, W4) = stages
            x = x + h6 * (k1 + 2 * k2 + 2 * k3 + k4)
            S = S + h6 * (S1 + 2 * S2 + 2 * S3 + S4)
            W = W + h6 * (W1 + 2 * W2 + 2 * W3 + W4)
        x = np.where(x > 0.0, x, 0.0)
        return x.T, np.moveaxis(S, 2, 0).copy(), np.moveaxis(W, 2, 0).copy()

    def discretize(self, dt=5.0, nsub=None):
        """The RK4 map (27) at sample time `dt`.

        Parameters
        ----------
        dt : float, default 5.0
            Sample time Ts [s].
        nsub : int, optional
            RK4 steps per sample. Default: enough for a step of at most half the
            smallest time constant at a 1 cm level (:meth:`time_constants`; RK4 is
            then accurate to 5e-4 per step), which is one step at Ts = 5 s, as the
            paper integrates (27).
        """
        dt = float(as_finite("dt", dt, positive=True))
        if nsub is None:
            need = dt / (0.5 * self.time_constants().min())
            if need > MAX_SUBSTEPS:
                raise ValueError(f"dt = {dt:g} s needs {need:.3g} RK4 steps per sample "
                                 f"(more than {MAX_SUBSTEPS}): the tank's time constants "
                                 f"are {self.time_constants(12.0).round(1).tolist()} s "
                                 "at 12 cm; choose a sample time below about "
                                 f"{MAX_SUBSTEPS * 0.5 * self.time_constants().min():.0f} s")
            nsub = max(1, ceil(need - 1e-12))
        return RK4Process(self.rhs, self.rhs_jacobians, 4, 2, self.C, dt, nsub,
                          lower=0.0, states=[f"xi[{i}]" for i in range(4)],
                          inputs=["chi[0]", "chi[1]"], outputs=["y[0]", "y[1]"],
                          fast_f=self._rk4_floats, fast_jac=self._rk4_jac_floats,
                          batch_jac=self._rk4_jac_batch)


def third_order_plant(dt=1.0):
    """The SISO process of Section 3.3, P(s) = 1/((10s+1)(5s+1)(s+1)), ZOH at `dt`.

    Parameters
    ----------
    dt : float, default 1.0
        Sample time [s].

    Returns
    -------
    LinearProcess
        Wrapping the discrete ``control.StateSpace`` (attribute ``sys``).
    """
    s = control.tf("s")
    P = 1 / ((10 * s + 1) * (5 * s + 1) * (s + 1))
    sysd = control.c2d(control.tf2ss(P), float(as_finite("dt", dt, positive=True)), "zoh")
    sysd = control.ss(sysd.A, sysd.B, sysd.C, 0, dt=sysd.dt, inputs=["chi[0]"],
                      outputs=["y[0]"], states=[f"xi[{i}]" for i in range(3)],
                      name="P")
    return LinearProcess(sysd)
