"""fmi_common's step guard (StepGuardMixin.do_step) on a small stand-in adapter, without
an FMU: what each outcome returns, restores and reports. (The FMU-level behaviour of both
adapters: test_fmi_reporting.py, test_fmu_slave_shell.py, test_fmu_slave_aero.py.)"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from pythonfmu.enums import Fmi2Status

from fmus import fmi_common


class CoreError(Exception):
    """The stand-in core's own error: its message says it all."""


class Adapter(fmi_common.StepGuardMixin, fmi_common.ReportingMixin):
    KIND = "standin"
    STEP_ERRORS = (CoreError, fmi_common.PortError)

    def __init__(self, fail: Exception | None = None):
        self._failure, self.fail = None, fail
        self.ports = SimpleNamespace(values=np.arange(3.0))
        self.core, self.advanced, self.ready = 10, [], True
        self.messages = []

    def report(self, message, status=Fmi2Status.ok):
        self.messages.append((status, message))

    def _core_ready(self):
        return self.ready

    def _core_snapshot(self):
        return self.core

    def _core_rollback(self, snapshot):
        self.core = snapshot

    def _advance(self, step_size):
        self.advanced.append(step_size)
        self.core += 1                         # half done when the core fails
        self.ports.values[:] = -1.0
        if self.fail is not None:
            raise self.fail


def test_a_step_that_succeeds_keeps_its_results():
    adapter = Adapter()
    assert adapter.do_step(0.5, 1e-3) is True
    assert adapter.core == 11 and adapter.advanced == [1e-3]
    np.testing.assert_array_equal(adapter.ports.values, -1.0)
    assert adapter.messages == []


@pytest.mark.parametrize("error, text", [
    (CoreError("Newton did not converge"), "CoreError: Newton did not converge"),
    (fmi_common.PortError("p[3] = nan: must be finite"), "PortError: p[3] = nan: must be finite"),
])
def test_a_known_error_is_a_discard_rolled_back_with_its_message(error, text):
    adapter = Adapter(fail=error)
    assert adapter.do_step(0.5, 1e-3) is False
    assert adapter.core == 10
    np.testing.assert_array_equal(adapter.ports.values, np.arange(3.0))
    assert adapter.messages == [(Fmi2Status.discard, "step t = 0.5 s, h = 0.001 s discarded, "
                                                     f"state rolled back: {text}")]


def test_an_unexpected_error_is_reported_with_its_traceback():
    adapter = Adapter(fail=KeyError("boom"))
    assert adapter.do_step(0.0, 2e-3) is False
    assert adapter.core == 10
    status, message = adapter.messages[-1]
    assert status == Fmi2Status.discard
    assert message.startswith("step t = 0 s, h = 0.002 s discarded, state rolled back: "
                              "KeyError: 'boom'\nTraceback")
    assert "in _advance" in message


@pytest.mark.parametrize("step_size", [0.0, -1e-3, float("nan"), float("inf")])
def test_a_bad_communication_step_is_refused_before_the_core_is_touched(step_size):
    adapter = Adapter()
    assert adapter.do_step(0.0, step_size) is False
    assert adapter.advanced == [] and adapter.core == 10
    assert f"PortError: communication step {step_size!r} must be > 0" in adapter.messages[-1][1]


def test_no_step_before_initialization_or_after_a_failure():
    adapter = Adapter()
    adapter.ready = False
    assert adapter.do_step(0.0, 1e-3) is False
    assert adapter.messages[-1] == (Fmi2Status.error, "do_step before exitInitializationMode")
    adapter.ready, adapter._failure = True, "set-up failed: E = -1"
    assert adapter.do_step(0.0, 1e-3) is False
    assert adapter.messages[-1] == (Fmi2Status.discard,
                                    "step at t = 0 s refused: set-up failed: E = -1")
    assert adapter.advanced == []
