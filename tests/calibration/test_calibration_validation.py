"""Cross-validated calibration without real data: the structured Jacobian equals brute-force
finite differences, the evaluation budget is never exceeded, identifiability flags confounded
parameters, <validation>/<uncertainty> setups (errors first), and the CLI end to end with
leave-one-trial-out, held-out trials, bootstrap bands and `nmsctl run --model`."""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from cases import CAL_VALIDATION as CAL
from click.testing import CliRunner
from conftest import REPO
from minimal import write_minimal

from nmsctl.calibration.calibrate import identifiability
from nmsctl.calibration.objective import CalibrationProblem
from nmsctl.calibration.optimizers import least_squares_multistart
from nmsctl.calibration.parameters import ParameterSpace, ParameterSpec
from nmsctl.cli.main import cli
from nmsctl.pipeline import curve_set, load_trial
from nmsctl.setup.run_xml import read_run_setup

GROUPS = [["soleus_r", "med_gas_r", "lat_gas_r"], ["tib_ant_r", "per_tert_r"], ["per_brev_r", "per_long_r"]]


@pytest.fixture(scope="module")
def ankle():
    setup = read_run_setup(REPO / "setups" / "example_walk.xml")
    setup.trials[0].time_range = (1.0, 2.2)
    model = setup.model.subset(["ankle_angle_r"])
    return model, load_trial(setup, setup.trials[0], model)


def _problem(model, trial, specs, **kw):
    return CalibrationProblem(ParameterSpace(model, specs), [trial], ["ankle_angle_r"], curve_set(model), **kw)


SPECS = [ParameterSpec("c1", "single", -0.95, -0.05), ParameterSpec("shapeFactor", "single", -2.9, -0.1),
         ParameterSpec("tendonSlackLength", "single", 0.9, 1.1, mode="relative"),
         ParameterSpec("strengthCoefficient", "groups", 0.5, 2.0, groups=GROUPS)]


@pytest.mark.parametrize("tendon, prior", [("stiff", 0.0), ("elastic", 3.0)])
def test_structured_jacobian_equals_brute_force_differences(ankle, rng, tendon, prior):
    model, trial = ankle
    # fibre band narrow enough that the penalty is active and enters the Jacobian
    p = _problem(model, trial, SPECS, tendon=tendon, prior_weight=prior, fibre_band=(0.8, 1.1))
    k = p.space.size
    z = np.clip(p.space.start() + rng.uniform(-0.3, 0.3, k), 0, 1)
    z[0] = 1.0  # a parameter at its upper bound: backward step
    r0, J = p.jacobian(z, 1e-3)
    assert p.n_evaluations == k
    steps = np.where(z + 1e-3 <= 1, 1e-3, -1e-3)
    Z = np.repeat(z[None], k, axis=0)
    Z[np.arange(k), np.arange(k)] += steps
    R = p.residuals(Z)
    r = p.residuals(z[None])[0]
    J_ref = ((R - r[None]) / steps[:, None]).T
    np.testing.assert_allclose(r0, r, rtol=0, atol=1e-12)
    np.testing.assert_allclose(J, J_ref, rtol=1e-9, atol=1e-9 * np.abs(J_ref).max())
    assert np.abs(J_ref).max() > 0 and np.count_nonzero(J_ref[:-k if prior else None]) > 0


@pytest.mark.parametrize("budget", [1, 17, 40, 150])
def test_evaluation_budget_is_never_exceeded(ankle, budget):
    model, trial = ankle
    p = _problem(model, trial, SPECS)
    found = least_squares_multistart(p, p.space.start(), starts=2, seed=1, max_evaluations=budget)
    assert found.n_evaluations == p.n_evaluations <= budget
    # the search stops only when the next Jacobian (k evaluations) or point no longer fits
    assert budget - found.n_evaluations <= p.space.size
    assert np.isfinite(found.objective) or budget < 1


