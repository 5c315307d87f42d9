"""Calibrations in reports: each on the page of the run made with its calibrated model, and
calibrations.csv / the cohort page's table (held-out and fit R² per calibration and DOF)."""
from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
from browser import load
from cases import CAL_VALIDATION as CAL
from click.testing import CliRunner
from minimal import write_minimal

from nmsctl.cli.main import cli


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    """Two calibrations (different trials) of the minimal model, each run with its calibrated model."""
    tmp = tmp_path_factory.mktemp("calcohort")
    write_minimal(tmp)
    runner = CliRunner()
    base = CAL.replace('<uncertainty bootstrap="3" seed="2"/>', "").replace('maxEvaluations="120"', 'maxEvaluations="40"')
    variants = {"cal_x": base, "cal_y": base.replace('<timeRange start="0.3" end="0.65"/>',
                                                     '<timeRange start="0.25" end="0.7"/>')}
    for name, text in variants.items():
        (tmp / f"{name}.xml").write_text(text.replace("<resultsDirectory>cal</resultsDirectory>",
                                                      f"<resultsDirectory>{name}</resultsDirectory>"))
        r = runner.invoke(cli, ["-q", "calibrate", str(tmp / f"{name}.xml")])
        assert r.exit_code == 0, r.output
        r = runner.invoke(cli, ["-q", "run", str(tmp / "run.xml"), "--model", str(tmp / name / "calibrated_model.xml"),
                                "-o", str(tmp / f"run_{name}")])
        assert r.exit_code == 0, r.output
    return tmp


