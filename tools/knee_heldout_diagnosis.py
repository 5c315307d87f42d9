"""Where the held-out knee error of the default calibration sits (issue 9): by phase of the
stance (the five CEINMS test trials are stance phases) and by muscle group.

    python tools/knee_heldout_diagnosis.py            # all five trials held out in turn (about 2-4 min)
    python tools/knee_heldout_diagnosis.py FastWalking CrossOvers1

For every held-out trial the default setup (``setups/calibrate_ceinms_testdata_loto.xml``) is
calibrated on the other trials (as its leave-one-trial-out does), then on the held-out trial:

* knee R², RMSE and mean error (predicted − recorded) over the trial and over each quarter of it;
* each muscle group's knee moment (mean over each quarter) for the recorded moment, the
  calibrated and the uncalibrated model;
* the fit: the same calibration's knee R² on its own calibration trials (a low fit means the
  model cannot represent the knee moment even where it is fitted);
* a diagnostic only (never used to choose anything): the least-squares scale per muscle group
  that would make the held-out knee moment best, i.e. ``recorded ≈ Σ_g s_g M_g`` — how far each
  group's force is from what the held-out trial needs.

One JSON line per held-out trial.
"""
from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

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
    return inputs.recorded_moments[:, k], out["joint_moments"][:, k], groups


def quarters(x):
    n = len(x)
    edges = np.linspace(0, n, 5).round().astype(int)
    return [x[edges[i]:edges[i + 1]] for i in range(4)]


def main() -> None:
    from nmsctl.calibration.calibrate import calibrate
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    setup = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_loto.xml",
                                   results_dir="/tmp/nmsctl-knee-diagnosis")
    held_names = sys.argv[1:] or [t.name for t in setup.trials]
    cache: dict = {}
    for held_name in held_names:
        held = next(t for t in setup.trials if t.name == held_name)
        rest = [t for t in setup.trials if t.name != held_name]
        fold = calibrate(replace(setup, trials=rest, validation_trials=[], leave_one_trial_out=False),
                         cache=cache, identify=False)
        rec, pred, groups = knee_contributions(setup, fold.model, held, cache)
        _, pred0, groups0 = knee_contributions(setup, setup.model, held, cache)
        fit = {}
        for t in rest:
            r_, p_, _ = knee_contributions(setup, fold.model, t, cache)
            fit[t.name] = round(_r2(p_, r_), 3)
        scale, *_ = np.linalg.lstsq(groups, rec, rcond=None)
        err = pred - rec
        line = {
            "held_out": held_name, "frames": len(rec),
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
        }
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
