"""The BLAS thread count of the FMU's numerical work (part of :mod:`fmi_common`).

:class:`BlasThreads` limits it with threadpoolctl around the set-up and every step; the
``blas_threads`` parameter's range and description live here.
"""

from __future__ import annotations

import sys


#: allowed range of the ``blas_threads`` parameter of both FMUs (the FMU's own parameter:
#: this module is its one home)
BLAS_THREADS_RANGE = (1, 256)
BLAS_THREADS_DESCRIPTION = (
    "BLAS threads used by this FMU's numerical work (threadpoolctl limit applied during "
    "set-up and every step, the host's setting restored after); 1 is fastest for these "
    "small matrices and when several simulations share the cores")


class BlasThreads:
    """Limit BLAS threads to ``n`` around the FMU's work: ``with limiter: ...``.

    Uses threadpoolctl (a dependency of the project). If the host's Python lacks it,
    :attr:`warning` says so and the limiter does nothing.
    """

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self.warning: str | None = None
        self._controller = None
        self._active = None
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:
            self.warning = (f"blas_threads = {self.n} not applied: threadpoolctl is not "
                            f"installed in the host's Python ({sys.executable}); BLAS keeps "
                            f"its default thread count")
            return
        self._controller = ThreadpoolController()

    def __enter__(self):
        if self._controller is not None:
            self._active = self._controller.limit(limits=self.n, user_api="blas")
        return self

    def __exit__(self, *exc) -> None:
        if self._active is not None:
            self._active.restore_original_limits()
            self._active = None