def test_identifiability_flags_parameters_the_data_cannot_separate(ankle):
    model, trial = ankle
    # strength and maximal isometric force scale every force identically: not separable;
    # soleus' activation shape is separable from them
    specs = [ParameterSpec("strengthCoefficient", "global", 0.5, 2.0),
             ParameterSpec("maxIsometricForce", "global", 0.5, 2.0, mode="relative"),
             ParameterSpec("shapeFactor", "groups", -2.9, -0.1, groups=[["soleus_r"]])]
    p = _problem(model, trial, specs)
    trial.recorded_moments = p.moments(p.space.start())[0] * 1.1 + 1.0  # something to fit
    rep = identifiability(p, np.full(p.space.size, 0.4))
    by = {q["parameter"]: q for q in rep["parameters"]}
    assert p.n_evaluations == 0  # not counted against the budget
    assert not by["strengthCoefficient"]["identifiable"] and not by["maxIsometricForce"]["identifiable"]
    assert abs(by["strengthCoefficient"]["correlation"]) > 0.99
    assert by["strengthCoefficient"]["most_correlated_with"] == "maxIsometricForce"
    assert by["shapeFactor[soleus_r]"]["identifiable"]
    assert rep["rank"] == 2 and set(rep["not_identifiable"]) == {"strengthCoefficient", "maxIsometricForce"}


def test_calibrate_cli_cross_validates_and_run_writes_bands(tmp_path):
    write_minimal(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL)
    r = CliRunner().invoke(cli, ["calibrate", str(tmp_path / "cal.xml")])
    assert r.exit_code == 0, r.output
    assert "leave-one-trial-out" in r.output and "held-out validation trials" in r.output
    assert "identifiability: rank" in r.output and "band coverage on held" in r.output
    report = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    v = report["validation"]
    assert set(v["leave_one_trial_out"]) == {"a", "b"} and set(v["validation_trials"]) == {"held"}
    assert [f["trials"] for f in v["folds"]] == [["b"], ["a"]]
    assert all(f["evaluations"] <= 120 for f in v["folds"])
    # each fold's calibrated values, and how much they move between folds
    labels = [p["parameter"] for p in report["steps"][0]["parameters"]]
    assert all(list(f["parameters"]) == labels for f in v["folds"])
    stab = v["parameter_stability"]
    assert [p["parameter"] for p in stab["parameters"]] == labels and stab["n_folds"] == 2
    for p in stab["parameters"]:
        vals = [f["parameters"][p["parameter"]] for f in v["folds"]]
        assert p["fold_min"] == min(vals) and p["fold_max"] == max(vals)
        assert p["jackknife_std_error"] == pytest.approx(abs(vals[0] - vals[1]) / 2)  # two folds
    assert "parameter stability over the 2 leave-one-trial-out folds" in r.output
    from nmsctl.check import check_json_shape
    from nmsctl.report.data import CALIBRATION_JSON

    assert check_json_shape(report, CALIBRATION_JSON) == []  # what the report reads has the shape it reads
    for per in (v["leave_one_trial_out"], v["validation_trials"]):
        for dofs in per.values():
            assert set(dofs) == {"knee"} and np.isfinite(dofs["knee"]["rmse"])
    assert 0.0 <= v["band_coverage"]["held"]["knee"] <= 1.0
    ident = report["steps"][0]["identifiability"]
    assert [p["parameter"] for p in ident["parameters"]] == [p["parameter"] for p in report["steps"][0]["parameters"]]
    assert all({"sensitivity", "correlation", "at_bound", "identifiable", "std_error"} <= set(p)
               for p in ident["parameters"])
    assert len(report["bootstrap"]["replicates"]) == 3
    assert (tmp_path / "cal" / "calibrated_model.xml.bootstrap.json").is_file()
    # the prediction band's residuals: out of bag, i.e. from the trials each replicate did not draw
    pred = report["bootstrap"]["prediction"]
    assert "each replicate on the trials it did not draw and on those it fitted" in pred["source"]
    drawn = [set(r["trials"]) for r in report["bootstrap"]["replicates"]]
    assert any(len(d) < 2 for d in drawn), drawn  # (seed 2 leaves a trial out somewhere)
    knee = pred["dofs"]["knee"]
    assert knee["frames_out_of_bag"] > 0 and knee["frames_in_sample"] > 0 and len(knee["quantiles"]) == 200 and knee["quantiles"] == sorted(knee["quantiles"])
    assert 0.0 <= v["prediction_band_coverage"]["held"]["knee"] <= 1.0
    assert v["prediction_band_coverage"]["held"]["knee"] >= v["band_coverage"]["held"]["knee"]
    assert "prediction band: knee" in r.output

    run = (tmp_path / "run.xml").read_text().replace("<model>model.xml</model>", "<model>cal/calibrated_model.xml</model>")
    (tmp_path / "run2.xml").write_text(run)
    r = CliRunner().invoke(cli, ["run", str(tmp_path / "run2.xml")])
    assert r.exit_code == 0, r.output
    assert "bands: 95 % over 3 calibration replicates" in r.output and "in band" in r.output
    with h5py.File(tmp_path / "out" / "results.h5") as h5:
        g = h5["t1"]
        for q in ("joint_moments", "force", "joint_stiffness"):
            lo, hi = g[f"{q}_lower"][()], g[f"{q}_upper"][()]
            assert lo.shape == g[q].shape and np.all(lo <= hi + 1e-9)
        assert np.any(g["joint_moments_upper"][()] - g["joint_moments_lower"][()] > 1e-6)
        assert g["joint_moments_lower"].attrs["unit"] == "N*m"
        plo, phi = g["joint_moments_prediction_lower"][()], g["joint_moments_prediction_upper"][()]
        assert plo.shape == g["joint_moments"].shape and np.all(plo <= phi)
        # wider than the parameter band (it adds the residuals' spread) on average
        assert np.mean(phi - plo) > np.mean(g["joint_moments_upper"][()] - g["joint_moments_lower"][()])
    assert "prediction band" in r.output
    assert (tmp_path / "out" / "t1" / "joint_moments_prediction_upper.sto").is_file()
    assert (tmp_path / "out" / "t1" / "joint_moments_lower.sto").is_file()
    assert (tmp_path / "out" / "t1" / "muscle_forces_upper.sto").is_file()

    # a model changed after calibration no longer matches its replicates: said, not ignored
    m = tmp_path / "cal" / "calibrated_model.xml"
    m.write_text(m.read_text().replace("<description>", "<description>edited "))
    m.write_bytes(m.read_bytes() + b"\n")
    r = CliRunner().invoke(cli, ["run", str(tmp_path / "run2.xml")])
    assert r.exit_code == 2 and "another version" in r.output, r.output


