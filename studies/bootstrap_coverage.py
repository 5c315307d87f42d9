"""Coverage of the calibration bootstrap band on a held-out trial, over trials or gait cycles.

    python studies/bootstrap_coverage.py [N_REPLICATES] [--case CASE] [--over trials|cycles]

N_REPLICATES defaults to 10. Cases:

``ceinms`` (default)
    setups/calibrate_ceinms_testdata_loto.xml's steps and options calibrated on four of the five
    CEINMS trials (FastWalking, CrossOvers1, Running1, SideStep1), held-out FastWalking1. These
    trials are single stance phases (0.3-0.7 s, MTU lengths and moment arms, no joint angles):
    ``--over cycles`` is refused (no trial has 2 complete cycles) and the refusal is printed.
``walk36``
    setups/calibrate_gait_ceinms_rt_walk36_walk45.xml's step and options calibrated on walk36
    (8-18 s, one trial), held-out walk45 (8-18 s): ``cycles`` resamples walk36's gait cycles,
    ``trials`` is multi-start only (one trial).
``walk36-halves``
    the same with walk36 cut into two calibration trials (8-13 s and 13-18 s), so that a trial
    bootstrap and a cycle bootstrap resample the same data.

Reports per DOF on the held-out trial: the fraction of frames whose recorded moment lies inside
the band (level 0.95) and inside the prediction band (the band plus the replicates' pooled
out-of-bag residuals), their mean widths, and the RMSE of the main calibration (for scale),
with the resampling recorded (trials drawn, cycle multiplicities). Prints one JSON line last.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CASES = {
    "ceinms": ("calibrate_ceinms_testdata_loto.xml", ["FastWalking", "CrossOvers1", "Running1", "SideStep1"],
               "FastWalking1"),
    "walk36": ("calibrate_gait_ceinms_rt_walk36_walk45.xml", ["walk36"], "walk45"),
    "walk36-halves": ("calibrate_gait_ceinms_rt_walk36_walk45.xml", [("walk36", 8.0, 13.0), ("walk36", 13.0, 18.0)],
                      "walk45"),
}


def _trials(setup, spec):
    by = {t.name: t for t in setup.trials}
    out = []
    for s in spec:
        if isinstance(s, str):
            out.append(by[s])
        else:
            name, a, b = s
            out.append(replace(by[name], name=f"{name}_{a:g}-{b:g}s", time_range=(a, b)))
    return out


def run_case(case: str, n: int, over: str) -> dict:
    """Calibrate, bootstrap and score one case; return the JSON record."""
    from nmsctl.calibration.calibrate import calibrate, calibrated_dofs, trial_inputs
    from nmsctl.calibration.uncertainty import bands, bootstrap, coverage
    from nmsctl.errors import SetupError
    from nmsctl.pipeline import simulate
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    file, calib, held_name = CASES[case]
    setup = read_calibration_setup(REPO / "setups" / file, results_dir="/tmp/nmsctl-bootstrap-coverage")
    held = next(t for t in setup.trials if t.name == held_name)
    setup = replace(setup, trials=_trials(setup, calib), validation_trials=[held], leave_one_trial_out=False,
                    uncertainty={"bootstrap": n, "seed": 0, "level": 0.95, "over": over, "cycle_starts": {}})
    cache: dict = {}
    rec = {"case": case, "setup": file, "calibration_trials": [t.name for t in setup.trials], "held_out": held_name,
           "replicates": n, "over": over, "load_before": os.getloadavg()}
    t0 = time.perf_counter()
    try:
        ensemble = bootstrap(setup, n, seed=0, cache=cache)
    except SetupError as e:
        rec["refused"] = str(e)
        return rec
    main_fit = calibrate(setup, cache=cache, identify=False)
    dofs = calibrated_dofs(setup)
    inputs = trial_inputs(setup, held, main_fit.model, dofs, cache)
    model = main_fit.model.subset(dofs)
    b = bands(inputs, model, ensemble, tendon=setup.tendon, activation_model=setup.activation,
              tolerance=setup.tolerance)
    pred = simulate(inputs, model, tendon=setup.tendon, activation_model=setup.activation,
                    tolerance=setup.tolerance)["joint_moments"]
    cols = [inputs.dof_names.index(d) for d in dofs]
    recm = inputs.recorded_moments[:, cols]
    lo, hi = b["joint_moments_lower"][:, cols], b["joint_moments_upper"][:, cols]
    cov = coverage(lo, hi, recm)
    plo, phi = b["joint_moments_prediction_lower"][:, cols], b["joint_moments_prediction_upper"][:, cols]
    pcov = coverage(plo, phi, recm)
    inside_main = coverage(np.minimum(lo, pred[:, cols]), np.maximum(hi, pred[:, cols]), recm)
    objs = [r["objective"] for r in ensemble["replicates"]]
    rec.update({"method": ensemble["method"], "level": ensemble["level"],
                "seconds": round(time.perf_counter() - t0, 1), "load_after": os.getloadavg(),
                "main_objective": main_fit.objective, "replicate_objectives": objs,
                "replicate_trials": [r["trials"] for r in ensemble["replicates"]],
                "replicate_multiplicities": [r.get("multiplicities") for r in ensemble["replicates"]],
                "cycles": {t: len(c["boundaries_s"]) for t, c in ensemble.get("cycles", {}).items()},
                "per_dof": {d: {"coverage": cov[k], "coverage_with_main_prediction": inside_main[k],
                                "mean_band_width_Nm": float(np.nanmean(hi[:, k] - lo[:, k])),
                                "prediction_band_coverage": pcov[k],
                                "mean_prediction_band_width_Nm": float(np.nanmean(phi[:, k] - plo[:, k])),
                                "pooled_residuals": {key: ensemble["prediction"]["dofs"][d][key]
                                                     for key in ("frames_out_of_bag", "frames_in_sample", "relative_rms_out_of_bag", "relative_rms_in_sample")},
                                "rmse_main_Nm": float(np.sqrt(np.nanmean((pred[:, cols[k]] - recm[:, k]) ** 2)))}
                            for k, d in enumerate(dofs)}})
    return rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", nargs="?", type=int, default=10)
    ap.add_argument("--case", choices=sorted(CASES), default="ceinms")
    ap.add_argument("--over", choices=["trials", "cycles"], default="trials")
    a = ap.parse_args()
    out = run_case(a.case, a.n, a.over)
    if "refused" in out:
        print(f"{a.case}: over={a.over} refused: {out['refused']}")
    else:
        for d, m in out["per_dof"].items():
            print(f"{a.case} over={a.over} {out['held_out']} {d:<14s} in band {100 * m['coverage']:5.1f} % of frames; "
                  f"mean width {m['mean_band_width_Nm']:6.1f} N·m; RMSE of the calibrated model "
                  f"{m['rmse_main_Nm']:6.1f} N·m | prediction band: {100 * m['prediction_band_coverage']:5.1f} %, "
                  f"mean width {m['mean_prediction_band_width_Nm']:6.1f} N·m (pooled residuals: "
                  f"RMS {m['pooled_residuals']['relative_rms_out_of_bag'] or float('nan'):.3f} out of bag, "
                  f"{m['pooled_residuals']['relative_rms_in_sample'] or float('nan'):.3f} in sample, of |predicted| + floor)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
