"""FMI helpers shared by the two FMU adapters (pythonfmu 0.7.0 slaves).

This package is copied into every FMU under a unique per-FMU name (``aefmu_shell_<tag>_fmi``,
``aefmu_vlm_<tag>_fmi``, see ``master.fmi.build``) because pythonfmu imports bundled modules
by file name and caches them per interpreter (docs/architecture.md). It therefore imports
nothing from this project: only numpy and pythonfmu, and its own modules by relative import.

Six jobs, one module each:

* :mod:`.ports` -- :class:`PortTable`: every Real variable of a slave lives in one flat
  float64 buffer; arrays are registered as FMI structured scalars ``name[k]``, k = 1..N,
  and the slave's ``get_real``/``set_real`` become one numpy fancy-index each; the
  ``register_*`` functions for the String and Integer variables.
* :mod:`.reporting` -- :class:`HostLogger` and :class:`ReportingMixin`: warnings and
  errors reach the host's logger whatever its debug-logging setting, and a refused value
  or a failed set-up never raises into pythonfmu (which would make the call fmi2Fatal; the
  status codes under pythonfmu 0.7.0 and libcosim are in that module's docstring).
* :mod:`.step_guard` -- :class:`StepGuardMixin`: fmi2DoStep's guard, once for both
  adapters: refuse a step the instance must not take, snapshot, step, and on any exception
  roll back and report fmi2Discard with the reason.
* :mod:`.threads` -- :class:`BlasThreads`: the BLAS thread count of the FMU's numerical
  work (threadpoolctl).
* :mod:`.state` -- :func:`state_to_bytes` / :func:`state_from_bytes`: a dict of numpy
  arrays to a self-checking byte blob (magic, kind, length, SHA-256, ``np.savez``
  payload) and back, never pickle (``allow_pickle=False``), so restoring a blob cannot
  execute anything; :class:`FmuStateMixin`, the adapters' FMU-state hooks.
* :mod:`.model_description` -- :func:`complete_model_structure`: adds
  ``<InitialUnknowns>`` (and ``<Outputs>`` if missing), unit definitions and a
  reproducible header to pythonfmu's XML so that ``fmpy validate`` is clean and builds are
  deterministic.

The names below are re-exported so that the adapters and the master use them as
``fmi_common.X`` whatever module holds them.
"""

from __future__ import annotations

from .model_description import FIXED_GENERATION_DATE, complete_model_structure
from .ports import (PortError, PortTable, not_settable_message, register_integer,
                    register_integer_parameter, register_string_parameter)
from .reporting import HostLogger, ReportingMixin
from .state import (_HEADER, FORMAT_VERSION, MAGIC, FmuStateMixin, StateBlobError,
                    check_state_arrays, copy_arrays, core_arrays, state_from_bytes,
                    state_to_bytes)
from .step_guard import STEP_TRACEBACK_FRAMES, StepGuardMixin
from .threads import BLAS_THREADS_DESCRIPTION, BLAS_THREADS_RANGE, BlasThreads

__all__ = [
    "BLAS_THREADS_DESCRIPTION", "BLAS_THREADS_RANGE", "FIXED_GENERATION_DATE",
    "FORMAT_VERSION", "MAGIC", "STEP_TRACEBACK_FRAMES", "BlasThreads", "FmuStateMixin",
    "HostLogger", "PortError", "PortTable", "ReportingMixin", "StateBlobError",
    "StepGuardMixin", "_HEADER", "check_state_arrays", "complete_model_structure",
    "copy_arrays", "core_arrays", "not_settable_message", "register_integer",
    "register_integer_parameter", "register_string_parameter", "state_from_bytes",
    "state_to_bytes",
]
