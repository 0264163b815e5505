"""One BLAS thread around a computation, for speed (small products) or for results that
do not depend on the machine (a product's rounding depends on its thread count)."""
import functools

__all__ = ["one_blas_thread"]


@functools.lru_cache(maxsize=None)
def _controller():
    from threadpoolctl import ThreadpoolController
    return ThreadpoolController()


def one_blas_thread():
    """A context manager that runs its body with BLAS limited to one thread.

    Examples
    --------
    >>> import numpy as np
    >>> with one_blas_thread():
    ...     float(np.ones((3, 3)) @ np.ones(3) @ np.ones(3))
    9.0
    """
    return _controller().limit(limits=1, user_api="blas")
