"""Per-field convergence measures and their all-of combination."""

from __future__ import annotations

import math

import numpy as np
import pytest

from master.coupling.convergence import (ConvergenceSetupError, ConvergenceTest, FieldMeasure, rms)

# powers of two keep every norm and threshold below exact in binary
TOL = 2.0 ** -10


def test_rms_is_the_root_mean_square():
    assert rms(np.array([3.0, 4.0])) == math.sqrt(12.5)
    assert rms(np.zeros(0)) == 0.0


def test_change_measure_needs_two_subiterations_and_passes_at_the_threshold():
    test = ConvergenceTest([FieldMeasure("uz", TOL)], min_iterations=1, max_iterations=10)
    test.start_window()
    first = test.check({"uz": np.ones(8)})
    assert first.status == "continue"
    assert math.isnan(first.fields[0].norm) and not first.fields[0].passed
    # change exactly rel_tol * RMS(value): passes (<=)
    at = test.check({"uz": np.ones(8) + TOL})
    f = at.fields[0]
    assert f.norm == TOL and f.magnitude == 1.0 + TOL
    assert f.threshold == TOL * (1.0 + TOL)
    assert f.norm <= f.threshold and f.passed and at.status == "converged"


def test_change_measure_fails_just_above_the_threshold():
    test = ConvergenceTest([FieldMeasure("uz", TOL)], max_iterations=10)
    test.start_window()
    test.check({"uz": np.ones(8)})
    report = test.check({"uz": np.ones(8) * (1.0 + 2.0 * TOL)})
    assert report.fields[0].ratio == pytest.approx(2.0 / (1.0 + 2.0 * TOL), rel=1e-15)
    assert report.status == "continue"


def test_change_is_against_the_last_subiteration_only():
    test = ConvergenceTest([FieldMeasure("p", 1e-3)], max_iterations=10)
    test.start_window()
    for value in (1.0, 2.0, 3.0):
        report = test.check({"p": np.full(4, value)})
    assert report.fields[0].norm == 1.0


def test_residual_measure_compares_output_and_input():
    test = ConvergenceTest([FieldMeasure("vz", 1e-2, kind="residual")], max_iterations=5)
    test.start_window()
    y = np.array([1.0, -1.0, 2.0, -2.0])
    report = test.check({"vz": y}, inputs={"vz": y - np.array([0.0, 0.0, 0.0, 0.02])})
    assert report.fields[0].norm == pytest.approx(0.01, rel=1e-14)
    assert report.fields[0].threshold == pytest.approx(1e-2 * math.sqrt(2.5), rel=1e-14)
    assert report.status == "converged"  # residual is available at the first pass
    with pytest.raises(ConvergenceSetupError, match=r"inputs\['vz'\]"):
        test.check({"vz": y})


def test_rms_makes_the_floor_independent_of_the_number_of_entries():
    floor = 2.0 ** -30  # about 1e-9 m, exact in binary
    for n in (16, 1024):
        test = ConvergenceTest([FieldMeasure("uz", 1e-6, abs_floor=floor)], max_iterations=5)
        test.start_window()
        test.check({"uz": np.zeros(n)})
        report = test.check({"uz": np.full(n, floor)})  # every entry moved by the floor
        assert report.fields[0].norm == floor
        assert report.converged
        test.start_window()
        test.check({"uz": np.zeros(n)})
        assert not test.check({"uz": np.full(n, 1.5 * floor)}).converged


def test_absolute_floor_decides_a_field_at_rest():
    rest = np.zeros(6)
    wiggle = np.full(6, 1e-14)
    relative_only = ConvergenceTest([FieldMeasure("uz", 1e-6)], max_iterations=5)
    with_floor = ConvergenceTest([FieldMeasure("uz", 1e-6, abs_floor=1e-12)], max_iterations=5)
    for test, expected in [(relative_only, "continue"), (with_floor, "converged")]:
        test.start_window()
        test.check({"uz": rest})
        report = test.check({"uz": wiggle})
        assert report.status == expected
    # a zero field that does not move passes even without a floor (ratio 0)
    relative_only.start_window()
    relative_only.check({"uz": rest})
    report = relative_only.check({"uz": rest})
    assert report.converged and report.fields[0].ratio == 0.0
    assert report.fields[0].threshold == 0.0


