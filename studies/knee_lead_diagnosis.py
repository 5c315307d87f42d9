"""Where the lead of the predicted knee moment on the recorded one comes from (issue 9).

    python studies/knee_lead_diagnosis.py        # about 1 min; needs ../shared/data

The default calibration's held-out knee moment leads the recorded one by 12-24 ms
(studies/knee_heldout_diagnosis.py). Three diagnostics, none of which is used by the tool itself:

1. **CEINMS 0.9's own outputs** (``ceinms09-reference``, three subjects, five trials): the time
   shift within +/-100 ms of CEINMS' predicted knee/ankle torque that best matches the recorded
   torque. A lead there too says the cause is shared by both implementations (data or the common
   muscle model), not nmsctl.
2. **Which input's timing**: nmsctl with CEINMS' uncalibrated subject (elastic and stiff tendon),
   knee and ankle R² with the MTU lengths delayed by 20 ms, with the moment arms and MTU lengths
   delayed, and with the excitations delayed (first frames repeated; the first 32 ms are left out
   of every R² alike). The excitations reach the force through activation only; the MTU lengths
   through the fibre length and, above all, the fibre velocity.
3. **Which term**: the same with a flat force-velocity curve and no damping, with no damping, and
   with the force-velocity curve's deviation from 1 halved. If the lead disappears without the
   velocity terms, it is the instantaneous force-velocity relation (fed by the MTU velocity) that
   makes the prediction early.
4. **Not the offline velocity passes**: the same model with the fibre length as a state,
   integrated by implicit Euler (at each frame the equilibrium with the fibre velocity
   ``(l_m - l_m,prev) / dt``, solved by Brent's method; a slow reference loop written here, not
   the tool's solver), against the tool's two offline passes (CEINMS' scheme). If the two agree,
   the lead is a property of the muscle model, not of how the velocity is estimated.
5. **Another subject, lab and curve set**: walk36/walk45 through the imported gait2392 model
   (Thelen 2003 curves, ``setups/gait_ceinms_rt_walk_gait2392_imported.xml``): the best delay of
   the predicted knee/ankle moment, and knee/ankle R² with a flat force-velocity curve and no
   damping.

Prints one JSON line per table.
"""
from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"
TRIALS = ["FastWalking", "FastWalking1", "CrossOvers1", "Running1", "SideStep1"]
DOFS = ["R_knee_fe", "R_ankle_fe"]


def _r2(pred, rec):
    return float(1.0 - np.sum((pred - rec) ** 2) / np.sum((rec - rec.mean()) ** 2))


def best_shift(pred, rec, max_shift):
    """(shift in frames, R²) of the best match of ``pred`` delayed by ``shift`` frames (negative:
    advanced) with ``rec`` on the overlapping frames.
    """
    best = (0, -np.inf)
    for s in range(-max_shift, max_shift + 1):
        p, r = (pred[:len(pred) - s], rec[s:]) if s >= 0 else (pred[-s:], rec[:len(rec) + s])
        v = _r2(p, r)
        if v > best[1]:
            best = (s, v)
    return best


def _delayed(a, s):
    """``a`` delayed by ``s`` rows, its first row repeated in front."""
    return a if s == 0 else np.concatenate([np.repeat(a[:1], s, axis=0), a[:-s]], axis=0)


def ceinms_lags() -> dict:
    import pandas as pd

    out = {}
    for subject in ("uncal", "ref2015", "cal"):
        for trial in TRIALS:
            tq = pd.read_csv(DATA / "ceinms09-reference" / f"out_{subject}" / trial / "Torques.sto",
                             sep="\t", skiprows=4).dropna(axis=1, how="all")
            row = {}
            for dof in DOFS:
                rec = pd.read_csv(DATA / "gait-ceinms-testdata" / trial / f"{dof}Torque.txt", sep="\t",
                                  skiprows=2)[dof].to_numpy()
                pred = tq[dof].to_numpy()
                n = min(len(rec), len(pred))
                dt = float(tq["time"].iloc[1] - tq["time"].iloc[0])
                s, r2 = best_shift(pred[:n], rec[:n], int(round(0.1 / dt)))
                row[dof] = {"r2": round(_r2(pred[:n], rec[:n]), 3), "best_delay_ms": round(1000 * s * dt, 1),
                            "r2_at_best_delay": round(r2, 3)}
            out[f"{subject}/{trial}"] = row
    return out