def test_fold_stability_is_the_jackknife_over_the_folds():
    """The jackknife standard error over leave-one-trial-out fold values, the last step's bounds,
    and the flag: a 95 % interval wider than half the bounds is 'not determined across trials'."""
    from types import SimpleNamespace

    from nmsctl.calibration.calibrate import JACKKNIFE_INTERVAL_LIMIT, fold_stability

    row = lambda name, v, lo, hi: {"parameter": name, "value": v, "lower": lo, "upper": hi}  # noqa: E731
    res = SimpleNamespace(steps=[SimpleNamespace(parameters=[row("a", 1.0, 0.0, 10.0), row("b", 0.5, 0.0, 1.0)]),
                                 SimpleNamespace(parameters=[row("b", 0.6, 0.4, 0.8)])])
    folds = [{"a": 1.0, "b": 0.5}, {"a": 1.2, "b": 0.7}, {"a": 0.8, "b": 0.45}, {"a": 1.1, "b": 0.62}]
    out = fold_stability(res, folds)
    by = {p["parameter"]: p for p in out["parameters"]}
    for name in "ab":
        v = np.array([f[name] for f in folds])
        se = np.sqrt(3 / 4 * np.sum((v - v.mean()) ** 2))
        assert by[name]["jackknife_std_error"] == pytest.approx(se)
        lo, hi = by[name]["lower"], by[name]["upper"]
        assert by[name]["stable"] == (2 * 1.96 * se <= JACKKNIFE_INTERVAL_LIMIT * (hi - lo))
        assert by[name]["fold_range_share"] == pytest.approx((v.max() - v.min()) / (hi - lo))
    assert (by["b"]["value"], by["b"]["lower"], by["b"]["upper"]) == (0.6, 0.4, 0.8)  # the last step's
    assert by["a"]["stable"] and not by["b"]["stable"] and out["unstable"] == ["b"] and out["n_folds"] == 4
    assert out["left_out"] == []
    # a parameter with fewer than two comparable fold values is listed as left out, not dropped silently
    out = fold_stability(res, [{"a": 1.0, "b": 0.5}, {"a": 1.2}, {"a": 0.9}])
    assert [p["parameter"] for p in out["parameters"]] == ["a"] and out["left_out"] == ["b"]