def test_all_fields_must_pass():
    test = ConvergenceTest([FieldMeasure("uz", 1e-3), FieldMeasure("p", 1e-3)],
                           max_iterations=10)
    test.start_window()
    test.check({"uz": np.ones(3), "p": np.ones(5)})
    report = test.check({"uz": np.ones(3), "p": np.full(5, 1.1)})
    assert [f.passed for f in report.fields] == [True, False]
    assert report.status == "continue" and not report.all_passed
    report = test.check({"uz": np.ones(3), "p": np.full(5, 1.1)})
    assert report.status == "converged"
    assert report.norms() == {"uz": 0.0, "p": 0.0}
    assert report.ratios() == {"uz": 0.0, "p": 0.0}



def test_a_field_that_does_not_decide_is_reported_only():
    """The residual criterion's p: judged and reported, but the iterate's residual decides."""
    test = ConvergenceTest([FieldMeasure("uz", 1e-3, kind="residual"),
                            FieldMeasure("p", 1e-3, decides=False)], max_iterations=10)
    test.start_window(previous={"p": np.ones(5)})
    report = test.check({"uz": np.ones(3), "p": np.full(5, 2.0)}, inputs={"uz": np.ones(3)})
    assert [f.passed for f in report.fields] == [True, False]
    assert report.status == "converged"
    report = test.check({"uz": np.full(3, 2.0), "p": np.full(5, 2.0)},
                        inputs={"uz": np.ones(3)})
    assert [f.passed for f in report.fields] == [False, True]
    assert report.status == "continue"

def test_min_iterations_delays_convergence():
    test = ConvergenceTest([FieldMeasure("uz", 1e-3, kind="residual")], min_iterations=3,
                           max_iterations=5)
    test.start_window()
    y = np.ones(4)
    statuses = [test.check({"uz": y}, inputs={"uz": y}).status for _ in range(3)]
    assert statuses == ["continue", "continue", "converged"]


def test_max_iterations_gives_up_but_a_pass_at_the_last_one_still_converges():
    test = ConvergenceTest([FieldMeasure("uz", 1e-3)], min_iterations=1, max_iterations=3)
    test.start_window()
    reports = [test.check({"uz": np.full(2, float(k))}) for k in range(3)]
    assert [r.status for r in reports] == ["continue", "continue", "give_up"]
    assert reports[-1].reason == "max_iterations" and reports[-1].iteration == 3
    test.start_window()
    test.check({"uz": np.ones(2)})
    test.check({"uz": np.full(2, 2.0)})
    assert test.check({"uz": np.full(2, 2.0)}).status == "converged"


def test_min_equal_to_max_converges_or_gives_up_at_that_count():
    test = ConvergenceTest([FieldMeasure("uz", 1e-3, kind="residual")], min_iterations=2,
                           max_iterations=2)
    test.start_window()
    y = np.ones(2)
    assert test.check({"uz": y}, inputs={"uz": y}).status == "continue"
    assert test.check({"uz": y}, inputs={"uz": y}).status == "converged"
    test.start_window()
    test.check({"uz": y}, inputs={"uz": y})
    assert test.check({"uz": y}, inputs={"uz": 2 * y}).status == "give_up"


def test_non_finite_values_give_up_at_once():
    test = ConvergenceTest([FieldMeasure("uz", 1e-3), FieldMeasure("p", 1e-3)],
                           max_iterations=50)
    test.start_window()
    report = test.check({"uz": np.array([1.0, np.inf]), "p": np.ones(2)})
    assert report.status == "give_up" and report.reason == "non_finite"


