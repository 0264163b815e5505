"""Disturbance-augmented prediction models (9)-(11) with the input disturbance B_d = B.

Each model maps (x, u, d) -> x+ with exact Jacobians: the unaware model (10) runs the
nonlinear process on u + d, the linear model (11) is (28) around an operating point, and
the embedding model (9) puts the valve law in front of the process (z = [chi_prev, xi]).
"""
import numpy as np

from .._checks import as_finite
from ..linearize import operating_point, stack_jacobians

__all__ = ["UnawareModel", "LinearModel", "EmbeddingModel", "FrictionModel",
           "check_detectability"]


def check_detectability(A, Bd, C):
    """Refuse a disturbance model with rank([A - I, B_d; C, 0]) < n + n_d.

    Without full rank the disturbance cannot be told from the state and offset-free
    tracking is lost (Pannocchia and Rawlings 2003).

    Parameters
    ----------
    A, Bd, C : ndarray
        State matrix, disturbance input matrix and output matrix.

    Raises
    ------
    ValueError
        The rank and what it must be.
    """
    n, nd = Bd.shape
    M = np.block([[A - np.eye(n), Bd], [C, np.zeros((C.shape[0], nd))]])
    rank = np.linalg.matrix_rank(M)
    if rank < n + nd:
        raise ValueError(f"disturbance model not detectable: rank([A - I, Bd; C, 0]) = "
                         f"{rank} < n + nd = {n + nd}")


class _Model:
    """Common parts: sizes, output y = C x, and the detectability check."""

    linear = False

    def output(self, x):
        return self.C @ x

    def check(self, x, u):
        Fx, _, Fd = self.jacobians(x, u, np.zeros(self.nd))
        check_detectability(Fx, Fd, self.C)


class UnawareModel(_Model):
    """Model (10): xi+ = f(xi, u + d), y = h(xi); the valves are ignored (chi = u).

    Parameters
    ----------
    process : DiscreteProcess
    """

    def __init__(self, process):
        self.process = process
        self.n, self.m, self.p, self.nd = process.n, process.m, process.p, process.m
        self.C, self.dt = process.C, process.dt

    def f(self, x, u, d):
        return self.process.f(x, np.asarray(u) + d)

    def jacobians(self, x, u, d):
        A, B = self.process.jacobians(x, np.asarray(u) + d)
        return A, B, B


class LinearModel(_Model):
    """Model (11): xi+ = xi_op + A (xi - xi_op) + B (u + d - chi_op), y = C xi.

    Parameters
    ----------
    process : DiscreteProcess
        Linearized at the equilibrium with valve positions `chi_op`.
    chi_op : array_like, shape (m,)
    """

    linear = True

    def __init__(self, process, chi_op):
        chi_op = as_finite("chi_op", chi_op, shape=(process.m,))
        op = operating_point(process, chi=chi_op)
        self.A, self.B = process.jacobians(op.xi, op.chi)
        self.xi_op, self.chi_op = op.xi, op.chi
        self.n, self.m, self.p, self.nd = process.n, process.m, process.p, process.m
        self.C, self.dt = process.C, process.dt
        self.offset = self.xi_op - self.A @ self.xi_op - self.B @ self.chi_op

    def f(self, x, u, d):
        return self.A @ x + self.B @ (np.asarray(u) + d) + self.offset

    def jacobians(self, x, u, d):
        return self.A, self.B, self.B


class EmbeddingModel(_Model):
    """Model (9): z = [chi_prev, xi], z+ = [phi(chi_prev, u); f(xi, phi(chi_prev, u) + d)].

    Parameters
    ----------
    valve : HeStiction
        The valve law the controller believes in (fS_hat, fD_hat).
    process : DiscreteProcess
    """

    def __init__(self, valve, process):
        if valve.m != process.m and valve.fs.shape != ():
            raise ValueError(f"valve has {valve.m} valves, the process {process.m} inputs")
        self.process = process
        m = process.m
        self.n, self.m, self.p, self.nd = m + process.n, m, process.p, m
        self.C = np.hstack([np.zeros((process.p, m)), process.C])
        self.dt = process.dt
        self.set_valve(valve)

    def set_valve(self, valve):
        """Use another valve law (an adapted fS_hat, fD_hat): :attr:`valves` follows,
        and :attr:`law`, the same law with one entry per valve (for plans (N, m))."""
        from ..valves import HeStiction
        self.valve = valve
        self.valves = v = valve.params(self.m)
        self.law = HeStiction(v.fs, v.fd, v.M, v.limits)

    def check(self, x, u):
        """Detectability of the process part with B_d = B. The valve positions are
        not separately detectable from d while stuck (they enter the process the same
        way); they are estimated through the mode-aware Jacobians of the EKF, as the
        paper does, and are stable (eigenvalue 1 - M) while slipping."""
        A, B = self.process.jacobians(x[self.m:], x[:self.m])
        check_detectability(A, B, self.process.C)

    def f(self, x, u, d):
        m = self.m
        chi = self.valve.step(x[:m], u)
        return np.concatenate([chi, self.process.f(x[m:], chi + d)])

    def jacobians(self, x, u, d):
        m = self.m
        chi = self.valve.step(x[:m], u)
        dx, du = (np.broadcast_to(v, (m,)) for v in self.valve.partials(x[:m], u))
        A, B = self.process.jacobians(x[m:], chi + d)
        Fx, Fu = stack_jacobians(dx, du, A, B)
        return Fx, Fu, np.vstack([np.zeros((m, m)), B])


class FrictionModel(EmbeddingModel):
    """Model (9) whose disturbance vector also carries the sticky valves' fD offsets.

    d = [d_u (m), dfD (m_sticky)]: d_u is the input disturbance of (9), dfD shifts the
    dynamic friction of the valve law (fD + dfD, kept in [0, fS]). A slip lands at
    chi + M (e - sign(e) (fD + dfD)): each landing the measurements see informs dfD,
    the same offset at every slip, while a stuck valve says nothing about it. An EKF
    on this model learns fD as a parameter, and the valve positions stay what the
    valve law makes of the applied inputs.

    Parameters
    ----------
    valve : HeStiction
    process : DiscreteProcess
    """

    def __init__(self, valve, process):
        super().__init__(valve, process)
        self.nd = self.m + len(self.valves.sticky)

    def _dfd(self, d):
        dfd = np.zeros(self.m)
        dfd[self.valves.sticky] = d[self.m:]
        return dfd

    def f(self, x, u, d):
        m = self.m
        chi, _ = self.law.step_with_fd(x[:m], u, self._dfd(d))
        return np.concatenate([chi, self.process.f(x[m:], chi + d[:m])])

    def jacobians(self, x, u, d):
        m = self.m
        chi, g = self.law.step_with_fd(x[:m], u, self._dfd(d))
        dx, du = (np.broadcast_to(v, (m,)) for v in self.law.partials(x[:m], u))
        A, B = self.process.jacobians(x[m:], chi + d[:m])
        Fx, Fu = stack_jacobians(dx, du, A, B)
        Gfd = np.diag(g)[:, self.valves.sticky]             # dchi/d(dfD)
        Fd = np.block([[np.zeros((m, m)), Gfd], [B, B @ Gfd]])
        return Fx, Fu, Fd
