"""Where the plantar-flexor moment the imported gait2392 model predicts in swing on walk45 comes from.

    python studies/passive_moments_walk45.py [MODEL ...]

Default models: the uncalibrated import (models/gait2392_knee_ankle_r.xml) and, when present,
the walk36 calibration's result (results/calibrate_gait_ceinms_rt_walk36/...). For each: swing
frames of walk45 8-18 s (|recorded ankle moment| < 3 N·m), the mean predicted ankle moment there,
split into passive fibre force and active fibre force per MTU, the normalised fibre lengths, the
excitation floor (swing mean / stance maximum), and the swing moment after removing each
channel's floor (its 5th percentile over the trial) from the excitations. Prints one JSON line last.
"""
from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SETUP = REPO / "setups" / "gait_ceinms_rt_walk45_heldout.xml"
DEFAULT_MODELS = [REPO / "models" / "gait2392_knee_ankle_r.xml",
                  REPO / "results" / "calibrate_gait_ceinms_rt_walk36" / "gait2392_knee_ankle_r_calibrated.xml"]


def analyse(model_path: Path) -> dict:
    from nmsctl.pipeline import load_trial, simulate
    from nmsctl.setup.run_xml import read_run_setup

    s = read_run_setup(SETUP, model_path=model_path)
    s.trials[0].time_range = (8.0, 18.0)
    model = s.model.subset(s.dofs) if s.dofs else s.model
    inp = load_trial(s, s.trials[0], model)
    out = simulate(inp, model, tendon=s.tendon, activation_model=s.activation, tolerance=s.tolerance)
    a = inp.dof_names.index("ankle_angle_r")
    rec = inp.recorded_moments[:, a]
    swing = np.abs(rec) < 3.0
    arm = inp.moment_arms[:, :, a]
    cos = np.cos(out["pennation"])
    passive = out["passive_force"] * cos * arm
    active = out["active_force"] * cos * arm
    spans = [j for j in range(len(inp.mtu_names)) if np.abs(arm[:, j]).max() > 0]
    floor = np.percentile(inp.excitation, 5, axis=0)
    no_floor = replace(inp, excitation=np.clip(inp.excitation - floor[None], 0.0, None))
    out2 = simulate(no_floor, model, tendon=s.tendon, activation_model=s.activation, tolerance=s.tolerance)
    from nmsctl import metrics

    res = {
        "model": str(model_path.relative_to(REPO) if model_path.is_relative_to(REPO) else model_path),
        "swing_frames": int(swing.sum()), "frames": int(rec.size),
        "swing_recorded_mean": float(rec[swing].mean()),
        "swing_predicted_mean": float(out["joint_moments"][swing, a].mean()),
        "swing_predicted_min": float(out["joint_moments"][swing, a].min()),
        "swing_passive_mean": float(passive[swing].sum(axis=1).mean()),
        "swing_active_mean": float(active[swing].sum(axis=1).mean()),
        "per_mtu": {inp.mtu_names[j]: {
            "swing_passive_Nm": round(float(passive[swing, j].mean()), 2),
            "swing_active_Nm": round(float(active[swing, j].mean()), 2),
            "swing_norm_fibre_length_mean": round(float(out["norm_fibre_length"][swing, j].mean()), 3),
            "swing_norm_fibre_length_max": round(float(out["norm_fibre_length"][swing, j].max()), 3),
            "swing_excitation_mean": round(float(out["excitation"][swing, j].mean()), 3),
            "stance_excitation_max": round(float(out["excitation"][~swing, j].max()), 3),
            "tendon_slack_length": model.mtu(inp.mtu_names[j]).tendon_slack_length,
            "strength": model.mtu(inp.mtu_names[j]).strength_coefficient} for j in spans},
        "without_excitation_floor": {
            "swing_predicted_mean": float(out2["joint_moments"][swing, a].mean()),
            "r2": {d: float(metrics.r2(inp.recorded_moments[:, k], out2["joint_moments"][:, k]))
                   for k, d in enumerate(inp.dof_names)}},
        "r2": {d: float(metrics.r2(inp.recorded_moments[:, k], out["joint_moments"][:, k]))
               for k, d in enumerate(inp.dof_names)},
    }
    print(f"{res['model']}: walk45 8-18 s, {res['swing_frames']} swing frames: ankle moment recorded "
          f"{res['swing_recorded_mean']:.1f}, predicted {res['swing_predicted_mean']:.1f} N·m "
          f"(passive {res['swing_passive_mean']:.1f}, active {res['swing_active_mean']:.1f}); "
          f"without the excitation floor {res['without_excitation_floor']['swing_predicted_mean']:.1f} N·m")
    for name, m in res["per_mtu"].items():
        print(f"  {name:<10s} passive {m['swing_passive_Nm']:7.2f}  active {m['swing_active_Nm']:7.2f} N·m  "
              f"l/l0 {m['swing_norm_fibre_length_mean']:.2f} (max {m['swing_norm_fibre_length_max']:.2f})  "
              f"excitation swing {m['swing_excitation_mean']:.3f} / stance max {m['stance_excitation_max']:.3f}")
    print(f"  R² {res['r2']}; without the floor {res['without_excitation_floor']['r2']}")
    return res


def main() -> None:
    models = [Path(p).resolve() for p in sys.argv[1:]] or [p for p in DEFAULT_MODELS if p.is_file()]
    print(json.dumps({"walk45_swing": [analyse(m) for m in models]}))


if __name__ == "__main__":
    main()
