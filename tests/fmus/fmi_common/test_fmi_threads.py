"""fmi_common.threads: the BLAS thread limit of the FMUs' work (issue 7 section 5)."""

from __future__ import annotations

import sys

import pytest


def test_blas_threads_limit_applies_inside_and_restores_after():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from fmus.fmi_common import BlasThreads

    def blas_threads():
        return [pool["num_threads"] for pool in threadpoolctl.threadpool_info()
                if pool["user_api"] == "blas"]

    before = blas_threads()
    if not before:
        pytest.skip("no BLAS library loaded that threadpoolctl controls")
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        with BlasThreads(1):
            assert blas_threads() == [1] * len(before)
        assert blas_threads() == [2] * len(before)              # the host's setting
    assert blas_threads() == before


def test_blas_threads_without_threadpoolctl_warns_and_goes_on(monkeypatch):
    from fmus.fmi_common import BlasThreads
    monkeypatch.setitem(sys.modules, "threadpoolctl", None)      # import fails
    limiter = BlasThreads(1)
    assert "threadpoolctl is not installed" in limiter.warning
    with limiter:
        pass
