"""DesignSettings: the surface-gradient fit travels with every run, records made before it did
are read as what they were made with, and the dissertation's set-up is one call."""

from __future__ import annotations

import pytest

from solver.gradient_fits import DEFAULT_GRADIENT
from workbench.design import (
    DesignSettings,
    build_design_case,
    configured_problem,
    dissertation_settings,
)


def test_the_fit_is_stored_with_the_settings_and_read_back():
    s = DesignSettings("wing_fuselage", gradient="quadratic")
    d = s.to_dict()
    assert d["gradient"] == "quadratic"
    assert DesignSettings.from_dict(d) == s
    assert DesignSettings.from_dict(DesignSettings("sphere").to_dict()).gradient == DEFAULT_GRADIENT


def test_a_record_without_a_fit_is_read_as_the_set_up_it_was_made_with():
    """Runs stored before the settings named a fit were computed with the first-order fit and
    every Stratford panel at full weight: resuming or redrawing them must not change that."""
    old = {"case": "wing_fuselage", "case_params": {}, "bias": None, "weight": 0.5, "alphas_deg": None}
    s = DesignSettings.from_dict(old)
    assert s.gradient == "linear" and s.case_params == {"stratford_edges": "full"}
    kept = DesignSettings.from_dict({**old, "case_params": {"stratford_edges": "tapered"}})
    assert kept.case_params == {"stratford_edges": "tapered"}  # a value the record gave wins
    fairing = DesignSettings.from_dict({**old, "case": "hpv_fairing", "weight": None})
    assert fairing.gradient == "linear" and fairing.case_params == {}  # no edges to taper


@pytest.mark.parametrize("case_name", ["wing_fuselage", "bulb_keel"])
def test_the_dissertation_set_up_is_the_linear_fit_without_the_taper(case_name):
    settings = dissertation_settings(case_name)
    problem = configured_problem(build_design_case(settings), settings)
    assert problem.gradient == "linear"
    assert problem.stratford.panel_weights is None and problem.stratford.edge_idx is None
    default = configured_problem(build_design_case(DesignSettings(case_name)), DesignSettings(case_name))
    assert default.gradient == DEFAULT_GRADIENT and default.stratford.edge_idx is not None
    assert len(default.stratford.region_idx) < len(problem.stratford.region_idx)


def test_an_unknown_fit_is_refused_naming_the_fits():
    with pytest.raises(ValueError, match="gradient must be one of linear, quadratic, cubic"):
        DesignSettings("sphere", gradient="spline")
