"""nmsctl report: self-contained HTML pages checked in a real browser, numeric metric tables."""
from __future__ import annotations

import base64
import json
import math
import re
import struct

import numpy as np
import pandas as pd
import pytest
from browser import load
from click.testing import CliRunner
from conftest import REPO

from nmsctl.cli.main import cli

pytestmark = pytest.mark.slow  # two runs, two pages, Chromium: about 30 s


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    """Run the real embedded example and the synthetic one, then report both as a cohort."""
    tmp = tmp_path_factory.mktemp("report")
    runner = CliRunner()
    for setup, out in (("example_walk36.xml", "walk36_real"), ("example_walk.xml", "walk_synthetic")):
        r = runner.invoke(cli, ["-q", "run", str(REPO / "setups" / setup), "-o", str(tmp / out)])
        assert r.exit_code == 0, r.output
    r = runner.invoke(cli, ["report", str(tmp / "walk36_real"), str(tmp / "walk_synthetic"), "-o", str(tmp / "rep")])
    assert r.exit_code == 0, r.output
    return tmp


def _metrics(tmp, run):
    return json.loads((tmp / run / "metrics.json").read_text())


def test_metrics_csv_is_numeric_and_equals_metrics_json(reports):
    df = pd.read_csv(reports / "rep" / "metrics.csv")
    for col in ("r2", "rmse_nm", "nrmse", "pearson_r"):
        assert df[col].dtype == np.float64, col
    assert df["n_frames"].dtype == np.int64
    assert len(df) == 4  # 2 runs x 1 trial x 2 DOFs
    for row in df.itertuples():
        m = _metrics(reports, row.run)["trials"][row.trial]["dofs"][row.dof]
        assert row.r2 == m["r2"] and row.rmse_nm == m["rmse"] and row.nrmse == m["nrmse"]
        assert row.pearson_r == m["pearson_r"] and row.n_frames == m["n_frames"]
    cohort = pd.read_csv(reports / "rep" / "cohort_metrics.csv")
    assert all(cohort[c].dtype == np.float64 for c in cohort.columns if c.endswith(("_mean", "_sd")))
    knee = cohort[cohort.dof == "knee_angle_r"].iloc[0]
    v = df[df.dof == "knee_angle_r"].r2.to_numpy()
    assert knee.r2_mean == pytest.approx(v.mean(), rel=1e-12) and knee.r2_sd == pytest.approx(v.std(ddof=1), rel=1e-12)


def test_pages_are_self_contained(reports):
    for page in ("walk36_real.html", "walk_synthetic.html", "cohort.html"):
        html = (reports / "rep" / page).read_text()
        # no external resource: every src is inline data, links only to sibling pages or anchors
        srcs = re.findall(r'\ssrc="([^"]*)"', html)
        assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
        assert all(h.startswith("#") or h.endswith(".html") for h in re.findall(r'\shref="([^"]*)"', html))
        for s in srcs[:3]:  # PNGs at >= 150 dpi (pHYs chunk, pixels per metre)
            png = base64.b64decode(s.split(",", 1)[1])
            i = png.index(b"pHYs")
            ppm = struct.unpack(">I", png[i + 4:i + 8])[0]
            assert ppm / 39.3701 >= 149.5


def _check_page(path, tmp):
    dom, problems = load(path, tmp)
    assert problems == [], problems
    assert 'data-ready="1"' in dom and 'data-broken-images="0"' in dom
    return dom


def test_browser_trial_page_has_every_figure_and_exact_numbers(reports, tmp_path):
    dom = _check_page(reports / "rep" / "walk36_real.html", tmp_path)
    figs = set(re.findall(r'data-fig="([^"]+)"', dom))
    a = "walk36_real-walk36"
    for fid in ("moments-time", "moments-cycles", "activations-knee_angle_r", "activations-ankle_angle_r",
                "forces", "fibre-lengths", "joint-stiffness", "mtu-stiffness"):
        assert f"{a}-{fid}" in figs, fid
    # the 12 s trial has two 6 s windows; the selector shows one at a time
    assert len(re.findall(rf'data-window-of="{a}-moments-time"', dom)) == 2
    m = _metrics(reports, "walk36_real")["trials"]["walk36"]["dofs"]
    cells = re.findall(r'data-key="walk36_real/walk36/([^/"]+)/([^"]+)" data-value="([^"]+)">([^<]*)<', dom)
    assert len(cells) == 2 * 5
    for dof, key, full, shown in cells:
        assert float(full) == m[dof][key]  # bit-exact
        digits = 0 if key == "n_frames" else (2 if key == "rmse" else 3)
        assert shown == (str(m[dof][key]) if key == "n_frames" else f"{m[dof][key]:.{digits}f}")
    assert "right knee flexion–extension (knee_angle_r)" in dom and "+ = dorsiflexion" in dom


