"""The typed failures of the MPC layer: one exception per thing that can go wrong.

No paper equations here. Every solver path raises these (never a solver's own text
to be parsed), and the controllers turn them into a :class:`~.status.Status`.
"""

__all__ = ["SolverError", "Unfinished", "TargetError"]


class SolverError(RuntimeError):
    """A QP solver failed, was not installed, or returned no usable point."""


class Unfinished(SolverError):
    """The condensed solver stopped without an answer (iteration limit, cycling, an
    infeasibility verdict it cannot back).

    The compiled QP catches it and finishes the solve with its documented fallback
    (Clarabel on the full data); the fallback is recorded in the result.
    """


class TargetError(SolverError):
    """The steady-state target (14)-(16) is not an equilibrium within the bounds."""
