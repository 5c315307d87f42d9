"""Pure parts of the report: gait-cycle detection, DOF names, progress lines."""
from __future__ import annotations

import numpy as np
import pytest

from nmsctl.cli.progress import Progress, WarningTally
from nmsctl.cycles import detect_cycles, estimate_period, normalise_cycles
from nmsctl.report.names import dof_label, sign_note


def _knee_like(t, period, phase0, rng, flexion_sign=-1.0):
    """A knee-angle-like curve: swing flexion peak (~60 deg) and a small stance bump, plus noise."""
    ph = ((t - phase0) / period) % 1.0
    swing = 60 * np.exp(-((ph - 0.72) / 0.09) ** 2)
    stance = 15 * np.exp(-((ph - 0.15) / 0.07) ** 2)
    return flexion_sign * (5 + swing + stance) + rng.normal(0, 0.5, t.size)


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_cycles_found_at_a_constant_phase_whatever_the_sign(rng, sign):
    period, phase0 = 1.13, 0.37
    t = np.arange(0, 20, 0.01)
    c = detect_cycles(t, _knee_like(t, period, phase0, rng, sign))
    assert estimate_period(t, _knee_like(t, period, phase0, rng, sign)) == pytest.approx(period, abs=0.02)
    assert len(c) >= 15
    np.testing.assert_allclose(np.diff(c, axis=1).ravel(), period, atol=0.03)
    # every start at the same phase: the extension minimum after swing, before the stance bump
    phases = ((c[:, 0] - phase0) / period) % 1.0
    assert np.ptp(phases) < 0.05
    assert 0.85 < np.median(phases) or np.median(phases) < 0.1


def test_no_cycles_in_a_non_periodic_signal(rng):
    t = np.arange(0, 10, 0.01)
    assert detect_cycles(t, np.cumsum(rng.normal(size=t.size)) * 0 + np.linspace(0, 1, t.size)).shape == (0, 2)


def test_normalise_cycles_resamples_each_cycle():
    t = np.linspace(0, 4, 401)
    y = np.column_stack([t, 2 * t])
    out = normalise_cycles(t, y, np.array([[0.0, 1.0], [2.0, 4.0]]), n_points=11)
    assert out.shape == (2, 11, 2)
    np.testing.assert_allclose(out[1, :, 0], np.linspace(2, 4, 11))
    np.testing.assert_allclose(out[0, :, 1], np.linspace(0, 2, 11))


def test_dof_labels_and_signs():
    assert dof_label("knee_angle_r") == "right knee flexion–extension (knee_angle_r)"
    assert dof_label("R_hip_aa") == "right hip adduction–abduction (R_hip_aa)"
    assert sign_note("ankle_angle_l") == "+ = dorsiflexion"
    assert dof_label("wrist_flex") == "wrist flex (wrist_flex)" and sign_note("wrist_flex").startswith("+")


def test_progress_plain_lines_without_a_terminal(capsys):
    with Progress(None, total=3, desc="batch", unit="setup", bar=False) as p:
        p.advance("a ok")
        p.detail("hidden without -v")
        p.advance("b FAILED")
    err = capsys.readouterr().err.splitlines()
    assert err == ["batch [1/3] a ok", "batch [2/3] b FAILED"]


def test_progress_bar_on_request(capsys):
    pytest.importorskip("tqdm")
    with Progress(None, total=2, desc="batch", bar=True) as p:
        p.advance("done one")
        p.advance()
    err = capsys.readouterr().err
    assert "done one" in err and "2/2" in err


def test_warning_tally_counts_repeats():
    w = WarningTally()
    for m in ["clamped", "clamped", "no root", "clamped"]:
        w.add(m)
    assert w.lines() == ["warning: clamped (× 3)", "warning: no root"]