@pytest.mark.parametrize("edit, message", [
    (('<trial name="held">', '<trial name="a">'), "a validation trial has the name of a calibration trial"),
    (('<uncertainty bootstrap="3" seed="2"/>', '<uncertainty bootstrap="1"/>'), "at least 2 replicates"),
    (('<prior weight="0.5"/>', '<prior weight="-1"/>'), "weight=-1 must be >= 0"),
    (('<validation leaveOneTrialOut="true">', '<validation leaveOneTrialOut="maybe">'), "leaveOneTrialOut"),
])
def test_malformed_validation_setup_is_rejected_before_any_work(tmp_path, edit, message):
    write_minimal(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL.replace(*edit))
    r = CliRunner().invoke(cli, ["calibrate", str(tmp_path / "cal.xml")])
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output
    assert not (tmp_path / "cal").exists()


def test_leave_one_out_needs_two_trials(tmp_path):
    write_minimal(tmp_path)
    text = CAL
    start = text.index('  <trial name="b">')
    text = text[:start] + text[text.index("</trial>", start) + len("</trial>\n"):]
    (tmp_path / "cal.xml").write_text(text)
    r = CliRunner().invoke(cli, ["calibrate", str(tmp_path / "cal.xml")])
    assert r.exit_code == 2 and "leaveOneTrialOut needs at least two calibration trials" in r.output, r.output


def test_baseline_removal_subtracts_each_channels_floor(tmp_path, rng):
    from nmsctl.excitation import remove_baseline
    from nmsctl.setup.run_xml import read_run_setup as read

    x = np.column_stack([0.3 + 0.5 * rng.random(1000), 0.05 * rng.random(1000)])
    y = remove_baseline(x, 5)
    floor = np.percentile(x, 5, axis=0)
    above = x > floor
    np.testing.assert_allclose(y[above], (x - floor)[above])
    assert np.all(y[~above] == 0) and np.allclose((y == 0).mean(axis=0), 0.05, atol=0.002)
    with pytest.raises(ValueError, match="must be in"):
        remove_baseline(x, 50)
    # in a setup: applied to the trial's channels before mapping; a bad value is a setup error
    write_minimal(tmp_path)
    run = tmp_path / "run.xml"
    run.write_text(run.read_text().replace('type="envelope">', 'type="envelope" baselinePercentile="5">'))
    s = read(run)
    model = s.model
    inputs = load_trial(s, s.trials[0], model)
    s.trials[0].excitations.baseline_percentile = None
    raw = load_trial(s, s.trials[0], model)
    assert inputs.excitation.min() == pytest.approx(0.0, abs=1e-12) and raw.excitation.min() > 0.05
    run.write_text(run.read_text().replace('baselinePercentile="5"', 'baselinePercentile="60"'))
    r = CliRunner().invoke(cli, ["run", str(run), "--check"])
    assert r.exit_code == 2 and "baselinePercentile=60 must be in [0, 50)" in r.output, r.output