@pytest.mark.slow
def test_each_calibration_on_its_runs_page_and_in_calibrations_csv(cohort, tmp_path):
    out = tmp_path / "rep"
    # named in the opposite order to the runs: placed by the calibrated model's hash, not by order
    r = CliRunner().invoke(cli, ["report", str(cohort / "run_cal_x"), str(cohort / "run_cal_y"),
                                 "--calibration", str(cohort / "cal_y"), "--calibration", str(cohort / "cal_x"),
                                 "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "warning" not in r.output
    for name in ("cal_x", "cal_y"):
        page = (out / f"run_{name}.html").read_text()
        assert f"{cohort / name / 'calibration.json'}" in page
        other = "cal_y" if name == "cal_x" else "cal_x"
        assert f"{cohort / other / 'calibration.json'}" not in page
    df = pd.read_csv(out / "calibrations.csv")
    assert list(df["calibration"]) == ["cal_y", "cal_x"] and set(df["dof"]) == {"knee"}
    for row in df.itertuples():
        cal = json.loads((cohort / row.calibration / "calibration.json").read_text())
        loto = cal["validation"]["leave_one_trial_out_mean"]["knee"]
        assert row.heldout_r2 == loto["r2"] and row.heldout_rmse_nm == loto["rmse"]
        assert row.heldout_n_trials == 2 and row.heldout_kind == "leave_one_trial_out"
        fit = [m["knee"]["r2"] for m in cal["steps"][-1]["metrics_after"].values()]
        assert row.fit_r2 == pytest.approx(np.mean(fit), rel=0, abs=1e-15) and row.fit_n_trials == 2
        assert row.objective == cal["steps"][-1]["objective"]
        assert row.evaluations == sum(s["n_evaluations"] for s in cal["steps"])
        assert row.n_parameters == len(cal["steps"][0]["parameters"])
        assert row.at_bound == sum(p["at_bound"] for p in cal["steps"][0]["parameters"])
        assert row.unstable_across_trials == len(cal["validation"]["parameter_stability"]["unstable"])
    html = (out / "cohort.html").read_text()
    assert '<table class="calibrations">' in html and html.count('data-key="cal/') >= 6
    dom, problems = load(out / "cohort.html", tmp_path / "browser")  # no console error, no broken image
    assert problems == [] and 'data-ready="1"' in dom and 'data-broken-images="0"' in dom, problems
    cells = re.findall(r'data-key="cal/([^/"]+)/knee/heldout_r2" data-value="([^"]+)"', dom)
    assert sorted(cells) == sorted((row.calibration, repr(row.heldout_r2)) for row in df.itertuples())


def test_a_calibration_of_no_run_is_said_and_kept_in_the_table(cohort, tmp_path):
    r = CliRunner().invoke(cli, ["report", str(cohort / "run_cal_x"), str(cohort / "run_cal_x"),
                                 "-o", str(tmp_path / "dup")])
    assert r.exit_code == 2  # (two runs of one name: refused as before)
    out = tmp_path / "rep"
    r = CliRunner().invoke(cli, ["report", str(cohort / "run_cal_x"), "--calibration", str(cohort / "cal_x"),
                                 "--calibration", str(cohort / "cal_y"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert f"{cohort / 'cal_y' / 'calibration.json'}: no run was computed with its calibrated model" in r.output
    assert f"{cohort / 'cal_y' / 'calibration.json'}" not in (out / "run_cal_x.html").read_text()
    assert list(pd.read_csv(out / "calibrations.csv")["calibration"]) == ["cal_x", "cal_y"]
    # one calibration that matches no run: on the first page, with the warning (as before)
    r = CliRunner().invoke(cli, ["report", str(cohort / "run_cal_x"), "--calibration", str(cohort / "cal_y"),
                                 "-o", str(tmp_path / "one")])
    assert r.exit_code == 0 and "were not computed with the calibrated model" in r.output, r.output
    assert f"{cohort / 'cal_y' / 'calibration.json'}" in (tmp_path / "one" / "run_cal_x.html").read_text()


def test_the_same_calibration_twice_is_exit_2(cohort, tmp_path):
    r = CliRunner().invoke(cli, ["report", str(cohort / "run_cal_x"), "--calibration", str(cohort / "cal_x"),
                                 "--calibration", str(cohort / "cal_x" / "calibration.json"), "-o", str(tmp_path / "r")])
    assert r.exit_code == 2 and "named twice" in r.output, r.output
    assert not (tmp_path / "r").exists()


def test_calibrations_among_the_setups_count_as_calibration(cohort, tmp_path):
    """A cohort's results/*/ glob mixes run and calibration results directories; calibration
    setups may be named too: both are taken as --calibration."""
    out = tmp_path / "rep"
    r = CliRunner().invoke(cli, ["report", str(cohort / "cal_x"), str(cohort / "run_cal_x"), str(cohort / "cal_y.xml"),
                                 str(cohort / "run_cal_y"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.glob("*.html")) == ["cohort.html", "run_cal_x.html", "run_cal_y.html"]
    assert list(pd.read_csv(out / "calibrations.csv")["calibration"]) == ["cal_x", "cal_y"]
    assert f"{cohort / 'cal_y' / 'calibration.json'}" in (out / "run_cal_y.html").read_text()
    r = CliRunner().invoke(cli, ["report", str(cohort / "cal_x"), str(cohort / "cal_y.xml"), "-o", str(tmp_path / "n")])
    assert r.exit_code == 2 and "no run among SETUPS" in r.output, r.output
    assert not (tmp_path / "n").exists()


def test_results_override_applies_to_the_one_run_setup(cohort, tmp_path):
    """--results was silently ignored as soon as SETUPS held more than one item (e.g. a run setup
    and its calibration); it now applies to the one run setup, and is refused for several runs."""
    r = CliRunner().invoke(cli, ["report", str(cohort / "run.xml"), str(cohort / "cal_x"), "--results",
                                 str(cohort / "run_cal_x"), "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    assert f"{cohort / 'cal_x' / 'calibration.json'}" in (tmp_path / "rep" / "run_cal_x.html").read_text()
    r = CliRunner().invoke(cli, ["report", str(cohort / "run_cal_x"), str(cohort / "run_cal_y"), "--results",
                                 str(cohort / "run_cal_x"), "-o", str(tmp_path / "rep2")])
    assert r.exit_code == 2 and "<--results>: names the results directory of a single run setup" in r.output, r.output
    assert not (tmp_path / "rep2").exists()
