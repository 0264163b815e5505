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


def as_signal(name, value, n, *, finite=True):
    """A sample of a signal as a float vector of length n.

    A string, a mapping or anything not made of real numbers is a ``TypeError``; a
    wrong length is a ``ValueError`` (never broadcast: a y of length 1 for two
    outputs is refused). With ``finite=False`` NaN and inf are kept (a failed
    transmitter), for the caller to handle.
    """
    if isinstance(value, (str, bytes, dict)):
        raise TypeError(f"{name} must be a sequence of {n} numbers "
                        f"(got {type(value).__name__})")
    try:
        arr = np.asarray(value)
        if arr.dtype.kind not in "biuf":
            raise TypeError
        arr = arr.astype(float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a sequence of {n} real numbers "
                        f"(got {value!r})") from None
    if arr.ndim == 0 and n == 1:
        arr = arr.reshape(1)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (got shape {arr.shape})")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (got {arr.tolist()})")
    return arr