def test_model_values_outside_an_absolute_range_are_a_warning(tmp_path):
    """The start is clipped into an absolute range that excludes the model's values: said before
    the work, counted, and kept in calibration.json (it used to happen without a word)."""
    write_minimal(tmp_path)
    cal = CAL.replace('<absolute lo="0.3" hi="3"/>', '<absolute lo="1.5" hi="3"/>')  # strength is 1 in the model
    cal = cal.replace('<uncertainty bootstrap="3" seed="2"/>', "").replace('<validation leaveOneTrialOut="true">',
                                                                         '<validation leaveOneTrialOut="false">')
    (tmp_path / "cal.xml").write_text(cal)
    r = CliRunner().invoke(cli, ["calibrate", str(tmp_path / "cal.xml")])
    assert r.exit_code == 0, r.output
    line = next(x for x in r.output.splitlines() if "start values of the model lie outside" in x)
    assert "parameter strengthCoefficient: 2 of 2" in line and "[1.5, 3]" in line and "flexor 1" in line
    assert r.output.index(line) < r.output.index("wrote ")
    report = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert any("strengthCoefficient: 2 of 2" in w for w in report["warnings"])
    # inside the range: no such warning
    (tmp_path / "cal.xml").write_text(cal.replace('lo="1.5"', 'lo="0.5"'))
    r = CliRunner().invoke(cli, ["calibrate", str(tmp_path / "cal.xml")])
    assert r.exit_code == 0 and "lie outside" not in r.output, r.output


def test_trial_picks_are_the_bootstraps_draws():
    from nmsctl.calibration.uncertainty import trial_picks

    rng = np.random.default_rng(7)
    expected = [rng.integers(0, 4, 4) for _ in range(5)]
    assert all(np.array_equal(a, b) for a, b in zip(trial_picks(4, 5, 7), expected))


def test_prediction_band_is_the_quantile_range_of_prediction_plus_scaled_residual(rng):
    from nmsctl.calibration.uncertainty import (
        RESIDUAL_LEVELS,
        prediction_band,
        residual_quantiles,
        residual_scale,
        scale_floor,
    )

    preds = rng.normal(0.0, 1.0, (7, 50)) + np.linspace(-10, 10, 50)
    resid = rng.normal(0.0, 0.3, 5000)  # relative to |prediction| + floor
    q = np.asarray(residual_quantiles(np.concatenate([resid, [np.nan, np.inf]])))  # non-finite ignored
    assert q.size == RESIDUAL_LEVELS.size and np.all(np.diff(q) >= 0)
    floor = scale_floor(np.array([3.0, -4.0, np.nan]))
    assert floor == pytest.approx(np.sqrt(12.5))
    lo, hi = prediction_band(preds, q, 0.9, floor, chunk=16)  # blocks give the same as one pass
    scale = np.abs(preds) + floor
    np.testing.assert_array_equal(residual_scale(preds, floor), scale)
    brute = preds[:, None, :] + scale[:, None, :] * q[None, :, None]
    np.testing.assert_allclose(lo, np.quantile(brute.reshape(-1, 50), 0.05, axis=0))
    np.testing.assert_allclose(hi, np.quantile(brute.reshape(-1, 50), 0.95, axis=0))
    # frame by frame: the band of a window is the whole trial's band on those frames
    lo_w, hi_w = prediction_band(preds[:, 20:30], q, 0.9, floor)
    np.testing.assert_array_equal(lo_w, lo[20:30])
    np.testing.assert_array_equal(hi_w, hi[20:30])
    # replicates predicting about 0 (spread 0.01), floor 2: about the 90 % range of N(0, 0.6^2)
    near0 = np.zeros((400, 40)) + rng.normal(0.0, 0.01, (400, 1))
    lo, hi = prediction_band(near0, q, 0.9, 2.0)
    assert np.mean(hi - lo) == pytest.approx(2 * 1.645 * 0.6, rel=0.1)
    # and a frame predicting 10 N·m: the scale is 12, the band 6 times as wide
    lo, hi = prediction_band(near0 + 10.0, q, 0.9, 2.0)
    assert np.mean(hi - lo) == pytest.approx(6 * 2 * 1.645 * 0.6, rel=0.1)
    assert residual_quantiles([np.nan]) == []
    lo, hi = prediction_band(preds, [], 0.9, floor)
    assert np.all(np.isnan(lo)) and np.all(np.isnan(hi))


