"""Errors raised by the physics layer.

Every error of :mod:`models` derives from :class:`ModelError`, so a caller can catch the whole
family at once. Messages say what was expected and what was given.
"""

from __future__ import annotations

__all__ = ["ConvergenceError", "ModelError", "ModelTooLargeError", "ParameterError"]


class ModelError(Exception):
    """Base class of every error raised by :mod:`models`."""


class ParameterError(ModelError, ValueError):
    """An input value, array shape or file field is invalid."""


class ConvergenceError(ModelError, RuntimeError):
    """A nonlinear solve did not converge; no result is returned.

    Attributes:
        residual: Infinity norm of the equilibrium residual at the last iterate [N*m].
        iterations: Number of Newton iterations performed.
    """

    def __init__(self, message: str, *, residual: float, iterations: int) -> None:
        super().__init__(f"{message} (residual {residual:.3e} N*m after {iterations} iterations)")
        self.residual = residual
        self.iterations = iterations


class ModelTooLargeError(ModelError, MemoryError):
    """A model or an array it needs would not fit in this machine's memory; nothing was allocated.

    The message says how much was needed, how much is available, and what to do instead.
    """
