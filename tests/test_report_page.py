"""The report's first page (capfit.report_page, workflow/report/first_page.rst) for results the
coarse end-to-end run does not give (tests/test_workflow.py opens that one in a browser): the
response-surface method, a parameter not identifiable, a failed verification, warnings.  Each page
goes through what Snakemake does with it: Jinja2, then docutils."""
from __future__ import annotations

from pathlib import Path

import jinja2
from docutils.core import publish_parts

from capfit.report_page import render, significant

ROOT = Path(__file__).resolve().parents[1]
TEMPLATE = (ROOT / "workflow/report/first_page.rst").read_text()


def published(calibration, verification, tmp_path) -> str:
    figure = tmp_path / "figure.png"
    figure.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 200)   # long enough to need line breaks
    page = render(TEMPLATE, calibration, verification, dict.fromkeys(("maps", "surface", "verification_maps"), figure),
                  "results/x/calibration.yaml")
    rst = jinja2.Environment().from_string(page).render()
    # the result files the page links to, as Snakemake's report defines them
    rst += "".join(f"\n.. _{name}.png: javascript:void(0)" for name in ("maps", "surface", "verification_maps"))
    return publish_parts(rst, writer="html")["html_body"]


def test_rsm_run_with_an_unidentifiable_parameter_and_a_failed_verification(tmp_path):
    calibration = {
        "case": "ring", "method": "rsm", "fixed": {}, "warnings": ["the search did not converge {R: 1}"],
        "parameters": {
            "R": {"value": 0.8123, "interval_95": [0.71, 0.93], "identifiable": True},
            "alpha": {"value": None, "interval_95": None, "identifiable": False,
                      "reason": "the map is (nearly) unchanged along a direction that moves it",
                      "advice": "fix alpha (calibration.fixed: {alpha: VALUE}) and calibrate the others alone"},
        },
        "at_best": {"r": 0.98, "ssr": 0.1, "rmse": 0.02, "bias": None, "n": 40},
        "fe_evaluations": 17, "fe_failed": 1, "mesh_check_evaluations": 0, "stopping_reason": "MAXDES",
    }
    verification = {"fe_case": "hub.yaml", "status": "failed", "reason": "maximum number of increments"}
    html = published(calibration, verification, tmp_path)
    assert "System Message" not in html, html
    for text in ("0.812", "0.710 to 0.930", "not determined", "fix alpha (calibration.fixed: {alpha: VALUE})",
                 "17 FE runs (1 failed)", "Stopped: MAXDES", "maximum number of increments",
                 "the search did not converge {R: 1}", "results/x/calibration.yaml"):
        assert text in html, text
    assert html.count("<img") == 2        # no verification maps to show


def test_significant_digits():
    assert [significant(x) for x in (0.870772, 1.38711, 12345.0, None)] == ["0.871", "1.39", "1.23e+04", "n/a"]


def test_a_virtual_verification_part_and_none_are_said_so(tmp_path):
    """A verification map that is a virtual experiment is called one, with its truth's values (an
    overlay with a user's own data kept the bundled synthetic hub, 'verified' without a word); a
    config without a verification part says that instead of the section."""
    calibration = {
        "case": "ring", "method": "rsm", "fixed": {}, "warnings": [],
        "parameters": {"R": {"value": 1.2046, "interval_95": [0.677, 1.5], "identifiable": False,
                             "reason": "its 95 % interval reaches the bounds", "advice": "add lab tests"}},
        "at_best": {"r": 0.98, "ssr": 0.1, "rmse": 0.02, "bias": None, "n": 40},
        "fe_evaluations": 10, "fe_failed": 0, "mesh_check_evaluations": 0, "stopping_reason": "MAXDES",
    }
    verification = {"fe_case": "hub.yaml", "status": "ok", "r": 0.947, "rmse": 0.03, "bias": 0.01, "n": 64,
                    "measurement": {"kind": "virtual experiment", "truth": "data/hub/truth.nc",
                                    "truth_parameters": {"R": 0.88, "alpha": 0.09}}}
    html = published(calibration, verification, tmp_path)
    assert "System Message" not in html, html
    assert "virtual experiment" in html and "R = 0.88, alpha = 0.09" in html, html
    assert "verification.measurement.manifest" in html
    verification["measurement"] = {"kind": "micrographs", "manifest": "hub/manifest.csv"}
    assert "virtual experiment" not in published(calibration, verification, tmp_path)
    html = published(calibration, None, tmp_path)
    assert "System Message" not in html and "names no verification part" in html, html


def test_the_page_says_which_data_determine_each_combination(tmp_path):
    calibration = {
        "case": "ring", "method": "gauss_newton", "fixed": {}, "warnings": [],
        "parameters": {"R": {"value": 0.89, "interval_95": [0.67, 1.13], "identifiable": False,
                             "reason": "its 95 % half-width 0.235 exceeds the required precision 0.03"}},
        "determined": ["the data determine R + 5.86 alpha = 1.435 ± 0.018"],
        "information": [{"combination": "the data determine R + 5.86 alpha = 1.435 ± 0.018",
                         "information_share": {"map": 0.0598, "lab": 0.9385, "press": 0.0017}}],
        "at_best": {"r": 0.98, "ssr": 0.1, "rmse": 0.02, "bias": None, "n": 40},
        "fe_evaluations": 8, "fe_failed": 0, "mesh_check_evaluations": 11, "stopping_reason": "CONVERGED",
    }
    html = published(calibration, None, tmp_path)
    assert "System Message" not in html, html
    assert "R + 5.86 alpha = 1.435 ± 0.018 (map 6.0 %, lab tests 93.8 %, press record 0.2 %)." in html, html
