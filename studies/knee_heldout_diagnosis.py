"""Where the held-out knee error of the default calibration sits (issue 9): by phase of the
stance (the five CEINMS test trials are stance phases) and by muscle group.

    python studies/knee_heldout_diagnosis.py            # all five trials held out in turn (about 2-4 min)
    python studies/knee_heldout_diagnosis.py FastWalking CrossOvers1
    python studies/knee_heldout_diagnosis.py --tendon=stiff --prior=1   # the previous default
    python studies/knee_heldout_diagnosis.py --delays   # + held-out R² with 10/20/30 ms excitation delays added

For every held-out trial the default setup (``setups/calibrate_ceinms_testdata_loto.xml``) is
calibrated on the other trials (as its leave-one-trial-out does), then on the held-out trial:

* knee R², RMSE and mean error (predicted − recorded) over the trial and over each quarter of it;
* each muscle group's knee moment (mean over each quarter) for the recorded moment, the
  calibrated and the uncalibrated model;
* the fit: the same calibration's knee R² on its own calibration trials (a low fit means the
  model cannot represent the knee moment even where it is fitted);
* a diagnostic only: the time shift (within ±100 ms) of the predicted knee (and ankle) moment
  that best matches the recorded one, and the R² it gives (a timing error shows as a large gain);
* a diagnostic only (never used to choose anything): the non-negative least-squares scale per
  muscle group that would make the held-out knee moment best, ``recorded ≈ Σ_g s_g M_g``,
  ``s_g ≥ 0``, and the R² it would reach — an upper bound of what rescaling each group's force
  (strength) could do; a low bound says the force time courses, not their sizes, are wrong.

One JSON line per held-out trial.
"""
from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

REPO = Path(__file__).resolve().parents[1]
GROUPS = {
    "quadriceps (vasti)": ["vasint_r", "vaslat_r", "vasmed_r"],
    "rectus femoris": ["recfem_r"],
    "hamstrings": ["bicfemlh_r", "bicfemsh_r", "semimem_r", "semiten_r"],
    "gastrocnemii": ["gaslat_r", "gasmed_r"],
    "other (gra, sar, tfl)": ["gra_r", "sar_r", "tfl_r"],
}
KNEE = "R_knee_fe"


def _r2(pred, rec):
    return float(1.0 - np.sum((pred - rec) ** 2) / np.sum((rec - rec.mean()) ** 2))


def knee_contributions(setup, model, trial, cache):
    """Recorded knee moment and each group's predicted knee moment (frames × groups)."""
    from nmsctl.calibration.calibrate import trial_inputs
    from nmsctl.pipeline import simulate

    dofs = ["R_knee_fe", "R_ankle_fe"]
    inputs = trial_inputs(setup, trial, model, dofs, cache)
    out = simulate(inputs, model.subset(dofs), tendon=setup.tendon, activation_model=setup.activation,
                   tolerance=setup.tolerance)
    k = inputs.dof_names.index(KNEE)
    per_mtu = out["force"] * inputs.moment_arms[:, :, k]
    names = inputs.mtu_names
    groups = np.stack([per_mtu[:, [names.index(m) for m in ms if m in names]].sum(axis=1)
                       for ms in GROUPS.values()], axis=1)
    rest = per_mtu.sum(axis=1) - groups.sum(axis=1)
    assert np.allclose(rest, 0.0, atol=1e-6), "a knee-spanning MTU is in no group"
    a = inputs.dof_names.index("R_ankle_fe")
    knee_contributions.ankle = (inputs.recorded_moments[:, a], out["joint_moments"][:, a])
    return inputs.recorded_moments[:, k], out["joint_moments"][:, k], groups


def held_time(setup, model, trial, cache):
    from nmsctl.calibration.calibrate import trial_inputs

    return trial_inputs(setup, trial, model, ["R_knee_fe", "R_ankle_fe"], cache).time


def best_lag(pred, rec, max_shift):
    """Shift (frames; positive: the prediction is moved later) of ``pred`` that maximises R² over
    the overlapping frames, within ±``max_shift``; returns (shift, R², R² without the shift on
    the same recorded frames — the fair comparison, since a shift drops frames at one end).
    """
    best = (0, _r2(pred, rec), _r2(pred, rec))
    for s in range(-max_shift, max_shift + 1):
        p_, r_ = (pred[:len(pred) - s], rec[s:]) if s >= 0 else (pred[-s:], rec[:len(rec) + s])
        same = (pred[s:], rec[s:]) if s >= 0 else (pred[:len(pred) + s], rec[:len(rec) + s])
        r2 = _r2(p_, r_)
        if r2 > best[1]:
            best = (s, r2, _r2(*same))
    return best


