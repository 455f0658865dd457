"""Argparse glue of the aefmu command line: one-line usage errors, negative numbers as
option values, defaults read from their owners, and owners' errors named by option.

Every parser of the command line is a :class:`Parser`. A bad value of an option gives one
line, ``aefmu <command>: error: <option> <value>: <rule>``, and exit status 2, whether
argparse refuses it (a malformed number, a value outside the choices) or the dataclass
that owns the value does (:class:`~master.coupling.engine.CouplingSettings`,
:class:`~master.experiments.ramp.RampOptions`, :class:`~master.experiments.case.Case`):
their ``<field> = <value>: <rule>`` errors are translated by :func:`options_named` into the
option's name and the value as typed. The range checks themselves live with the owners
and in :mod:`master.inputs`; this module restates none.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import re
from pathlib import Path
from typing import Mapping

from master.errors import AefmuError, ConfigError
from master.inputs import number  # noqa: F401 (the commands' float converter)
from master.inputs import shell_parameter

#: namespace attribute: {option: (dest, text)} of every option value the user typed
TYPED = "typed_option_values"

#: an owner's error: ``field = value: rule``, ``field 'value': rule`` or ``field: rule``
_OWNER_ERROR = re.compile(r"^(?P<field>[A-Za-z_]\w*)(?: = (?P<value>.*?)| (?P<quoted>.*?))?: "
                          r"(?P<rule>.*)$", re.S)


class OptionError(argparse.ArgumentError):
    """A bad option value, shown as ``<option> <value>: <rule>``."""

    def __init__(self, option: str, value, rule: str) -> None:
        self.argument_name, self.value, self.message = option, value, rule

    def __str__(self) -> str:
        return f"{self.argument_name} {shown(self.value)}: {self.message}"


def shown(value) -> str:
    """A value as the user typed it; quoted where it is empty or holds spaces."""
    text = str(value)
    return repr(text) if not text or any(c.isspace() for c in text) else text


def rule_of(message: str) -> str:
    """The rule of an owner's error (``tol = 2.0: must ...`` -> ``must ...``)."""
    match = _OWNER_ERROR.match(message)
    return match["rule"] if match else message


def option_name(action: argparse.Action) -> str:
    """How the user names an option: its long form (``--max-subiterations``)."""
    if not action.option_strings:
        return action.metavar or action.dest
    return max(action.option_strings, key=len)


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, ``<prog>: error: <message>``.

    Option values may be negative numbers (``--tol -1e-4``, ``--alpha -16``,
    ``--speeds -5,20``): any argument that starts with ``-`` and a digit (or ``-.`` and a
    digit, ``-inf``, ``-nan``) is a value, since no option of aefmu looks like a number.
    The value of each option the user typed is kept, as typed, in the namespace
    attribute :data:`TYPED`, for the messages of :func:`options_named`.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\.?\d|^-(inf|nan)", re.I)
        self._typed: dict[str, tuple[str, str]] = {}

    def error(self, message: str):
        message = re.sub(r"^argument (\S+): ", r"\1: ", " ".join(str(message).split()))
        self.exit(2, f"{self.prog}: error: {message}\n")

    def parse_known_args(self, args=None, namespace=None):
        self._typed = {}
        namespace, rest = super().parse_known_args(args, namespace)
        typed = dict(getattr(namespace, TYPED, None) or {})
        typed.update(self._typed)
        setattr(namespace, TYPED, typed)
        return namespace, rest

    def _get_values(self, action, arg_strings):
        # called for what the user typed only (a string default goes to _get_value)
        if action.option_strings and arg_strings:
            self._typed[option_name(action)] = (action.dest, " ".join(arg_strings))
        return super()._get_values(action, arg_strings)

    def _get_value(self, action, arg_string):
        type_func = self._registry_get("type", action.type, action.type)
        if not callable(type_func):
            return super()._get_value(action, arg_string)
        try:
            return type_func(arg_string)
        except (argparse.ArgumentTypeError, AefmuError) as err:
            raise OptionError(option_name(action), arg_string, rule_of(str(err))) from None
        except (TypeError, ValueError):
            kind = {"int": "an integer", "float": "a number"}.get(
                getattr(type_func, "__name__", ""), "a valid value")
            raise OptionError(option_name(action), arg_string, f"not {kind}") from None

    def _check_value(self, action, value):
        if action.choices is not None and value not in action.choices:
            allowed = ", ".join(map(str, action.choices))
            raise OptionError(option_name(action), value, f"must be one of {allowed}")


# -- converters: syntax only; the owner of the value checks its range ---------------------
# (a float: master.inputs.number, re-exported here)

def integer(text: str) -> int:
    """An int (its range is the owner's to check)."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError("not an integer") from None


def number_or_off(text: str) -> float | None:
    """A float, or None for 0 (the rule it sets is switched off)."""
    value = number(text)
    return None if value == 0 else value


# -- defaults and errors of the owners ----------------------------------------------------

def default(owner, field: str):
    """The default of ``owner``'s dataclass field ``field``."""
    for f in dataclasses.fields(owner):
        if f.name == field:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
    raise KeyError(f"{owner.__name__} has no field {field!r} with a default")