def test_browser_cohort_page(reports, tmp_path):
    dom = _check_page(reports / "rep" / "cohort.html", tmp_path)
    assert {"cohort-r2", "cohort-cycles"} <= set(re.findall(r'data-fig="([^"]+)"', dom))
    cells = re.findall(r'data-key="([^/"]+)/([^/"]+)/([^/"]+)/([^"]+)" data-value="([^"]+)"', dom)
    assert len(cells) == 4 * 5
    for run, trial, dof, key, full in cells:
        want = _metrics(reports, run)["trials"][trial]["dofs"][dof][key]
        assert float(full) == want or (math.isnan(float(full)) and math.isnan(want))


def test_browser_check_detects_a_broken_page(tmp_path):
    bad = tmp_path / "broken.html"
    bad.write_text('<!DOCTYPE html><html><head><title>x</title></head><body><img src="missing.png">'
                   "<script>console.error('deliberate'); notAFunction();</script></body></html>")
    _, problems = load(bad, tmp_path / "b")
    kinds = {p["kind"] for p in problems}
    assert {"console.error", "exception", "resource"} <= kinds, problems
    assert any("notAFunction" in p["message"] for p in problems)


def _decomposition_h5(path, rng, n_units=4, fs=2048.0, seconds=5.0):
    """A decomposition.h5 in nmsctl's format (what `nmsctl decompose` writes), with Poisson-like trains."""
    import h5py

    n = int(fs * seconds)
    units, samples = [], []
    for u in range(n_units):
        isi = rng.normal(1 / (8 + 2 * u), 0.01, 200).clip(0.03)
        s = (np.cumsum(isi) * fs).astype(int)
        s = s[s < n]
        units.append(np.full(s.size, u))
        samples.append(s)
    layout = np.r_[-1, np.arange(64)].reshape(13, 5)  # 13 x 5 grid, one corner without an electrode
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "nmsctl decomposition 1"
        g = f.create_group("ta")
        g.attrs.update({"muscle": "tib_ant_r", "fs": fs, "n_samples": n, "start_sample": 0, "grid_layout": layout})
        g["discharge_unit"] = np.concatenate(units).astype(np.int32)
        g["discharge_sample"] = np.concatenate(samples).astype(np.int64)
        g["sil"] = rng.uniform(0.88, 0.98, n_units)
        g["pnr"] = rng.uniform(25, 35, n_units)
        g["mean_rate_hz"] = 8 + 2 * np.arange(n_units, dtype=float)
        g["n_discharges"] = np.array([s.size for s in samples])
        g["channels_used"] = np.arange(64)
        g["muap_templates"] = rng.normal(size=(n_units, 64, 40))


