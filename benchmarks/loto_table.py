"""Leave-one-trial-out table: held-out R² and RMSE per trial and DOF for nmsctl's calibration,
the shipped 2015 calibrated subject (through nmsctl and through the CEINMS 0.9 binary) and
CEINMS 0.9's own calibration (on CrossOvers1, all four DOFs; ``ceinms09-reference``).

    python benchmarks/loto_table.py                 # CEINMS test data (five trials) and walk36<->walk45
    python benchmarks/loto_table.py --ceinms-only   # the five CEINMS trials only

nmsctl's column: each trial is predicted by a calibration on the other trials of the setup
(``setups/calibrate_ceinms_testdata_loto.xml``, ``setups/calibrate_gait_ceinms_rt_walk36_walk45.xml``).
Knee and ankle (the DOFs the default calibrates). The CEINMS 0.9 calibration saw CrossOvers1 only: its CrossOvers1 row is a fit, not a
prediction (marked ``*``). Prints markdown tables, then one JSON line with every figure and the
machine load. Needs ../shared/data.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"
REF = DATA / "ceinms09-reference"
WALKING = ("FastWalking", "FastWalking1", "CrossOvers1")


def ceinms_output_scores(folder: Path, trial: str, dofs) -> dict:
    """R² / RMSE of a CEINMS 0.9 ``Torques.sto`` against the recorded torques of the trial."""
    from nmsctl import metrics
    from nmsctl.io.sto import read_table

    pred = read_table(folder / trial / "Torques.sto")
    out = {}
    for d in dofs:
        rec = read_table(DATA / "gait-ceinms-testdata" / trial / f"{d}Torque.txt")
        y = np.interp(pred.time, rec.time, rec.data[:, 0], left=np.nan, right=np.nan)
        p = pred.data[:, pred.labels.index(d)]
        out.update(metrics.moment_metrics(pred.time, p[:, None], y[:, None], [d]))
    return out


def run_loto(setup_path: Path) -> tuple[dict, dict, float, object, dict]:
    from nmsctl.calibration.calibrate import CalibrationResult, validate
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    setup = read_calibration_setup(setup_path, results_dir="/tmp/nmsctl-loto-table")
    cache: dict = {}
    t0 = time.perf_counter()
    # the folds only: the final all-trial calibration is not needed for the table
    v = validate(setup, CalibrationResult(model=setup.model), cache=cache)
    return v["leave_one_trial_out"], v, time.perf_counter() - t0, setup, cache


def fmt(m: dict | None) -> str:
    return "—" if m is None else f"{m['r2']:6.3f} / {m['rmse']:5.1f}"


def main() -> None:
    from nmsctl.calibration.calibrate import score
    from nmsctl.setup.model_xml import read_model

    if not DATA.is_dir():
        sys.exit("needs ../shared/data")
    figures: dict = {"load_before": os.getloadavg()}
    loto, v, secs, setup, cache = run_loto(REPO / "setups" / "calibrate_ceinms_testdata_loto.xml")
    dofs = ["R_knee_fe", "R_ankle_fe"]
    shipped = score(setup, read_model(DATA / "gait-ceinms-testdata" / "config" / "subject_calibrated.xml"),
                    setup.trials, dofs, cache=cache)
    # the uncalibrated subject as CEINMS ships it (the setup's model has its force-velocity scale)
    uncal = score(setup, read_model(setup.model.path), setup.trials, dofs, cache=cache)
    cal09 = {t.name: ceinms_output_scores(REF / "out_cal", t.name, dofs) for t in setup.trials}
    ref09 = {t.name: ceinms_output_scores(REF / "out_ref2015", t.name, dofs) for t in setup.trials}
    print(f"CEINMS test data, leave-one-trial-out over {len(setup.trials)} trials ({secs:.0f} s): R² / RMSE (N·m)")
    print("| held-out trial | DOF | nmsctl LOTO | uncalibrated (nmsctl) | 2015 subject (nmsctl) | "
          "2015 subject (CEINMS 0.9) | CEINMS 0.9 calibration |")
    print("|---|---|---|---|---|---|---|")
    for t in setup.trials:
        for d in dofs:
            star = "*" if t.name == "CrossOvers1" else ""
            print(f"| {t.name} | {d} | {fmt(loto[t.name].get(d))} | {fmt(uncal[t.name].get(d))} | "
                  f"{fmt(shipped[t.name].get(d))} | {fmt(ref09[t.name].get(d))} | {fmt(cal09[t.name].get(d))}{star} |")
    summary = {}
    for name, table in (("nmsctl_loto", loto), ("uncalibrated", uncal), ("subject2015_nmsctl", shipped),
                        ("subject2015_ceinms09", ref09), ("ceinms09_calibration", cal09)):
        summary[name] = {d: {"walking_mean_r2": float(np.mean([table[w][d]["r2"] for w in WALKING])),
                             "all_mean_r2": float(np.mean([table[t.name][d]["r2"] for t in setup.trials]))}
                         for d in dofs}
    print("\nmean R² (walking-like = FastWalking, FastWalking1, CrossOvers1 | all five):")
    for name, s in summary.items():
        print(f"  {name:<22s} " + "  ".join(f"{d} {s[d]['walking_mean_r2']:6.3f} | {s[d]['all_mean_r2']:6.3f}"
                                           for d in dofs))
    below = [(t.name, d, round(loto[t.name][d]["r2"] - cal09[t.name][d]["r2"], 3))
             for t in setup.trials if t.name != "CrossOvers1" for d in dofs
             if loto[t.name][d]["r2"] < cal09[t.name][d]["r2"] - 0.05]
    print(f"held-out DOFs more than 0.05 below CEINMS 0.9's calibration: {below or 'none'}")
    figures.update({"ceinms_testdata": {"loto": loto, "uncalibrated": uncal, "subject2015_nmsctl": shipped,
                                        "subject2015_ceinms09": ref09, "ceinms09_calibration": cal09,
                                        "summary": summary, "below_ceinms09": below, "seconds": secs,
                                        "folds": v["folds"]}})
    if "--ceinms-only" not in sys.argv:
        loto_w, v_w, secs_w, setup_w, cache_w = run_loto(REPO / "setups" / "calibrate_gait_ceinms_rt_walk36_walk45.xml")
        wd = ["knee_angle_r", "ankle_angle_r"]
        uncal_w = score(setup_w, setup_w.model, setup_w.trials, wd, cache=cache_w)
        print(f"\ngait2392 imported model, walk36 <-> walk45 (8-18 s each; {secs_w:.0f} s): R² / RMSE (N·m)")
        print("| held-out trial | DOF | nmsctl (calibrated on the other walk) | uncalibrated imported model |")
        print("|---|---|---|---|")
        for t in setup_w.trials:
            for d in wd:
                print(f"| {t.name} | {d} | {fmt(loto_w[t.name].get(d))} | {fmt(uncal_w[t.name].get(d))} |")
        figures["walk36_walk45"] = {"loto": loto_w, "uncalibrated": uncal_w, "seconds": secs_w, "folds": v_w["folds"]}
    figures["load_after"] = os.getloadavg()
    print(json.dumps(figures, default=float))


if __name__ == "__main__":
    main()
