"""Coverage of the calibration bootstrap band on a held-out trial.

    python tools/bootstrap_coverage.py [N_REPLICATES]     # default 10

Calibrates with setups/calibrate_ceinms_testdata_loto.xml's steps and options on four of the
five CEINMS trials (FastWalking, CrossOvers1, Running1, SideStep1), bootstraps over those trials
(N replicate calibrations on resamples with replacement), and reports on the held-out
FastWalking1, per DOF: the fraction of frames whose recorded moment lies inside the 95 % band,
the band's mean width, and the RMSE of the main calibration (for scale). Prints one JSON line last.
"""
from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
HELD_OUT = "FastWalking1"


def main() -> None:
    from nmsctl.calibration.calibrate import trial_inputs, calibrate, calibrated_dofs
    from nmsctl.calibration.uncertainty import bands, bootstrap, coverage
    from nmsctl.pipeline import simulate
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    setup = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_loto.xml",
                                   results_dir="/tmp/nmsctl-bootstrap-coverage")
    held = next(t for t in setup.trials if t.name == HELD_OUT)
    setup = replace(setup, trials=[t for t in setup.trials if t.name != HELD_OUT], validation_trials=[held],
                    leave_one_trial_out=False)
    cache: dict = {}
    t0 = time.perf_counter()
    main_fit = calibrate(setup, cache=cache, identify=False)
    ensemble = bootstrap(setup, n, seed=0, cache=cache)
    dofs = calibrated_dofs(setup)
    inputs = trial_inputs(setup, held, main_fit.model, dofs, cache)
    model = main_fit.model.subset(dofs)
    b = bands(inputs, model, ensemble, tendon=setup.tendon, activation_model=setup.activation)
    pred = simulate(inputs, model, tendon=setup.tendon, activation_model=setup.activation)["joint_moments"]
    cols = [inputs.dof_names.index(d) for d in dofs]
    rec = inputs.recorded_moments[:, cols]
    lo, hi = b["joint_moments_lower"][:, cols], b["joint_moments_upper"][:, cols]
    cov = coverage(lo, hi, rec)
    inside_main = coverage(np.minimum(lo, pred[:, cols]), np.maximum(hi, pred[:, cols]), rec)
    out = {"held_out": HELD_OUT, "replicates": n, "method": ensemble["method"], "level": ensemble["level"],
           "seconds": round(time.perf_counter() - t0, 1), "load": os.getloadavg(),
           "replicate_trials": [r["trials"] for r in ensemble["replicates"]],
           "per_dof": {d: {"coverage": cov[k], "coverage_with_main_prediction": inside_main[k],
                           "mean_band_width_Nm": float(np.nanmean(hi[:, k] - lo[:, k])),
                           "rmse_main_Nm": float(np.sqrt(np.nanmean((pred[:, cols[k]] - rec[:, k]) ** 2)))}
                       for k, d in enumerate(dofs)}}
    for d, m in out["per_dof"].items():
        print(f"{HELD_OUT} {d:<11s} in band {100 * m['coverage']:5.1f} % of frames; mean width "
              f"{m['mean_band_width_Nm']:6.1f} N·m; RMSE of the calibrated model {m['rmse_main_Nm']:6.1f} N·m")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
