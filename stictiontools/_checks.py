"""Argument checking shared by every layer: one place that names the bad parameter.

No paper equations here; these helpers turn bad input into a ``ValueError`` that
says which parameter is wrong and what range is allowed.
"""
import numpy as np

__all__ = []


def as_finite(name, value, *, shape=None, nonneg=False, positive=False):
    """Return `value` as a float array, refusing NaN/inf, a sign or a shape."""
    arr = np.array(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (got {value!r})")
    if nonneg and np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0 (got {value!r})")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 (got {value!r})")
    if shape is not None and arr.shape != tuple(shape):
        raise ValueError(
            f"{name} must have shape {tuple(shape)} (got {arr.shape})")
    return arr


def as_matrix(name, value, shape):
    """A finite 2-D array of the given shape (a scalar is read as s*I)."""
    arr = np.array(value, dtype=float)
    if arr.ndim == 0:
        if shape[0] != shape[1]:
            raise ValueError(f"{name} must have shape {shape}")
        arr = arr * np.eye(shape[0])
    elif arr.ndim == 1 and shape[0] == shape[1] and arr.shape[0] == shape[0]:
        arr = np.diag(arr)
    return as_finite(name, arr, shape=shape)


def as_int(name, value, minimum):
    """An integer >= `minimum`."""
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum} (got {value!r})")
    return int(value)