def test_browser_decomposition_and_calibration_sections(reports, tmp_path, rng):
    _decomposition_h5(tmp_path / "decomposition.h5", rng)
    cal = {"optimizer": "leastSquares", "seconds": 1.0, "steps": [{
        "name": "s1", "objective_start": 2.0, "objective": 0.5, "n_evaluations": 30,
        "history": [{"start": 0, "evaluations": k * 10, "objective": 2.0 / (k + 1)} for k in range(4)],
        "parameters": [{"parameter": "c1[tib_ant_r]", "start": -0.5, "value": -0.05, "lower": -0.95, "upper": -0.05,
                        "at_bound": True},
                       {"parameter": "c2[tib_ant_r]", "start": -0.5, "value": -0.4, "lower": -0.95, "upper": -0.05,
                        "at_bound": False}],
        "metrics_before": {}, "metrics_after": {}}]}
    (tmp_path / "calibration.json").write_text(json.dumps(cal))
    r = CliRunner().invoke(cli, ["report", str(reports / "walk_synthetic"), "--decomposition", str(tmp_path),
                                 "--calibration", str(tmp_path), "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    dom = _check_page(tmp_path / "rep" / "walk_synthetic.html", tmp_path / "b")
    figs = set(re.findall(r'data-fig="([^"]+)"', dom))
    assert {"decomposition-raster-ta", "decomposition-sil-ta", "decomposition-muap-ta",
            "decomposition-cst-force-ta-walk", "calibration-history-s1"} <= figs
    bound_rows = re.findall(r'<tr class="bound"><td class="l">([^<]+)</td>', dom)
    assert bound_rows == ["c1[tib_ant_r]"]


def test_cycle_starts_from_the_setup(reports, tmp_path):
    text = (REPO / "setups" / "example_walk36.xml").read_text().replace('"../', f'"{REPO}/').replace(">../models", f">{REPO}/models")
    text = text.replace("<resultsDirectory>../results/example_walk36</resultsDirectory>",
                        f"<resultsDirectory>{reports / 'walk36_real'}</resultsDirectory>")
    good = text.replace('<timeRange start="10" end="22"/>',
                        '<timeRange start="10" end="22"/>\n    <cycleStarts>10.5 11.6 12.75 13.9</cycleStarts>')
    (tmp_path / "good.xml").write_text(good)
    r = CliRunner().invoke(cli, ["report", str(tmp_path / "good.xml"), "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    html = (tmp_path / "rep" / "walk36_real.html").read_text()
    assert "cycles between the 4 given cycle start times inside the trial (3 cycles" in html
    (tmp_path / "bad.xml").write_text(good.replace("11.6", "11,6").replace("13.9", "12.0"))
    r = CliRunner().invoke(cli, ["report", str(tmp_path / "bad.xml"), "-o", str(tmp_path / "rep2")])
    assert r.exit_code == 2
    assert "'11,6' is not a number; use a point as the decimal separator ('11.6')" in r.output
    assert "must increase" in r.output and "bad.xml:" in r.output


@pytest.mark.parametrize("cal, element, expected", [
    ('{"steps": 5}', "steps", "is the number 5, expected an array"),
    ('[1, 2]', "(top level)", "is an array, expected an object"),
    ('{"steps": [{"parameters": [{"value": 1}]}]}', "steps[0].parameters[0].parameter", "is missing"),
    ('{"steps": [{"parameters": [{"parameter": "c1", "value": "0.3"}]}]}', "steps[0].parameters[0].value",
     "is the text '0.3', expected a number or null"),
    ('{"steps": [{"history": [{"objective": true}]}]}', "steps[0].history[0].objective", "is true/false, expected a number"),
    ('{"validation": {"leave_one_trial_out": {"a": 3}}}', "validation.leave_one_trial_out.a", "is the number 3, expected an object"),
    ('{"validation": {"band_coverage": {"a": {"knee": null}}}}', "validation.band_coverage.a.knee",
     "is null, expected a number"),
    ('{"validation": {"parameter_stability": {"unstable": ["a"], "parameters": [{"parameter": "a"}]}}}',
     "validation.parameter_stability.parameters[0].stable", "is missing"),
    ('{"bootstrap": {"level": "95 %", "replicates": []}}', "bootstrap.level", "is the text '95 %', expected a number"),
])
def test_malformed_calibration_json_is_exit_2_naming_the_member(reports, tmp_path, cal, element, expected):
    """A hand-edited or foreign calibration.json was an internal error (KeyError, TypeError) in the
    report; now exit 2 naming the file and the member, before any page is written."""
    (tmp_path / "calibration.json").write_text(cal)
    r = CliRunner().invoke(cli, ["report", str(reports / "walk_synthetic"), "--calibration", str(tmp_path),
                                 "-o", str(tmp_path / "rep")])
    assert r.exit_code == 2, r.output
    line = [ln for ln in r.output.splitlines() if ln.startswith("nmsctl: error:")]
    assert len(line) == 1 and f"{tmp_path / 'calibration.json'}: <{element}>: {expected}" in line[0], r.output
    assert not (tmp_path / "rep").exists()


def test_every_problem_of_a_calibration_json_at_once(reports, tmp_path):
    (tmp_path / "calibration.json").write_text('{"seconds": "1 s", "steps": [{"n_evaluations": 1.5}], '
                                               '"validation": []}')
    r = CliRunner().invoke(cli, ["report", str(reports / "walk_synthetic"), "--calibration", str(tmp_path),
                                 "-o", str(tmp_path / "rep")])
    assert r.exit_code == 2
    for element in ("seconds", "steps[0].n_evaluations", "validation"):
        assert f"<{element}>" in r.output, r.output
