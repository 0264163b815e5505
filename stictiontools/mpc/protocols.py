"""What a process, a prediction model and a dynamics builder must provide (Protocols).

No paper equations here: these are the written interfaces between the boxes of
Figure 10, so that any object with these attributes (a user's own process, a model
with another disturbance structure) plugs into the estimator, target and optimizers.
"""
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Process", "PredictionModel", "Dynamics"]


@runtime_checkable
class Process(Protocol):
    """A discrete process xi+ = f(xi, chi), y = C xi (1), with exact Jacobians.

    ``n, m, p`` are the state, input and output sizes, ``dt`` the sample time, ``C``
    the (p, n) output matrix, ``linear`` True when f is affine (then ``A``, ``B`` are
    its matrices).
    """

    n: int
    m: int
    p: int
    dt: float
    C: np.ndarray
    linear: bool

    def f(self, xi, chi): ...

    def h(self, xi): ...

    def jacobians(self, xi, chi): ...

    def jacobians_batch(self, XI, CHI): ...


@runtime_checkable
class PredictionModel(Protocol):
    """A disturbance-augmented model x+ = f(x, u, d), d+ = d, y = C x of (9)-(11).

    ``jacobians(x, u, d)`` returns (df/dx, df/du, df/dd); ``check(x, u)`` raises
    ``ValueError`` when the disturbance is not detectable there.
    """

    n: int
    m: int
    p: int
    nd: int
    dt: float
    C: np.ndarray
    linear: bool

    def f(self, x, u, d): ...

    def jacobians(self, x, u, d): ...

    def check(self, x, u): ...


@runtime_checkable
class Dynamics(Protocol):
    """The model's constraints of the dynamic QP (17)-(18).

    ``constraints(X, U)`` returns cvxpy constraints on the state and input Variables;
    ``update(x, d, plan)`` sets their Parameters for this sample; ``keep`` lists the
    Variables that stay decision variables when the QP is condensed.
    """

    keep: list

    def constraints(self, X, U): ...

    def update(self, x, d, plan): ...