def test_weighted_residual_quantiles_blend_two_pools(rng):
    """Efron's .632 blend: weights make a pool count for its share whatever its size."""
    from nmsctl.calibration.uncertainty import RESIDUAL_LEVELS, residual_quantiles

    small = rng.normal(0.0, 1.0, 300)
    big = rng.normal(10.0, 1.0, 30000)
    w = np.concatenate([np.full(small.size, 0.5 / small.size), np.full(big.size, 0.5 / big.size)])
    q = np.asarray(residual_quantiles(np.concatenate([small, big]), w))
    assert q.size == RESIDUAL_LEVELS.size and np.all(np.diff(q) >= 0)
    # half the weight below ~5 although 99 % of the samples are near 10
    assert np.mean(q < 5.0) == pytest.approx(0.5, abs=0.01)
    equal = residual_quantiles(big, np.ones(big.size))
    np.testing.assert_allclose(equal, np.quantile(big, RESIDUAL_LEVELS), atol=0.01)


@pytest.mark.slow
def test_prediction_band_memory_is_bounded_whatever_the_replicate_count(rng):
    """The blocks bound the memory by values, not frames: 100 replicates x 200 residuals x 2,048
    frames was 330 MB per block (and as much again inside np.quantile); the result is the same."""
    import tracemalloc

    from nmsctl.calibration.uncertainty import prediction_band

    preds = rng.normal(0.0, 1.0, (100, 3000)) + np.sin(np.linspace(0, 20, 3000))
    q = np.sort(rng.normal(0.0, 0.2, 200))
    tracemalloc.start()
    try:
        lo, hi = prediction_band(preds, q, 0.95, 1.0)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 80e6, peak
    ref_lo, ref_hi = prediction_band(preds, q, 0.95, 1.0, chunk=2048)  # the former fixed blocks
    np.testing.assert_array_equal(lo, ref_lo)
    np.testing.assert_array_equal(hi, ref_hi)


def test_prediction_source_says_in_sample_when_no_replicate_left_anything_out(tmp_path):
    """Seed 6 draws both trials in both replicates: nothing is out of bag, so the residuals are
    the in-sample ones only; the sidecar said ".632 out-of-bag + .368 in-sample" all the same."""
    from nmsctl.calibration.uncertainty import bootstrap, trial_picks
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    assert all(set(p.tolist()) == {0, 1} for p in trial_picks(2, 2, 6))
    write_minimal(tmp_path)
    cal = CAL.replace('<uncertainty bootstrap="3" seed="2"/>', "")
    cal = cal[:cal.index("  <validation")] + cal[cal.index("</validation>\n") + len("</validation>\n"):]
    (tmp_path / "cal.xml").write_text(cal)
    out = bootstrap(read_calibration_setup(tmp_path / "cal.xml"), 2, seed=6, cache={})
    knee = out["prediction"]["dofs"]["knee"]
    assert knee["frames_out_of_bag"] == 0 and knee["frames_in_sample"] > 0
    assert knee["out_of_bag_weight"] == 0.0
    assert "out-of-bag" not in out["prediction"]["source"], out["prediction"]["source"]
    assert out["prediction"]["source"].startswith("in-sample residuals of the replicates")


def test_relative_residuals_without_a_scale_are_none_and_silent(rng):
    """A DOF without a positive finite floor (no recorded moment in the calibration trials) has no
    scale to express its error in: no residuals, and no numpy warnings on stderr."""
    import warnings

    from nmsctl.calibration.uncertainty import relative_residuals

    rec = rng.normal(0.0, 1.0, 50)
    rec[3] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for floor in (0.0, np.nan, -1.0, np.inf):
            assert relative_residuals(rec, np.zeros(50), floor).size == 0
        pred = np.linspace(-1.0, 3.0, 50)
        keep = np.arange(50) % 2 == 1
        r = relative_residuals(rec, pred, 2.0, keep)
        assert relative_residuals(rec, np.full(50, np.nan), 2.0).size == 0
    expected = ((rec - pred) / (np.abs(pred) + 2.0))[keep]
    np.testing.assert_array_equal(r, expected[np.isfinite(expected)])


