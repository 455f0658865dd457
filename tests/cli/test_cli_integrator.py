"""The time integrator's options (--rho-infinity / --amplitude-decay) on the commands that
step the structure: one of the two, replacing the configuration's integrator, recorded
where the run records its configuration, refused on a resumed ramp."""

from __future__ import annotations

import pytest

from master.cli import arguments
from master.cli import main as cli
from master.config import ConfigError, config_from_dict, load_config, with_integrator


def _args(**given):
    class Args:
        rho_infinity = given.get("rho_infinity")
        amplitude_decay = given.get("amplitude_decay")
    return Args()


def test_an_option_replaces_the_configurations_integrator():
    decaying = config_from_dict({"structure": {"amplitude_decay": 0.005}})
    assert decaying.structure.rho_infinity == 1.0
    alpha = arguments.with_integrator(decaying, _args(rho_infinity=0.9)).structure
    assert (alpha.rho_infinity, alpha.amplitude_decay) == (0.9, 0.0)
    back = arguments.with_integrator(config_from_dict({"structure": {"rho_infinity": 0.8}}),
                                     _args(amplitude_decay=0.01)).structure
    assert (back.rho_infinity, back.amplitude_decay) == (1.0, 0.01)
    assert arguments.with_integrator(decaying, _args()) is decaying


def test_a_configuration_naming_one_integrator_field_gets_the_other_neutral():
    """Whatever the default integrator, a file asking for the generalized alpha gets it."""
    for table, expected in (({"rho_infinity": 0.9}, (0.9, 0.0)),
                            ({"amplitude_decay": 0.005}, (1.0, 0.005)),
                            ({}, (load_config().structure.rho_infinity,
                                  load_config().structure.amplitude_decay))):
        s = config_from_dict({"structure": table}).structure
        assert (s.rho_infinity, s.amplitude_decay) == expected
    with pytest.raises(ConfigError, match=r"\[structure\] rho_infinity = 0.9 and "
                                          r"amplitude_decay = 0.01: choose one integrator"):
        config_from_dict({"structure": {"rho_infinity": 0.9, "amplitude_decay": 0.01}})
    with pytest.raises(ConfigError, match="not an integrator field"):
        with_integrator(load_config(), "beta", 0.1)


@pytest.mark.parametrize("command", ["run", "ramp", "flutter", "study"])
def test_the_two_options_together_are_refused(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main([command, "--rho-infinity", "0.9", "--amplitude-decay", "0.005"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not allowed with argument --rho-infinity" in err[0]


def test_a_resumed_ramp_refuses_another_integrator(tmp_path, capsys):
    status = cli.main(["ramp", "--resume", str(tmp_path), "--amplitude-decay", "0.005"])
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"aefmu ramp: error: --amplitude-decay 0.005: a resumed ramp goes on with "
                   f"the time integrator of its run.json; rerun without --amplitude-decay, "
                   f"or start a new ramp"]
