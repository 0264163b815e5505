"""Small helpers for building the DPP problems: weight factors and bounds."""
import numpy as np

from .._checks import as_matrix


def factor(name, W, n):
    """L with L'L = W for a PSD weight W (n x n): sum_squares(L @ e) = e' W e.

    sum_squares(L @ (x - p)) keeps cvxpy on the DPP fast path, where
    quad_form(x - p, W) with a Parameter inside falls off it (docs/facts.md).
    """
    W = as_matrix(name, W, (n, n))
    if not np.allclose(W, W.T):
        raise ValueError(f"{name} must be symmetric")
    w, V = np.linalg.eigh(W)
    if w.min() < -1e-12 * max(1.0, w.max()):
        raise ValueError(f"{name} must be positive semidefinite")
    keep = w > 1e-14 * max(1.0, w.max())
    return (np.sqrt(w[keep])[:, None] * V[:, keep].T)


def bounds(name, lo, hi, n):
    """(lo, hi) as arrays of length n with +-inf for None; lo <= hi is checked."""
    lo = np.full(n, -np.inf) if lo is None else np.broadcast_to(np.asarray(lo, float), (n,))
    hi = np.full(n, np.inf) if hi is None else np.broadcast_to(np.asarray(hi, float), (n,))
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
        raise ValueError(f"{name} bounds contain NaN")
    if np.any(lo > hi):
        raise ValueError(f"{name}_min must be <= {name}_max")
    return np.array(lo, float), np.array(hi, float)


def box(expr, lo, hi):
    """Constraints lo <= expr <= hi for the finite entries only."""
    pick = (lambda i: expr[i]) if expr.ndim == 1 else (lambda i: expr[:, i])
    i, j = np.flatnonzero(np.isfinite(lo)), np.flatnonzero(np.isfinite(hi))
    return ([pick(i) >= lo[i]] if len(i) else []) + ([pick(j) <= hi[j]] if len(j) else [])


def assign(param, value):
    """Set a Parameter's value without cvxpy's attribute check, for the Parameters set
    each sample (the per-step model, 150 for the tank at N = 50; the set point; the
    target's linearization), whose values come from our own code and whose Parameters
    have no sign or structure attribute: cvxpy's check costs ~50 us a value."""
    v = np.asarray(value, float)
    if v.size != param.size:
        raise ValueError(f"{param.name()} needs {param.size} values of shape {param.shape} "
                         f"(got shape {v.shape})")
    param.save_value(v.reshape(param.shape))
