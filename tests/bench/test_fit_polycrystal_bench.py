"""The polycrystal Flexinol case of ``sma-opt bench fit`` at a tiny size: fields, agreement, and a bug it catches.

No timing is asserted (speed targets live in the benchmark's JSON). The tiny case: the three
Flexinol cycles at the pipeline's subsampling, 4 sub-populations, four of the pipeline's constants
(about 20 s a fit pair). Coarser samples are not smaller in the sense that matters: at every 16th
sample our Radau steps and the adaptive baseline disagree by 2 standard errors (the discretisation).
"""

from __future__ import annotations

import json

import pytest

from sma_opt.bench import run_benchmark
from sma_opt.bench import fit_polycrystal

TINY = {"every": 4, "count": 4, "names": ["transformation_stress_low", "stress_temperature_slope",
                                           "transformation_strain", "transformation_stress_spread"], "survey": False,
        "diff_steps": (1e-4, 1e-5)}
#: Agreement required of the tiny case (in our standard errors): the two discretisations differ by less.
AGREEMENT = 1.0


def _pipeline_or_skip():
    try:
        return fit_polycrystal.load_pipeline()
    except FileNotFoundError as exc:
        pytest.skip(str(exc))


def test_fit_bench_json_has_both_cases(tmp_path):
    _pipeline_or_skip()
    path = tmp_path / "fit.json"
    result = run_benchmark("fit", repeats=1, json_path=path, baseline_repeats=1, collocation=False,
                           polycrystal_repeats=1, polycrystal_baseline_repeats=1,
                           polycrystal_options={**TINY, "survey": True})
    data = json.loads(path.read_text())
    for key in ("name", "ours_s", "baseline", "baseline_s", "speedup", "cases"):
        assert key in data
    assert [case["name"] for case in data["cases"]] == ["fit_single_spring", "fit_polycrystal_flexinol"]
    assert data["details"]["headline_case"] == "fit_single_spring" and data["ours_s"] == data["cases"][0]["ours_s"]
    poly = data["cases"][1]
    for key in ("ours_s", "baseline", "baseline_s", "speedup", "agreement", "details"):
        assert key in poly
    assert poly["speedup"] == pytest.approx(poly["baseline_s"] / poly["ours_s"])
    assert poly["details"]["grain_count"] == 4 and poly["details"]["constants"] == TINY["names"]
    assert poly["agreement"]["max_diff_in_stderr"] < AGREEMENT
    agreement = poly["agreement"]
    assert agreement["cost_ours"] == pytest.approx(agreement["cost_baseline"], rel=1e-2)
    # each optimum is (nearly) as good in the other's model as that model's own optimum
    assert agreement["cost_of_ours_in_baseline_model"] == pytest.approx(agreement["cost_baseline"], rel=1e-3)
    assert agreement["cost_of_baseline_in_ours_model"] == pytest.approx(agreement["cost_ours"], rel=1e-3)
    # every integrator of the survey computes the same residuals at the start
    survey = poly["details"]["integrator_survey"]
    assert set(survey) == set(fit_polycrystal.SURVEY_METHODS)
    costs = [entry["cost"] for entry in survey.values()]
    assert max(costs) == pytest.approx(min(costs), rel=1e-5)
    assert "fit_polycrystal_flexinol" in result.table()
    # the baseline's documented step search: every step tried, the reported one ends lowest
    search = poly["details"]["baseline_diff_step_search"]
    assert [row["diff_step"] for row in search] == list(TINY["diff_steps"])
    costs = {row["diff_step"]: row["cost"] for row in search}
    assert costs[poly["details"]["baseline_diff_step"]] <= min(costs.values()) * (1 + fit_polycrystal.SEARCH_COST_TIE)
    assert poly["agreement"]["cost_baseline"] == costs[poly["details"]["baseline_diff_step"]]


def test_a_baseline_that_weights_one_test_twice_fails_the_agreement(monkeypatch):
    """Residual weights that differ from ours (the 50 MPa test counted twice) move the optimum by tens of stderr."""
    _pipeline_or_skip()
    plain = fit_polycrystal.ScipyPolycrystal.residuals

    def first_log_doubled(self, q):
        r = plain(self, q).copy()
        r[: self.logs[0].time.size] *= 2.0
        return r

    monkeypatch.setattr(fit_polycrystal.ScipyPolycrystal, "residuals", first_log_doubled)
    case = fit_polycrystal.run_case(repeats=1, baseline_repeats=1, **TINY)
    assert case["agreement"]["max_diff_in_stderr"] > 10 * AGREEMENT


def test_bad_inputs_raise_clear_errors():
    _pipeline_or_skip()
    with pytest.raises(ValueError, match="not among the pipeline's"):
        fit_polycrystal.run_case(names=["convection_coefficient"], survey=False)
    with pytest.raises(ValueError, match="integrates with one of"):
        fit_polycrystal.ScipyPolycrystal([], None, [], [], None, method="RK45")
    with pytest.raises(ValueError, match="perturbation"):
        fit_polycrystal.perturbed_start(None, [], 4, 1.5)