def input_timing_and_terms() -> dict:
    from nmsctl.calibration.calibrate import trial_inputs
    from nmsctl.pipeline import simulate
    from nmsctl.setup.calibrate_xml import read_calibration_setup
    from nmsctl.setup.model_xml import read_model

    setup = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_loto.xml",
                                   results_dir="/tmp/nmsctl-knee-lead")
    base = read_model(DATA / "gait-ceinms-testdata" / "config" / "subject.xml")
    no_damping = [replace(m, damping=0.0) for m in base.mtus]
    models = {
        "subject": base,
        "flat force-velocity, no damping": replace(base, mtus=no_damping, curves=dict(
            base.curves, forceVelocity=(np.array([-10.0, 0.0, 10.0]), np.ones(3)))),
        "no damping": replace(base, mtus=no_damping),
        "force-velocity deviation halved": base.with_force_velocity_scale(0.5),
    }
    out = {}
    for tendon in ("elastic", "stiff"):
        for label, model in models.items():
            cache: dict = {}
            sub = model.subset(DOFS)
            for trial in setup.trials:
                inp = trial_inputs(setup, trial, model, DOFS, cache)
                dt = float(inp.time[1] - inp.time[0])
                s = int(round(0.020 / dt))
                se = int(round(0.020 / float(inp.excitation_time[1] - inp.excitation_time[0])))
                skip = int(round(0.032 / dt))
                cases = {"as recorded": inp,
                         "MTU lengths +20 ms": replace(inp, mtu_length=_delayed(inp.mtu_length, s))}
                if label == "subject":
                    cases["MTU lengths and moment arms +20 ms"] = replace(
                        inp, mtu_length=_delayed(inp.mtu_length, s), moment_arms=_delayed(inp.moment_arms, s))
                    cases["excitations +20 ms"] = replace(inp, excitation=_delayed(inp.excitation, se))
                row = {}
                for case, vi in cases.items():
                    jm = simulate(vi, sub, tendon=tendon, activation_model=setup.activation)["joint_moments"]
                    row[case] = [round(_r2(jm[skip:, d], inp.recorded_moments[skip:, d]), 3) for d in range(2)]
                out[f"{tendon} | {label} | {trial.name}"] = row
    return out


def implicit_euler_forces(time, activation, mtu_length, params, curves, x_start):
    """MTU forces [N] with the normalised fibre length as a state: at every frame the elastic
    equilibrium with fibre velocity (x - x_prev) l0 / dt (implicit Euler), by Brent's method on
    the tool's bracket. ``x_start`` (m,) is the first frame's length (the static equilibrium).
    """
    from scipy.optimize import brentq

    n, m = activation.shape
    l0, lts = params["optimal_fibre_length"], params["tendon_slack_length"]
    h = l0 * np.sin(params["pennation_angle"])
    fiso = params["max_isometric_force"] * params["strength_coefficient"]
    fa, fp, fv, ft = (curves.active_force_length, curves.passive_force_length, curves.force_velocity,
                      curves.tendon_force_strain)
    force = np.empty((n, m))
    x_prev = np.array(x_start, dtype=float)
    for i in range(n):
        dt = time[i] - time[i - 1] if i else math.inf
        for j in range(m):
            a = activation[i, j]
            l0a = l0[j] * (params["percentage_change"][j] * (1.0 - a) + 1.0)

            def balance(x, i=i, j=j, a=a, l0a=l0a, dt=dt):
                lm = x * l0[j]
                w = math.sqrt(lm * lm - h[j] ** 2)
                vn = min(1.0, max(-1.0, (x - x_prev[j]) * l0[j] / dt / (l0a * params["max_contraction_velocity"][j])))
                fm = a * float(fa(lm / l0a)) * float(fv(vn)) + float(fp(x)) + params["damping"][j] * vn
                return fm * w / lm - float(ft((mtu_length[i, j] - w - lts[j]) / lts[j])), fm * w / lm

            lo, hi = max(0.2, 1.0001 * h[j] / l0[j]), 2.0
            if balance(lo)[0] * balance(hi)[0] > 0:  # no equilibrium: the stiff-tendon length
                x = math.sqrt(h[j] ** 2 + (mtu_length[i, j] - lts[j]) ** 2) / l0[j]
            else:
                x = brentq(lambda z: balance(z)[0], lo, hi, xtol=1e-12)
            force[i, j] = balance(x)[1] * fiso[j]
            x_prev[j] = x
    return force