def test_start_window_forgets_the_previous_subiteration():
    test = ConvergenceTest([FieldMeasure("uz", 1e-3)], max_iterations=10)
    test.start_window()
    test.check({"uz": np.ones(2)})
    test.start_window()
    report = test.check({"uz": np.ones(2)})
    assert report.iteration == 1 and report.status == "continue"


def test_values_are_copied_and_extra_fields_ignored():
    test = ConvergenceTest([FieldMeasure("uz", 1e-3)], max_iterations=10)
    test.start_window()
    buffer = np.ones(3)
    test.check({"uz": buffer, "vz": np.zeros(7)})
    buffer[:] = 5.0  # the caller reuses its buffer
    report = test.check({"uz": buffer})
    assert report.fields[0].norm == 4.0


def test_report_as_dict():
    test = ConvergenceTest([FieldMeasure("uz", 0.5, abs_floor=0.25, kind="residual")])
    test.start_window()
    d = test.check({"uz": np.array([1.0])}, inputs={"uz": np.array([0.0])}).as_dict()
    assert d == {"iteration": 1, "status": "continue", "reason": "",
                 "fields": {"uz": {"kind": "residual", "norm": 1.0, "ratio": 2.0,
                                   "threshold": 0.5, "passed": False}}}


@pytest.mark.parametrize("kwargs,match", [
    (dict(name="uz", rel_tol=0.0), r"uz: rel_tol = 0.0.*> 0"),
    (dict(name="uz", rel_tol=-1e-6), "rel_tol = -1e-06"),
    (dict(name="uz", rel_tol=float("nan")), "rel_tol = nan"),
    (dict(name="uz", rel_tol=float("inf")), "rel_tol = inf"),
    (dict(name="uz", rel_tol=True), "rel_tol = True"),
    (dict(name="uz", rel_tol="1e-6"), "rel_tol = '1e-6'"),
    (dict(name="uz", rel_tol=1e-6, abs_floor=-1e-9), r"abs_floor = -1e-09.*>= 0"),
    (dict(name="uz", rel_tol=1e-6, abs_floor=float("nan")), "abs_floor = nan"),
    (dict(name="uz", rel_tol=1e-6, kind="relative"), r"kind = 'relative'.*change, residual"),
    (dict(name="", rel_tol=1e-6), "name"),
])
def test_bad_measures_are_named(kwargs, match):
    with pytest.raises(ConvergenceSetupError, match=match):
        FieldMeasure(**kwargs)


@pytest.mark.parametrize("args,match", [
    (dict(measures=[]), "empty"),
    (dict(measures=["uz"]), "not a FieldMeasure"),
    (dict(measures=[FieldMeasure("uz", 1e-6), FieldMeasure("uz", 1e-3)]), "unique"),
    (dict(min_iterations=0), "min_iterations = 0.*>= 1"),
    (dict(min_iterations=2.0), "min_iterations = 2.0"),
    (dict(max_iterations=True), "max_iterations = True"),
    (dict(min_iterations=5, max_iterations=4), r"max_iterations = 4.*>= min_iterations = 5"),
    (dict(measures=[FieldMeasure("uz", 1e-6, decides=False)]), "no measure decides"),
])
def test_bad_tests_are_named(args, match):
    args.setdefault("measures", [FieldMeasure("uz", 1e-6)])
    with pytest.raises(ConvergenceSetupError, match=match):
        ConvergenceTest(**args)


def test_malformed_values_are_named():
    test = ConvergenceTest([FieldMeasure("uz", 1e-6), FieldMeasure("vz", 1e-6)])
    test.start_window()
    with pytest.raises(ConvergenceSetupError, match=r"no field 'vz'"):
        test.check({"uz": np.ones(2)})
    with pytest.raises(ConvergenceSetupError, match=r"values\['uz'\] has shape \(2, 2\)"):
        test.check({"uz": np.ones((2, 2)), "vz": np.ones(2)})
    test.check({"uz": np.ones(2), "vz": np.ones(2)})
    with pytest.raises(ConvergenceSetupError, match=r"values\['vz'\].*expected \(2,\)"):
        test.check({"uz": np.ones(2), "vz": np.ones(3)})
