"""Exceptions of the vortex-lattice core.

Self-contained on purpose: the aero FMU copies this package into its resources under
another name, so nothing here may import from outside the package.
"""


class VlmError(Exception):
    """Base class of the errors the vortex-lattice core raises on purpose."""


class VlmInputError(VlmError, ValueError):
    """A geometry, input, state or parameter is invalid; the message names it and why."""


class VlmStateError(VlmInputError):
    """A serialised state does not match this lattice or is internally inconsistent."""