def test_coverage_of_a_dof_without_recorded_frames_is_not_0(monkeypatch, rng):
    """A held-out trial without recorded moments for one DOF (its column absent from the file):
    the coverage was 0/1 = 0 % "of frames in the band" for that DOF; it is NaN in coverage() and
    left out of calibration.json's band_coverage / prediction_band_coverage (as the R² is)."""
    from types import SimpleNamespace

    import nmsctl.calibration.calibrate as cal
    import nmsctl.calibration.uncertainty as unc
    from nmsctl.calibration.uncertainty import coverage
    from nmsctl.cli.calibrate import _coverage

    rec = rng.normal(0.0, 1.0, (30, 2))
    rec[:, 1] = np.nan
    lo, hi = rec - 1.0, rec + 1.0
    cov = coverage(lo, hi, rec)
    assert cov[0] == 1.0 and np.isnan(cov[1])

    inputs = SimpleNamespace(dof_names=["knee", "hip"], recorded_moments=rec)
    band = {"joint_moments_lower": np.nan_to_num(lo), "joint_moments_upper": np.nan_to_num(hi),
            "joint_moments_prediction_lower": np.nan_to_num(lo), "joint_moments_prediction_upper": np.nan_to_num(hi)}
    monkeypatch.setattr(cal, "calibrated_dofs", lambda s: ["knee", "hip"])
    monkeypatch.setattr(cal, "trial_inputs", lambda *a, **k: inputs)
    monkeypatch.setattr(unc, "bands", lambda *a, **k: band)
    s = SimpleNamespace(validation_trials=[SimpleNamespace(name="held")], tendon="stiff", activation="exponential",
                        tolerance=1e-6)
    model = SimpleNamespace(subset=lambda dofs: None)
    out, pred = _coverage(s, model, {}, {})
    assert out == {"held": {"knee": 1.0}} and pred == {"held": {"knee": 1.0}}
    json.dumps(out, allow_nan=False)
    # no DOF with pooled residuals: bands() gives no prediction band, and there is no coverage
    for k in ("joint_moments_prediction_lower", "joint_moments_prediction_upper"):
        del band[k]
    assert _coverage(s, model, {}, {}) == ({"held": {"knee": 1.0}}, {"held": {}})


def test_residual_pools_are_thinned_evenly_and_deterministically(rng):
    """Long trials: a replicate keeps at most RESIDUALS_PER_REPLICATE residuals per pool and DOF,
    evenly spaced, so the pools' memory is bounded and the quantiles barely move."""
    from nmsctl.calibration.uncertainty import (
        RESIDUALS_PER_REPLICATE,
        residual_quantiles,
        thin_residuals,
    )

    small = rng.normal(0.0, 1.0, 500)
    np.testing.assert_array_equal(thin_residuals(small), small)
    long = np.sin(np.linspace(0, 200, 240_000)) + rng.normal(0.0, 0.1, 240_000)
    thin = thin_residuals(long)
    assert thin.size == RESIDUALS_PER_REPLICATE and thin[0] == long[0] and thin[-1] == long[-1]
    np.testing.assert_array_equal(thin, thin_residuals(long))
    np.testing.assert_allclose(residual_quantiles(thin), residual_quantiles(long), atol=0.02)