def fmt(value) -> str:
    """A default for a help text: ``1e-06``, ``25``, ``off`` for None."""
    if value is None:
        return "off"
    if isinstance(value, float) and math.isfinite(value):
        return f"{value:g}"
    return str(value)


@dataclasses.dataclass(frozen=True)
class FieldOption:
    """The option that sets an owner's field, and how its rule reads on the command line
    (``wording``: owner's phrase -> command line's, e.g. None (off) -> 0 (off))."""

    option: str
    wording: tuple[tuple[str, str], ...] = ()


@contextlib.contextmanager
def options_named(args, fields: Mapping[str, FieldOption]):
    """Translate an owner's ``<field> = <value>: <rule>`` error raised inside the block
    into ``<option> <value as typed>: <rule>`` (a :class:`ConfigError`), for the fields in
    ``fields``; other errors pass unchanged."""
    try:
        yield
    except (AefmuError, ValueError) as err:
        match = _OWNER_ERROR.match(" ".join(str(err).split()))
        if match is None or match["field"] not in fields:
            raise
        target = fields[match["field"]]
        typed = getattr(args, TYPED, None) or {}
        value = typed[target.option][1] if target.option in typed else (
            match["value"] or match["quoted"] or _value_of(args, target.option))
        rule = match["rule"]
        for owner_words, cli_words in target.wording:
            rule = rule.replace(owner_words, cli_words)
        raise ConfigError(f"{target.option} {shown(value)}: {rule}") from None


@contextlib.contextmanager
def naming(option: str, value):
    """Name ``option`` in an error raised inside the block about its ``value`` (a file or
    folder that is not what the option needs): ``--resume x: not a ramp output folder``."""
    try:
        yield
    except (AefmuError, ValueError) as err:
        message = " ".join(str(err).split())
        if message.startswith("-"):
            raise
        text = str(value)
        if not message.startswith(text):
            message = f"{shown(text)}: {message}"
        raise ConfigError(f"{option} {message}") from None


def _value_of(args, option: str) -> str:
    value = getattr(args, option.lstrip("-").replace("-", "_"), None)
    if isinstance(value, tuple):
        return ",".join(fmt(v) for v in value)
    return fmt(value)


def name_the_path_option(message: str, args) -> str:
    """An error about a file or folder the user named with an option (``--config``,
    ``--out``...) that does not say which option: ``cannot read configuration x.toml:
    ...`` becomes ``--config x.toml: cannot read configuration x.toml: ...``. A message
    that starts with the path (about the file's content: ``x.toml: [aero] dt = ...``, its
    field and range) or already names the option is returned unchanged."""
    for option, (dest, text) in (getattr(args, TYPED, None) or {}).items():
        value = getattr(args, dest, None)
        if not isinstance(value, Path):
            continue
        spellings = tuple(dict.fromkeys((text, str(value))))
        if message.startswith("-") or option in message or message.startswith(spellings):
            return message
        if any(spelling in message for spelling in spellings):
            return f"{option} {shown(text)}: {message}"
    return message


#: the time integrator's options -> their [structure] fields
INTEGRATOR_OPTIONS = {"--rho-infinity": "rho_infinity", "--amplitude-decay": "amplitude_decay"}


def add_integrator(parser: argparse.ArgumentParser) -> None:
    """--rho-infinity / --amplitude-decay (one of the two): the shell's time integrator,
    replacing the configuration's."""
    from master.config import StructureConfig

    defaults = StructureConfig()
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--rho-infinity", type=shell_parameter("rho_infinity"), default=None,
                       metavar="R",
                       help=f"time integrator of the structure: the generalized alpha with "
                            f"spectral radius R at infinite frequency, in [0, 1] (1: Newmark's "
                            f"average acceleration; default: the configuration's, "
                            f"{fmt(defaults.rho_infinity)})")
    group.add_argument("--amplitude-decay", type=shell_parameter("amplitude_decay"),
                       default=None, metavar="G",
                       help=f"time integrator of the structure: Newmark with the amplitude "
                            f"decay factor G (ANSYS TINTP: delta = 1/2 + G, alpha = "
                            f"(1 + G)^2/4), in [0, 0.5] (default: the configuration's, "
                            f"{fmt(defaults.amplitude_decay)})")


def integrator_option(args) -> tuple[str, float] | None:
    """(option, value) of the integrator option given, or None."""
    for option, dest in INTEGRATOR_OPTIONS.items():
        value = getattr(args, dest, None)
        if value is not None:
            return option, value
    return None


def with_integrator(config, args):
    """``config`` with the integrator of --rho-infinity / --amplitude-decay, if given."""
    from master.config import with_integrator as replace_integrator

    given = integrator_option(args)
    if given is None:
        return config
    option, value = given
    with naming(option, value):
        return replace_integrator(config, INTEGRATOR_OPTIONS[option], value)
