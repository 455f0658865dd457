"""Interface-update (acceleration) schemes of the implicit coupling.

Each scheme maps one Gauss-Seidel pass ``x -> x_tilde = S(F(x))`` to the next interface
guess; see :mod:`master.coupling.acceleration.base` for the window protocol. The coupling loop's
``explicit`` method (one pass per step) needs no accelerator.
"""

from __future__ import annotations

import inspect

from .aitken import AitkenRelaxation
from .base import (AccelerationError, AccelerationUsageError, Accelerator, FieldScaling,
                   field_slices, validate_fields)
from .constant import ConstantRelaxation
from .iqn_ils import IQNILS

ACCELERATORS = {"constant": ConstantRelaxation, "aitken": AitkenRelaxation,
                "iqn-ils": IQNILS}
METHODS = tuple(ACCELERATORS)

__all__ = ["ACCELERATORS", "METHODS", "AccelerationError", "AccelerationUsageError",
           "Accelerator", "AitkenRelaxation", "ConstantRelaxation", "FieldScaling", "IQNILS",
           "field_slices", "make_accelerator", "method_options", "validate_fields"]


def method_options(method: str) -> dict[str, object]:
    """The options of ``method`` and their defaults."""
    cls = _accelerator_class(method)
    params = list(inspect.signature(cls.__init__).parameters.values())[2:]  # self, fields
    return {p.name: p.default for p in params}


def make_accelerator(method: str, fields, **options) -> Accelerator:
    """The accelerator ``method`` (one of :data:`METHODS`) over ``fields``.

    ``options`` are the keyword arguments of that class (see :func:`method_options`);
    an unknown method or option raises :class:`AccelerationError` naming the allowed ones.
    """
    cls = _accelerator_class(method)
    allowed = method_options(method)
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise AccelerationError(
            f"method {method!r}: unknown option(s) {', '.join(unknown)}; allowed: "
            f"{', '.join(f'{k} (default {v!r})' for k, v in allowed.items())}")
    return cls(fields, **options)


def _accelerator_class(method: str) -> type[Accelerator]:
    if method == "explicit":
        raise AccelerationError(
            "method 'explicit' has no accelerator: the coupling loop makes one pass per "
            f"step without one; accelerated methods are {', '.join(METHODS)}")
    try:
        return ACCELERATORS[method]
    except (KeyError, TypeError):
        raise AccelerationError(f"method = {method!r}: must be one of "
                                f"{', '.join(METHODS)} (or 'explicit', handled by the "
                                "coupling loop)") from None