def offline_vs_implicit() -> dict:
    from nmsctl.calibration.calibrate import trial_inputs
    from nmsctl.pipeline import curve_set, model_parameters, simulate
    from nmsctl.setup.calibrate_xml import read_calibration_setup
    from nmsctl.setup.model_xml import read_model

    setup = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_loto.xml",
                                   results_dir="/tmp/nmsctl-knee-lead")
    model = read_model(DATA / "gait-ceinms-testdata" / "config" / "subject.xml").subset(DOFS)
    cache: dict = {}
    out = {}
    for trial in setup.trials:
        inp = trial_inputs(setup, trial, model, DOFS, cache)
        res = simulate(inp, model, tendon="elastic", activation_model=setup.activation)
        force = implicit_euler_forces(inp.time, res["activation"], inp.mtu_length,
                                      model_parameters(model, inp.mtu_names), curve_set(model),
                                      np.asarray(res["norm_fibre_length"])[0])
        implicit = np.einsum("nm,nmd->nd", force, inp.moment_arms)
        skip = int(round(0.032 / float(inp.time[1] - inp.time[0])))
        rec = inp.recorded_moments
        out[trial.name] = {
            "two offline passes": [round(_r2(res["joint_moments"][skip:, d], rec[skip:, d]), 3) for d in range(2)],
            "implicit Euler": [round(_r2(implicit[skip:, d], rec[skip:, d]), 3) for d in range(2)]}
    return out


def walks() -> dict:
    from nmsctl.pipeline import curve_set, load_trial, simulate
    from nmsctl.setup.run_xml import read_run_setup

    setup = read_run_setup(REPO / "setups" / "gait_ceinms_rt_walk_gait2392_imported.xml",
                           results_dir="/tmp/nmsctl-knee-lead")
    model = setup.model
    v = np.linspace(-1.0, 1.0, 401)
    flat = replace(model, mtus=[replace(m, damping=0.0) for m in model.mtus],
                   curves=dict(model.curves, forceVelocity=(v, np.ones_like(v))))
    assert np.allclose(curve_set(flat).force_velocity(v), 1.0)
    out = {}
    for trial in setup.trials:
        row = {}
        for label, m in (("model", model), ("flat force-velocity, no damping", flat)):
            inp = load_trial(setup, trial, m)
            jm = simulate(inp, m, tendon=setup.tendon, activation_model=setup.activation)["joint_moments"]
            ok = np.all(np.isfinite(inp.recorded_moments), axis=1)
            dt = float(inp.time[1] - inp.time[0])
            row[label] = {}
            for d, dof in enumerate(inp.dof_names):
                p, r = jm[ok, d], inp.recorded_moments[ok, d]
                s, r2 = best_shift(p, r, int(round(0.1 / dt)))
                row[label][dof] = {"r2": round(_r2(p, r), 3), "best_delay_ms": round(1000 * s * dt, 1),
                                   "r2_at_best_delay": round(r2, 3)}
        out[trial.name] = row
    return out


def main() -> None:
    if not DATA.is_dir():
        sys.exit(f"{DATA} not found")
    print(json.dumps({"table": "CEINMS 0.9 predicted torque: best delay vs recorded (positive: prediction early)",
                      "rows": ceinms_lags()}))
    print(json.dumps({"table": "nmsctl, CEINMS' uncalibrated subject: [knee R², ankle R²] per input delay and model term",
                      "rows": input_timing_and_terms()}))
    print(json.dumps({"table": "uncalibrated subject, elastic: [knee R², ankle R²], offline passes vs implicit Euler",
                      "rows": offline_vs_implicit()}))
    print(json.dumps({"table": "walk36/walk45, imported gait2392 (Thelen curves), uncalibrated: R² and best delay",
                      "rows": walks()}))


if __name__ == "__main__":
    main()