def test_calibration_section_shows_cross_validation_identifiability_and_bootstrap():
    """The report renders calibration.json's validation, identifiability and bootstrap, not raw JSON."""
    from nmsctl.report.build import calibration_section

    cal = {"optimizer": "leastSquares", "seconds": 2.0, "steps": [{
        "name": "s", "objective_start": 1.5, "objective": 0.4, "n_evaluations": 100, "parameters": [],
        "identifiability": {"rank": 3, "n_parameters": 4, "condition_number": 1e6, "sensitivity_limit": 1e-3,
                            "correlation_limit": 0.95, "parameters": [
                                {"parameter": "c1[a]", "identifiable": False, "sensitivity": 0.5,
                                 "most_correlated_with": "c2[a]", "correlation": 0.99},
                                {"parameter": "c2[b]", "identifiable": True, "sensitivity": 1.0}]}}],
        "validation": {"leave_one_trial_out": {"T1": {"knee_angle_r": {"r2": 0.61, "rmse": 5.25}}},
                       "leave_one_trial_out_mean": {"knee_angle_r": {"r2": 0.61, "rmse": 5.25, "n_trials": 1}},
                       "band_coverage": {"T1": {"knee_angle_r": 0.286}}},
        "bootstrap": {"replicates": [{}, {}, {}], "method": "trials", "level": 0.95}}
    _, _, html = calibration_section(cal)
    assert 'data-kind="leave_one_trial_out"' in html and "0.610" in html and "5.25" in html
    assert "rank 3 of 4" in html and "c1[a]" in html and "c2[b]" not in html
    assert "28.6 %" in html and "3 bootstrap replicate" in html
    assert "no cross-validation" not in html


def test_trial_section_shades_the_bootstrap_band(rng):
    """A run of a calibration with bootstrap replicates: the moment figures shade its band (time
    view), draw its cycle means (cycle view), and the title gives the measured coverage."""
    from pathlib import Path

    from nmsctl.report import figures as F
    from nmsctl.report.build import trial_sections
    from nmsctl.report.data import RunData

    t = np.arange(0, 8, 0.01)
    knee = np.radians(_knee_like(t, 1.1, 0.2, rng))
    pred = np.stack([np.sin(2 * np.pi * t / 1.1), np.cos(2 * np.pi * t / 1.1)], axis=1) * 20
    trial = {"time": t, "dofs": ["knee_angle_r", "ankle_angle_r"], "mtus": ["m1"], "joint_moments": pred,
             "recorded_moments": pred + rng.normal(0, 2, pred.shape), "joint_angles": np.stack([knee, knee], 1),
             "joint_moments_lower": pred - 3.0, "joint_moments_upper": pred + 3.0}
    m = {"r2": 0.9, "rmse": 2.0, "nrmse": 0.05, "pearson_r": 0.95, "n_frames": t.size, "band_coverage": 0.864}
    run = RunData(name="r", path=Path("."), trials={"T": trial}, provenance={},
                  metrics={"trials": {"T": {"dofs": {"knee_angle_r": m, "ankle_angle_r": m}}}})
    html = trial_sections(run, "T", trial)[0][2]
    assert "bootstrap band" in html and "not a prediction interval" in html
    fig = F.moments_time(t, pred, trial["recorded_moments"], trial["dofs"], run.metrics["trials"]["T"]["dofs"],
                         (0.0, 4.0), band=(trial["joint_moments_lower"], trial["joint_moments_upper"]))
    ax = fig.axes[0]
    assert "86 % of frames in the band" in ax.get_title(loc="left")
    shaded = [c for c in ax.collections if c.get_label() == "bootstrap band"]
    assert len(shaded) == 1
    lo, hi = shaded[0].get_paths()[0].vertices[:, 1].min(), shaded[0].get_paths()[0].vertices[:, 1].max()
    sel = t <= 4.0
    assert lo == pytest.approx(pred[sel, 0].min() - 3.0) and hi == pytest.approx(pred[sel, 0].max() + 3.0)
    del trial["joint_moments_lower"]
    assert "bootstrap band" not in trial_sections(run, "T", trial)[0][2]


def test_trial_section_draws_the_prediction_band(rng):
    """The prediction band (bootstrap + pooled residuals): dashed edges, said under the figure, its
    coverage in the title; a DOF without residuals (NaN band) draws nothing for it."""
    from pathlib import Path

    from nmsctl.report import figures as F
    from nmsctl.report.build import trial_sections
    from nmsctl.report.data import RunData

    t = np.arange(0, 4, 0.01)
    pred = np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)], axis=1) * 20
    plo, phi = pred - 9.0, pred + 9.0
    plo[:, 1] = phi[:, 1] = np.nan
    trial = {"time": t, "dofs": ["knee_angle_r", "ankle_angle_r"], "mtus": ["m1"], "joint_moments": pred,
             "recorded_moments": pred + rng.normal(0, 2, pred.shape),
             "joint_moments_lower": pred - 3.0, "joint_moments_upper": pred + 3.0,
             "joint_moments_prediction_lower": plo, "joint_moments_prediction_upper": phi}
    m = {"r2": 0.9, "rmse": 2.0, "nrmse": 0.05, "pearson_r": 0.95, "n_frames": t.size, "band_coverage": 0.5,
         "prediction_band_coverage": 0.93}
    run = RunData(name="r", path=Path("."), trials={"T": trial}, provenance={},
                  metrics={"trials": {"T": {"dofs": {"knee_angle_r": m, "ankle_angle_r": m}}}})
    assert "Dashed: the prediction band" in trial_sections(run, "T", trial)[0][2]
    fig = F.moments_time(t, pred, trial["recorded_moments"], trial["dofs"], run.metrics["trials"]["T"]["dofs"],
                         (0.0, 4.0), band=(pred - 3.0, pred + 3.0), prediction_band=(plo, phi))
    knee, ankle = fig.axes
    assert "93 % in the prediction band" in knee.get_title(loc="left")
    dashed = [ln for ln in knee.lines if ln.get_linestyle() == "--"]
    assert len(dashed) == 2 and np.allclose(dashed[1].get_ydata(), phi[:, 0])
    assert not [ln for ln in ankle.lines if ln.get_linestyle() == "--"]
    del trial["joint_moments_prediction_upper"]
    assert "Dashed: the prediction band" not in trial_sections(run, "T", trial)[0][2]


