"""Warm starts of Section 3.3: the four-move sequence (23)/(24) and the small problem (20)-(21).

Both compute, per sticky valve, an input sequence that unsticks the valve and parks it
at its target chi_ss; the controller uses it as the first incumbent of the mixed-integer
search, or alone as the "pure warm start" controller of Figure 12.
"""
import itertools

import numpy as np

__all__ = ["four_move_sequence", "optimal_four_moves", "plan_modes"]


def four_move_sequence(u_prev, chi_prev, chi_ss, fs, fd, M, a=2.5, N=4):
    """The four-move sequence (23) for one valve, held constant after the fourth move.

    Parameters
    ----------
    u_prev : float
        Last input u_{k-1}.
    chi_prev : float
        (Estimated) valve position chi_{k-1}.
    chi_ss : float
        Target valve position from (22).
    fs, fd, M : float
        The valve's stiction parameters.
    a : float
        First-move amplitude factor, a > 2.
    N : int
        Length of the returned sequence (>= 4).

    Returns
    -------
    u : ndarray (N,)
    """
    from ..valves import HeStiction

    law = HeStiction(fs, fd, M, limits=None)
    u0 = u_prev + a * fs if u_prev >= chi_ss else u_prev - a * fs
    c0 = float(law.step(chi_prev, u0))
    u1 = c0 + fd if u0 >= c0 else c0 - fd
    c1 = float(law.step(c0, u1))
    X2 = (chi_ss - c1 * (1 - M)) / M
    u2 = X2 - fd if u1 >= chi_ss else X2 + fd
    c2 = float(law.step(c1, u2))
    u3 = c2 + fd if u2 >= c2 else c2 - fd
    return np.r_[u0, u1, u2, np.full(max(N, 4) - 3, u3)][:max(N, 4)]


def _least_steps(delta, signs, w):
    """min sum s_i^2 s.t. sum s_i = delta, sign_i s_i >= w (KKT by enumeration)."""
    n = len(signs)
    best = None
    for active in itertools.product((False, True), repeat=n):
        fixed = sum(sg * w for sg, act in zip(signs, active) if act)
        free = [i for i in range(n) if not active[i]]
        if not free:
            if abs(fixed - delta) > 1e-12:
                continue
            steps = [sg * w for sg in signs]
        else:
            v = (delta - fixed) / len(free)
            steps = [sg * w if active[i] else v for i, sg in enumerate(signs)]
        if all(sg * st >= w - 1e-12 for sg, st in zip(signs, steps)):
            cost = sum(st * st for st in steps)
            if best is None or cost < best[0]:
                best = (cost, steps)
    return best


def optimal_four_moves(chi_prev, chi_ss, fs, fd, M, eps=1e-3):
    """Warm start (20)-(21): the valve path chi_{k-1} -> chi_k -> chi_{k+1} -> chi_ss with
    the least sum of squared steps, each step a slip or a rest, then held at chi_ss.

    A slip moves the stem by more than w = M (fS - fD) (plus a margin for the strict
    inequality of (5)), so small corrections need an overshoot and a move back. The
    optimum is found by enumerating which of the three moves slip and in which
    direction: each case is a least-squares problem with bounds, solved exactly.

    Parameters
    ----------
    chi_prev, chi_ss : float
        Valve position now and at the target.
    fs, fd, M : float
        The valve's law (5).
    eps : float, default 1e-3
        Margin added to the slip band.

    Returns
    -------
    u : ndarray (4,)
        Inputs u_k .. u_{k+3}; u_{k+3} keeps the valve at chi_ss.
    """
    delta = chi_ss - chi_prev
    if delta == 0:
        return np.full(4, float(chi_prev))
    w = M * (fs - fd + eps)
    best = None
    for pattern in itertools.product((-1, 0, 1), repeat=3):
        signs = [p for p in pattern if p]
        if not signs:
            continue
        sol = _least_steps(delta, signs, w)
        if sol is not None and (best is None or sol[0] < best[0]):
            best = (sol[0], pattern, sol[1])
    _, pattern, steps = best
    path, it = [float(chi_prev)], iter(steps)
    for p in pattern:
        path.append(path[-1] + (next(it) if p else 0.0))
    u = []
    for c, c_next in zip(path[:-1], path[1:]):
        if c_next == c:
            u.append(c)                                         # e = 0: rest
        else:                                                   # slip landing on c_next
            u.append((c_next - c * (1 - M)) / M + np.sign(c_next - c) * fd)
    u.append(float(chi_ss))                                     # e = 0: stays
    return np.array(u)


def plan_modes(law, chi_prev, U):
    """Modes of (5) that the valve law takes on the input plan U (T, m) from chi_prev.

    Parameters
    ----------
    law : HeStiction
    chi_prev : array_like, shape (m,)
    U : ndarray, shape (T, m)

    Returns
    -------
    ndarray of int, shape (T, m)
        SLIP_UP (+1), SLIP_DOWN (-1) or STICK (0) per step and valve.
    """
    U = np.asarray(U, float)
    chi = law.simulate(U, chi_prev)
    before = np.vstack([np.asarray(chi_prev, float).reshape(1, -1), chi[:-1]])
    return law.mode(before, U)


class WarmStart:
    """The warm start of the stiction-embedding MPC: when to make one, and the plan.

    A warm start is made when the target of a sticky valve moved by more than `tol`
    since the last one (a new set point, Section 3.3); the caller keeps that target in
    its state (:meth:`is_new` takes and returns it).

    Parameters
    ----------
    kind : {"four_move", "optimization"}
        The sequence (23)/(24), or the solution of (20)-(21).
    valves : ValveParams
        The controller's valve model.
    a : float
        First-move amplitude factor of (23), a > 2.
    N : int
        Length of the plans.
    tol : float, default 0.05
        Target change (% of travel) that counts as new.
    """

    def __init__(self, kind, valves, a, N, tol=0.05):
        if kind not in ("four_move", "optimization"):
            raise ValueError(f"warm_start must be None, 'four_move' or 'optimization' "
                             f"(got {kind!r})")
        self.kind, self.valves, self.a, self.N, self.tol = kind, valves, a, N, tol

    def is_new(self, last_target, x_ss):
        """(new?, the target to remember) for the valve targets in `x_ss`."""
        S = self.valves.sticky
        now = np.asarray(x_ss, float)[S]
        if last_target is None or np.abs(last_target - now).max() > self.tol:
            return True, now.copy()
        return False, last_target

    def sequence(self, u_prev, chi_prev, x_ss, u_ss):
        """Warm-start plan (N, m): the moves on the sticky valves, u_ss elsewhere."""
        v = self.valves
        U = np.tile(np.asarray(u_ss, float), (self.N, 1))
        for j in v.sticky:
            fs, fd, M = v.fs[j], v.fd[j], v.M[j]
            if self.kind == "optimization":
                seq = optimal_four_moves(chi_prev[j], x_ss[j], fs, fd, M)
            else:
                seq = four_move_sequence(u_prev[j], chi_prev[j], x_ss[j], fs, fd, M,
                                         self.a, 4)
            k = min(4, self.N)
            U[:k, j], U[k:, j] = seq[:k], seq[-1]
        return np.clip(U, *v.limits)