def test_fold_values_of_a_relative_step_after_an_earlier_step_are_in_the_full_fits_units(tmp_path):
    """A relative step's factor multiplies the model its step started from, which an earlier step
    calibrated differently in every fold: fold factors of 1.0 and 1.0 were reported as perfectly
    stable although the folds' tendon slack lengths differ by 20 %. Each fold's value is now the
    factor that takes the full calibration's start of that step to the fold's value."""
    from dataclasses import replace
    from types import SimpleNamespace

    from nmsctl.calibration.calibrate import fold_stability, fold_values
    from nmsctl.setup.model_xml import read_model

    write_minimal(tmp_path)
    base = read_model(tmp_path / "model.xml")

    def model(lts):  # the flexor's tendon slack length
        return replace(base, mtus=[replace(m, tendon_slack_length=lts) if m.name == "flexor" else m for m in base.mtus])

    def row(name, v, lo, hi, mode, mtus=("flexor",), label=None):
        return {"parameter": label or f"{name}[flexor]", "name": name, "mode": mode, "value": v, "lower": lo,
                "upper": hi, "mtus": list(mtus)}

    def result(f1, f2, c1=-0.5):  # step 1: relative 0.8-1.2 (and c1), step 2: relative 0.9-1.1 again
        return SimpleNamespace(model=model(0.2 * f1 * f2), steps=[
            SimpleNamespace(parameters=[row("tendonSlackLength", f1, 0.8, 1.2, "relative"),
                                        row("c1", c1, -0.9, -0.1, "absolute")]),
            SimpleNamespace(parameters=[row("tendonSlackLength", f2, 0.9, 1.1, "relative")])])

    full = result(1.1, 1.0)
    folds = [result(0.9, 1.0, -0.4), result(1.1, 1.0, -0.6), result(1.0, 1.05, -0.5)]
    values = [fold_values(full, f) for f in folds]
    # the full fit's start of step 2 is 0.22 m: the folds' 0.18, 0.22 and 0.21 m are these factors of it
    assert [v["tendonSlackLength[flexor]"] for v in values] == pytest.approx([0.18 / 0.22, 1.0, 0.21 / 0.22])
    assert [v["c1[flexor]"] for v in values] == [-0.4, -0.6, -0.5]  # absolute: as calibrated
    stab = {p["parameter"]: p for p in fold_stability(full, values)["parameters"]}
    v = np.array([0.18, 0.22, 0.21]) / 0.22
    assert stab["tendonSlackLength[flexor]"]["jackknife_std_error"] == pytest.approx(
        np.sqrt(2 / 3 * np.sum((v - v.mean()) ** 2)))
    assert not stab["tendonSlackLength[flexor]"]["stable"]  # ± 0.2 in [0.9, 1.1]
    # a single relative step (nothing calibrated the attribute before): the fold's own factor
    one = SimpleNamespace(model=model(0.2 * 1.1), steps=full.steps[:1])
    fold = SimpleNamespace(model=model(0.2 * 0.95), steps=[SimpleNamespace(parameters=[
        row("tendonSlackLength", 0.95, 0.8, 1.2, "relative")])])
    assert fold_values(one, fold) == {"tendonSlackLength[flexor]": 0.95}


def test_one_label_over_different_mtus_in_two_steps_is_two_parameters(tmp_path):
    """A global (or grouped) parameter has the same label in every step, whatever MTUs the step's
    DOFs span: a knee step's global c1 and an ankle step's were one parameter in the stability
    report, the knee's values silently replaced by the ankle's. Each is now its own parameter,
    named with its step; the same MTUs in two steps stay one parameter (the later step's)."""
    from types import SimpleNamespace

    from nmsctl.calibration.calibrate import fold_stability, fold_values
    from nmsctl.setup.model_xml import read_model

    write_minimal(tmp_path)
    model = read_model(tmp_path / "model.xml")

    def row(label, v, mtus):
        return {"parameter": label, "name": label, "mode": "absolute", "value": v, "lower": -1.0, "upper": 0.0,
                "mtus": mtus}

    def result(k, a, s):
        return SimpleNamespace(model=model, steps=[
            SimpleNamespace(name="knee", parameters=[row("c1", k, ["flexor"]), row("c2", s, ["flexor", "extensor"])]),
            SimpleNamespace(name="ankle", parameters=[row("c1", a, ["extensor"]), row("c2", s + 0.1, ["flexor", "extensor"])])])

    full = result(-0.5, -0.3, -0.4)
    folds = [result(-0.5, -0.3, -0.4), result(-0.9, -0.31, -0.5), result(-0.1, -0.29, -0.45)]
    values = [fold_values(full, f) for f in folds]
    assert values[1] == {"c1 (step knee)": -0.9, "c1 (step ankle)": -0.31, "c2": pytest.approx(-0.4)}
    stab = fold_stability(full, values)
    by = {p["parameter"]: p for p in stab["parameters"]}
    assert list(by) == ["c1 (step knee)", "c2", "c1 (step ankle)"]
    assert (by["c1 (step knee)"]["fold_min"], by["c1 (step knee)"]["fold_max"]) == (-0.9, -0.1)
    assert "c1 (step knee)" in stab["unstable"] and "c1 (step ankle)" not in stab["unstable"]
    assert by["c2"]["value"] == pytest.approx(-0.3)  # the later step's
