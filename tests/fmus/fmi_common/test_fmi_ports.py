"""fmi_common.ports on a small stand-in slave, without an FMU: value references over
interleaved types, one flat buffer, and every refusal going to ``_refuse`` instead of
raising. (The same through both FMUs: test_fmu_slave_shell.py, test_fmu_slave_aero.py.)"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability

from fmus import fmi_common

P, CP, IN, OUT = (Fmi2Causality.parameter, Fmi2Causality.calculatedParameter,
                  Fmi2Causality.input, Fmi2Causality.output)
FIXED, TUNABLE, CONT = Fmi2Variability.fixed, Fmi2Variability.tunable, Fmi2Variability.continuous


class Slave(Fmi2Slave):
    """Registers ``E`` (fixed, checked > 0), ``n`` (an Integer in between), ``p[1..3]``
    (input), ``tol`` (tunable), ``theory`` (a String) and ``u[1..2]`` (output)."""

    def __init__(self):
        super().__init__(instance_name="ports", resources=".")
        self.refused, self.accepted = [], []
        self.ports = fmi_common.PortTable(self)
        self.ports.scalar("E", P, FIXED, start=2.0, unit="Pa",
                          check=lambda v: None if v > 0 else f"E = {v!r}: must be > 0")
        fmi_common.register_integer(self, "n", CP, FIXED, lambda: 7, "a count")
        self.ports.array("p", 3, IN, CONT, start=np.array([1.0, 2.0, 3.0]), unit="Pa")
        self.ports.scalar("tol", P, TUNABLE, start=1e-6)
        fmi_common.register_string_parameter(self, "theory", ("linear", "corotational"),
                                             "linear", "the theory")
        self.ports.array("u", 2, OUT, CONT, start=0.5, unit="m")
        self.ports.finalize(len(self.vars))

    def _refuse(self, name, message):
        self.refused.append((name, message))

    def _accept(self, name):
        self.accepted.append(name)

    def do_step(self, current_time, step_size):
        return True

    def vr(self, name):
        return next(vr for vr, var in self.vars.items() if var.name == name)


def test_value_references_skip_the_other_types_and_views_share_one_buffer():
    slave = Slave()
    names = [slave.vars[vr].name for vr in sorted(slave.vars)]
    assert names == ["E", "n", "p[1]", "p[2]", "p[3]", "tol", "theory", "u[1]", "u[2]"]
    table = slave.ports
    np.testing.assert_array_equal(table.values, [2.0, 1.0, 2.0, 3.0, 1e-6, 0.5, 0.5])
    assert table["p"].shape == (3,) and table["E"].shape == (1,)
    assert np.shares_memory(table["p"], table.values)
    assert table.get("tol") == 1e-6 and table.units["u"] == "m" and table.units["tol"] is None
    vrs = [slave.vr("u[2]"), slave.vr("E"), slave.vr("p[3]")]
    assert table.get_real(vrs) == [0.5, 2.0, 3.0]
    assert slave.vars[slave.vr("p[2]")].getter() == 2.0        # pythonfmu's own path
    with pytest.raises(TypeError, match=r"\[1\] are not of type Real"):
        table.get_real([slave.vr("E"), slave.vr("n")])
    with pytest.raises(fmi_common.PortError, match="unknown value reference"):
        table.get_real([len(slave.vars)])


def test_acceptable_values_are_stored_in_one_go():
    slave = Slave()
    slave.ports.set_real([slave.vr("p[1]"), slave.vr("p[3]"), slave.vr("E")], [10.0, 30.0, 5.0])
    np.testing.assert_array_equal(slave.ports["p"], [10.0, 2.0, 30.0])
    assert slave.ports.get("E") == 5.0
    assert slave.refused == [] and slave.accepted == ["E"]            # the check passed


def test_a_refused_value_is_reported_and_not_stored_the_others_are():
    slave = Slave()
    slave.ports.set_real([slave.vr("u[1]"), slave.vr("E"), slave.vr("p[2]")], [9.0, -1.0, 7.0])
    assert slave.ports["u"][0] == 0.5 and slave.ports.get("E") == 2.0
    assert slave.ports["p"][1] == 7.0
    assert slave.refused == [
        ("u[1]", "u[1] = 9.0 refused: u[1] is computed by the FMU and cannot be set"),
        ("E", "E = -1.0: must be > 0; the value is refused and E stays 2.0")]


def test_after_initialization_only_inputs_and_tunable_parameters_are_taken():
    slave = Slave()
    slave.ports.initialized = True
    slave.ports.set_real([slave.vr("E"), slave.vr("tol"), slave.vr("p[1]")], [3.0, 1e-3, math.pi])
    assert slave.ports.get("E") == 2.0
    assert slave.ports.get("tol") == 1e-3 and slave.ports["p"][0] == math.pi
    assert slave.refused == [("E", "E = 3.0 refused: E is a fixed parameter and cannot be set "
                                   "after fmi2ExitInitializationMode (it stays 2.0)")]


def test_string_parameter_is_checked_at_set_time():
    slave = Slave()
    setter = slave.vars[slave.vr("theory")].setter
    setter("foo")
    assert slave.theory == "linear"
    assert slave.refused[-1] == ("theory", "theory = 'foo': must be one of linear, corotational; "
                                           "the value is refused and theory stays 'linear'")
    setter("corotational")
    assert slave.theory == "corotational" and slave.accepted == ["theory"]
    slave.ports.initialized = True
    setter("linear")
    assert slave.theory == "corotational"
    assert "theory is a fixed parameter" in slave.refused[-1][1]


def test_a_port_registered_twice_or_after_finalize_is_an_error():
    slave = Slave()
    with pytest.raises(fmi_common.PortError, match="registered after finalize"):
        slave.ports.scalar("late", P, FIXED)
    table = fmi_common.PortTable(slave)
    table.scalar("x", P, FIXED)
    with pytest.raises(fmi_common.PortError, match="registered twice"):
        table.array("x", 2, IN, CONT)