def quarters(x):
    n = len(x)
    edges = np.linspace(0, n, 5).round().astype(int)
    return [x[edges[i]:edges[i + 1]] for i in range(4)]


def main() -> None:
    from nmsctl.calibration.calibrate import calibrate, score
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    setup = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_loto.xml",
                                   results_dir="/tmp/nmsctl-knee-diagnosis")
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    opt = {a[2:].split("=", 1)[0]: (a.split("=", 1) + [""])[1] for a in sys.argv[1:] if a.startswith("--")}
    setup = replace(setup, tendon=opt.get("tendon", setup.tendon))
    if "prior" in opt:
        for st in setup.steps:
            st.prior_weight = float(opt["prior"])
    held_names = args or [t.name for t in setup.trials]
    cache: dict = {}
    for held_name in held_names:
        held = next(t for t in setup.trials if t.name == held_name)
        rest = [t for t in setup.trials if t.name != held_name]
        fold = calibrate(replace(setup, trials=rest, validation_trials=[], leave_one_trial_out=False),
                         cache=cache, identify=False)
        rec, pred, groups = knee_contributions(setup, fold.model, held, cache)
        ankle_rec, ankle_pred = knee_contributions.ankle
        _, pred0, groups0 = knee_contributions(setup, setup.model, held, cache)
        fit = {}
        for t in rest:
            r_, p_, _ = knee_contributions(setup, fold.model, t, cache)
            fit[t.name] = round(_r2(p_, r_), 3)
        scale, _ = nnls(groups, rec)
        err = pred - rec
        dt = float(np.median(np.diff(held_time(setup, fold.model, held, cache))))
        lag, r2_lag, r2_nolag = best_lag(pred, rec, int(round(0.1 / dt)))
        a_lag, a_r2_lag, a_r2_nolag = best_lag(ankle_pred, ankle_rec, int(round(0.1 / dt)))
        line = {
            "held_out": held_name, "tendon": setup.tendon, "prior": setup.steps[0].prior_weight, "frames": len(rec),
            "knee_r2": round(_r2(pred, rec), 3), "knee_rmse": round(float(np.sqrt(np.mean(err ** 2))), 1),
            "knee_r2_uncalibrated": round(_r2(pred0, rec), 3),
            "mean_error": round(float(err.mean()), 1),
            "quarters": [{"rmse": round(float(np.sqrt(np.mean(e ** 2))), 1), "mean_error": round(float(e.mean()), 1),
                          "recorded_mean": round(float(r.mean()), 1), "predicted_mean": round(float(p.mean()), 1),
                          "share_of_squared_error": round(float(np.sum(e ** 2) / np.sum(err ** 2)), 3)}
                         for e, r, p in zip(quarters(err), quarters(rec), quarters(pred))],
            "group_mean_per_quarter_calibrated": {g: [round(float(q.mean()), 1) for q in quarters(groups[:, i])]
                                                  for i, g in enumerate(GROUPS)},
            "group_mean_per_quarter_uncalibrated": {g: [round(float(q.mean()), 1) for q in quarters(groups0[:, i])]
                                                    for i, g in enumerate(GROUPS)},
            "fit_knee_r2_on_calibration_trials": fit,
            "diagnostic_best_group_scale_on_held_out": {g: round(float(s), 2) for g, s in zip(GROUPS, scale)},
            "diagnostic_r2_with_those_scales": round(_r2(groups @ scale, rec), 3),
            "diagnostic_best_lag_ms": round(1000 * lag * dt, 1), "diagnostic_r2_at_best_lag": round(r2_lag, 3),
            "diagnostic_r2_same_frames_without_lag": round(r2_nolag, 3),
            "ankle_r2": round(_r2(ankle_pred, ankle_rec), 3),
            "diagnostic_ankle_best_lag_ms": round(1000 * a_lag * dt, 1),
            "diagnostic_ankle_r2_at_best_lag": round(a_r2_lag, 3),
            "diagnostic_ankle_r2_same_frames_without_lag": round(a_r2_nolag, 3),
        }
        if "delays" in opt:
            # diagnostic only: the fold's model with every MTU's excitation delayed, not refitted
            line["diagnostic_r2_with_excitation_delay_added"] = {}
            for d in (0.0, 0.01, 0.02, 0.03):
                m = replace(fold.model, mtus=[replace(u, em_delay=u.em_delay + d) for u in fold.model.mtus])
                sc = score(setup, m, [held], dofs=["R_knee_fe", "R_ankle_fe"], cache=cache)[held_name]
                line["diagnostic_r2_with_excitation_delay_added"][f"{1000 * d:.0f} ms"] = {
                    k: round(v["r2"], 3) for k, v in sc.items()}
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
