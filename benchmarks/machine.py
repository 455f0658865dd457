"""The ``machine`` object every benchmark prints: the same keys in every JSON.

    from machine import machine_info       # benchmarks/ is the script's own folder
"""

from __future__ import annotations

import os
import platform


def machine_info() -> dict:
    """Platform, processor, cores, Python and numpy/scipy versions, and the BLAS threads
    in effect (``threadpoolctl`` when installed, else the environment variables)."""
    import numpy as np
    import scipy

    blas_threads = None
    blas = None
    try:
        from threadpoolctl import threadpool_info
        pools = [p for p in threadpool_info() if p.get("user_api") == "blas"]
        if pools:
            blas_threads = max(int(p["num_threads"]) for p in pools)
            blas = ",".join(sorted({f"{p['internal_api']}:{p.get('architecture')}"
                                    for p in pools}))
    except ImportError:
        pass
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "blas": blas,
        "blas_threads": blas_threads,
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
    }