def test_given_cycle_starts_outside_the_trial_are_said_to_be_ignored():
    from nmsctl.cycles import find_cycles

    t = np.arange(0, 5, 0.01)
    cycles, how = find_cycles(t, None, ["knee"], [1, 2.5, 4, 100])
    assert cycles.tolist() == [[1, 2.5], [2.5, 4]]
    assert how == "cycles between the 3 given cycle start times inside the trial (1 outside it ignored)"


def test_calibration_section_counts_what_the_bootstrap_resampled():
    """The uncertainty part says how many cycles per trial (cycle bootstrap), or which trials the
    replicates drew (trial bootstrap)."""
    from nmsctl.report.build import calibration_section

    base = {"optimizer": "leastSquares", "seconds": 1.0, "steps": []}
    cyc = dict(base, bootstrap={"method": "cycles", "over": "cycles", "level": 0.9, "replicates": [{}, {}],
                                "cycles": {"walk36": {"boundaries_s": [[8.0, 9.1], [9.1, 10.2], [10.2, 11.3]],
                                                      "how": "knee angle maxima", "frames_in_cycles": 330,
                                                      "frames_outside_cycles_weight_1": 70}}})
    html = calibration_section(cyc)[2]
    assert 'class="bootstrap-units"' in html
    row = html.split("<td class=\"l\">walk36</td>")[1].split("</tr>")[0]
    assert "<td>3</td>" in row and "knee angle maxima" in row and "<td>330</td>" in row and "<td>70</td>" in row
    tri = dict(base, bootstrap={"method": "trials", "over": "trials", "level": 0.95,
                                "replicates": [{"trials": ["A", "A", "B"]}, {"trials": ["B", "C", "C"]}]})
    html = calibration_section(tri)[2]
    assert "over the 2 replicates" in html and "A 2, B 2, C 2" in html


def test_calibration_section_states_the_force_velocity_scale():
    from nmsctl.report.build import calibration_section

    base = {"optimizer": "leastSquares", "seconds": 1.0, "steps": []}
    assert "forceVelocityScale" not in calibration_section(base)[2]
    assert "forceVelocityScale" not in calibration_section(dict(base, force_velocity_scale=1.0))[2]
    html = calibration_section(dict(base, force_velocity_scale=0.5))[2]
    assert "1 + 0.500 (fv − 1)" in html and "&lt;forceVelocityScale&gt;" in html
    # a model scaled already (0.5) scaled again by the setup's 0.5 carries 1 + 0.25 (fv - 1): the
    # note said the model carries the setup's 0.5
    html = calibration_section(dict(base, force_velocity_scale=0.5, model_force_velocity_scale=0.25))[2]
    assert "1 + 0.250 (fv − 1)" in html and "0.500 in the setup" in html, html


