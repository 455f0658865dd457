"""Exceptions raised by the master, the command line and the configuration loader."""


class AefmuError(Exception):
    """Base class of every error the project raises on purpose."""


class ConfigError(AefmuError, ValueError):
    """A configuration file or a field in it is missing, malformed or out of range."""


class FmuError(AefmuError):
    """An FMU call returned an error status or an FMU could not be built or loaded."""


class CouplingError(AefmuError):
    """A coupled simulation cannot go on: a step failed at the smallest allowed size, or
    the coupling options are invalid."""
