"""Exceptions of the shell core (self-contained: the FMU bundles this package alone)."""


class ShellError(Exception):
    """Base class of the errors the shell core raises on purpose."""


class ShellInputError(ShellError, ValueError):
    """A parameter, mesh or load is invalid; the message names it and the allowed range."""


class ConvergenceError(ShellError, RuntimeError):
    """Newton-Raphson did not converge; ``load_level`` is the fraction of load reached."""

    def __init__(self, message: str, load_level: float | None = None,
                 iterations: int | None = None):
        super().__init__(message)
        self.load_level = load_level
        self.iterations = iterations