def test_trial_section_prediction_band_note_only_when_drawn(rng):
    """The prediction band's note said "the data it did not see" (the residuals are a .632 blend
    of out-of-bag and in-sample ones, or in-sample only) and was printed when the band was NaN
    for every DOF (nothing dashed): it now names both pools and needs a drawn band."""
    from pathlib import Path

    from nmsctl.report import figures as F
    from nmsctl.report.build import trial_sections
    from nmsctl.report.data import RunData

    t = np.arange(0, 8, 0.01)
    knee = np.radians(_knee_like(t, 1.1, 0.2, rng))
    pred = np.stack([np.sin(2 * np.pi * t / 1.1), np.cos(2 * np.pi * t / 1.1)], axis=1) * 20
    nan = np.full_like(pred, np.nan)
    trial = {"time": t, "dofs": ["knee_angle_r", "ankle_angle_r"], "mtus": ["m1"], "joint_moments": pred,
             "recorded_moments": pred + rng.normal(0, 2, pred.shape), "joint_angles": np.stack([knee, knee], 1),
             "joint_moments_prediction_lower": nan, "joint_moments_prediction_upper": nan}
    m = {"r2": 0.9, "rmse": 2.0, "nrmse": 0.05, "pearson_r": 0.95, "n_frames": t.size}
    run = RunData(name="r", path=Path("."), trials={"T": trial}, provenance={},
                  metrics={"trials": {"T": {"dofs": {"knee_angle_r": m, "ankle_angle_r": m}}}})
    assert "prediction band" not in trial_sections(run, "T", trial)[0][2]
    lo, hi = nan.copy(), nan.copy()
    lo[:, 0], hi[:, 0] = pred[:, 0] - 5.0, pred[:, 0] + 5.0
    trial["joint_moments_prediction_lower"], trial["joint_moments_prediction_upper"] = lo, hi
    html = trial_sections(run, "T", trial)[0][2]
    assert "prediction band" in html and "did not see" not in html and "fitted" in html
    fig = F.moments_time(t, pred, trial["recorded_moments"], trial["dofs"], run.metrics["trials"]["T"]["dofs"],
                         (0.0, 4.0), prediction_band=(lo, hi))
    dashed = [[ln for ln in ax.get_lines() if ln.get_linestyle() == "--"] for ax in fig.axes]
    assert len(dashed[0]) == 2 and dashed[1] == []


def test_objective_history_figure_leaves_out_what_a_log_axis_cannot_draw():
    """Objective histories with zero, negative, non-finite or near-1e308 values (a degenerate
    calibration) drew with numpy/matplotlib overflow warnings; such points are left out and
    counted on the figure."""
    import warnings

    from nmsctl.report import figures as F
    history = [{"stage": "fit", "start": 0, "evaluations": k, "objective": v}
               for k, v in enumerate([1e308, 0.0, -1.0, float("nan"), float("inf"), 5.0, 4.0])]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = F.objective_history(history)
        F.to_data_uri(fig)
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert texts == ["5 value(s) not drawn (not finite, <= 0 or >= 1e200)"]
    np.testing.assert_array_equal(fig.axes[0].lines[0].get_ydata(), [5.0, 4.0])


@pytest.mark.parametrize("evaluations", [1.7e308, -1.7e308])
def test_objective_history_figure_leaves_out_evaluation_counts_an_axis_cannot_draw(evaluations):
    """calibration.json takes any number as an evaluation count; one near the largest double (a
    damaged file) made matplotlib's tick arithmetic fail (ValueError: arange: cannot compute
    length), an internal error of `nmsctl report`. Such points are left out and counted."""
    import warnings

    from nmsctl.report import figures as F
    history = [{"stage": "fit", "start": 0, "evaluations": k, "objective": v}
               for k, v in [(1, 3.0), (evaluations, 2.0), (10, 1.0)]]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = F.objective_history(history)
        F.to_data_uri(fig)
    assert [t.get_text() for t in fig.axes[0].texts] == ["1 value(s) not drawn (not finite, <= 0 or >= 1e200)"]
    np.testing.assert_array_equal(fig.axes[0].lines[0].get_xdata(), [1, 10])


def test_objective_history_figure_draws_wide_ranges_without_overflow():
    """Drawable objectives were those below 1e300, but matplotlib's log tick locator overflows for
    values above about 1e200 (1e270 next to 1.0 drew with a RuntimeWarning, 1e299 next to a
    subnormal with the axis fallen back to 1..10, the points out of view). The bound is 1e200:
    above it left out and counted, below it drawn in view from a subnormal up."""
    import warnings

    from nmsctl.report import figures as F
    history = [{"stage": "fit", "start": 0, "evaluations": k, "objective": v}
               for k, v in enumerate([5e-324, 1.0, 1e270, 9e199])]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = F.objective_history(history)
        F.to_data_uri(fig)
    assert [t.get_text() for t in fig.axes[0].texts] == ["1 value(s) not drawn (not finite, <= 0 or >= 1e200)"]
    np.testing.assert_array_equal(fig.axes[0].lines[0].get_ydata(), [5e-324, 1.0, 9e199])
    lo, hi = fig.axes[0].get_ylim()
    assert lo <= 5e-324 and 9e199 <= hi < np.inf
