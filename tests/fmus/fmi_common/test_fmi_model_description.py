"""The model descriptions of both FMUs (fmi_common.model_description and the
variables the adapters register): every variable described, ``fmpy validate`` clean."""

from __future__ import annotations

import pytest
from fmpy import read_model_description

from fmu_fixtures import aero_fmu, shell_fmu  # noqa: F401


def _variables(fmu_path):
    return {v.name: v for v in read_model_description(str(fmu_path)).modelVariables}


@pytest.mark.parametrize("fixture", ["shell_fmu", "aero_fmu"])
def test_every_variable_has_a_description(fixture, request):
    missing = [name for name, v in _variables(request.getfixturevalue(fixture)).items()
               if not v.description]
    assert missing == []


@pytest.mark.parametrize("fixture", ["shell_fmu", "aero_fmu"])
def test_fmpy_validate_is_clean(fixture, request):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(request.getfixturevalue(fixture))) == []
