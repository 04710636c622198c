"""Exceptions raised by hystnarx.

Every error a user can cause by passing bad input is an :class:`InputError` (a
``ValueError``) whose message names the offending argument and the problem. The other
classes mark failures of the numerics or of files, so callers can catch them apart.
"""

from __future__ import annotations


class HystnarxError(Exception):
    """Base class of every exception raised on purpose by hystnarx."""


class InputError(HystnarxError, ValueError):
    """An argument is invalid.

    Parameters
    ----------
    argument : str
        Name of the offending argument (as the user wrote it, e.g. ``"u"`` or ``"--input"``).
    problem : str
        What is wrong with it, as a phrase (``"contains NaN at sample 12"``).
    """

    def __init__(self, argument: str, problem: str):
        self.argument = argument
        self.problem = problem
        super().__init__(f"{argument}: {problem}")


class TermSyntaxError(InputError):
    """A term or model string could not be parsed."""


class RankDeficiencyError(HystnarxError):
    """The regressor matrix is rank deficient; ``collinear`` lists the offending groups.

    Attributes
    ----------
    collinear : list of list of str
        Each entry is a group of regressor names that are linearly dependent.
    """

    def __init__(self, message: str, collinear: list[list[str]] | None = None):
        self.collinear = collinear or []
        super().__init__(message)


class DivergenceError(HystnarxError, ArithmeticError):
    """A simulation left the admissible range; ``sample`` is where it happened.

    ``stage`` names the block that failed when the simulation is a closed loop
    (``"PID"``, ``"inverse compensator"`` or ``"plant"``), else ``None``.
    """

    def __init__(self, message: str, sample: int, stage: str | None = None):
        self.sample = sample
        self.stage = stage
        super().__init__(message)


class NotInvertibleError(HystnarxError):
    """The model cannot be solved for the requested input."""


class NotInvertibleWarning(UserWarning):
    """The model's inverse exists but is not usable (unstable, ill-conditioned or saturating).

    Issued by :func:`~hystnarx.inverse.derive_inverse` and
    :class:`~hystnarx.inverse.InverseCompensator` (``on_not_invertible="warn"``); see
    :func:`~hystnarx.inverse.invertibility`.
    """


class ConvergenceError(HystnarxError):
    """An iterative solver or optimiser did not converge."""


class ModelFileError(HystnarxError, ValueError):
    """A model file is missing, truncated, of an unknown schema version or inconsistent."""


class DataFileError(HystnarxError, ValueError):
    """A data file cannot be read or lacks what was asked of it."""
