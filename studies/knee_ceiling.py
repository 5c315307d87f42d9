"""How well can the model represent and transfer the walking knee moment at all? (issue 9).

    python studies/knee_ceiling.py          # about 20-40 s on 2 cores

The held-out walking knee R² of the default calibration stays near 0.55 (target 0.7). This tool
separates the two explanations — the model cannot *represent* the walking knee moment, or what
it learns does not *transfer* between trials — on CEINMS' two fast walks and the cross-over, for
three parameter sets built on ``setups/calibrate_ceinms_testdata_loto.xml`` (its trials, tendon,
force–velocity scale, curves and bands unchanged):

* ``default``: the shipped step (prior weight 10);
* ``no_prior``: the same with prior weight 0 (fit only);
* ``free``: prior 0, strength per MTU instead of per group, plus a per-MTU electromechanical delay
  (0–0.08 s) and optimal fibre length (relative 0.85–1.15): more freedom than any default tried.

For each it prints one JSON line per case:

* ``in_sample``: calibrated on the trial itself, knee and ankle R² on that trial (an upper
  bound of what that parameter set can do on it);
* ``sibling``: calibrated on one fast walk, knee and ankle R² on the other (same subject, same
  task, same session: the most favourable held-out case there is);
* and once, ``uncalibrated``: the subject file itself (with the setup's force–velocity scale);
* first, model-free (``emg_per_moment``): each walk's knee-extensor and plantar-flexor envelope per
  N·m of the moment they produce, which says how differently the two walks relate EMG to moment.

Nothing here chooses a default; it is a diagnostic reported in the closing note and the README.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "studies"))
from loto_variants import read_bases, variant_setup  # noqa: E402

WALKS = ("FastWalking", "FastWalking1")
IN_SAMPLE = ("FastWalking", "FastWalking1", "CrossOvers1")
VARIANTS = {
    "default": {"base": "loto"},
    "no_prior": {"base": "loto", "prior": 0},
    "free": {"base": "loto", "prior": 0, "emd": True,
             "add": [["optimalFibreLength", "single", "relative", 0.85, 1.15]]},
}
DOFS = ["R_knee_fe", "R_ankle_fe"]


def _r2(pred, rec):
    return float(1.0 - np.sum((pred - rec) ** 2) / np.sum((rec - rec.mean()) ** 2))


def build(name: str, bases: dict):
    """The setup of variant ``name`` (``free`` also gets one strength coefficient per MTU)."""
    s = variant_setup(bases, VARIANTS[name])
    if name == "free":
        st = s.steps[0]
        st.parameters = [replace(p, sharing="single", groups=[]) if p.name == "strengthCoefficient" else p
                         for p in st.parameters]
    return s


def knee_ankle_r2(setup, model, trial, cache) -> dict:
    """Knee and ankle R² of ``model`` on ``trial`` (the setup's tendon and activation)."""
    from nmsctl.calibration.calibrate import trial_inputs
    from nmsctl.pipeline import simulate

    inputs = trial_inputs(setup, trial, model, DOFS, cache)
    out = simulate(inputs, model.subset(DOFS), tendon=setup.tendon, activation_model=setup.activation,
                   tolerance=setup.tolerance)
    return {d.split("_")[1]: round(_r2(out["joint_moments"][:, k], inputs.recorded_moments[:, k]), 3)
            for k, d in enumerate(inputs.dof_names)}


def fit(setup, trials, cache):
    from nmsctl.calibration.calibrate import calibrate

    return calibrate(replace(setup, trials=list(trials), validation_trials=[], leave_one_trial_out=False),
                     cache=cache, identify=False).model


def emg_per_moment(trial: str) -> dict:
    """Model-free: mean (and peak) extensor EMG envelope per N·m of knee extension moment, and
    plantar-flexor envelope per N·m of plantar-flexion moment, on one CEINMS test trial
    (envelopes at the torque frames; vasti = mean of vaslat_r and vasmed_r; plantar flexors = mean
    of sol_r, gasmed_r, gaslat_r; knee extension is positive, plantar flexion negative there).
    """
    from nmsctl.io.sto import read_table

    folder = REPO.parent / "shared" / "data" / "gait-ceinms-testdata" / trial
    emg = read_table(folder / "emg.txt")
    knee = read_table(folder / "R_knee_feTorque.txt")
    ankle = read_table(folder / "R_ankle_feTorque.txt")

    def channel(name):
        return np.interp(knee.time, emg.time, emg.column(name))

    vasti = 0.5 * (channel("vaslat_r") + channel("vasmed_r"))
    plantar = (channel("sol_r") + channel("gasmed_r") + channel("gaslat_r")) / 3.0
    extension = np.clip(knee.data[:, 0], 0.0, None)
    plantarflexion = np.clip(-np.interp(knee.time, ankle.time, ankle.data[:, 0]), 0.0, None)
    return {"variant": "data", "case": "emg_per_moment", "trial": trial,
            "knee_extensors_mean": float(vasti.mean() / extension.mean()),
            "knee_extensors_peak": float(vasti.max() / extension.max()),
            "plantarflexors_mean": float(plantar.mean() / plantarflexion.mean()),
            "plantarflexors_peak": float(plantar.max() / plantarflexion.max())}


def main() -> list[dict]:
    bases = read_bases()
    cache: dict = {}
    lines = []

    def emit(line):
        lines.append(line)
        print(json.dumps(line), flush=True)

    for name in WALKS:  # what differs between the two walks before any model
        emit(emg_per_moment(name))
    default = build("default", bases)
    by_name = {t.name: t for t in default.trials}
    for name in IN_SAMPLE:
        emit({"variant": "uncalibrated", "case": "subject file", "trial": name,
              **knee_ankle_r2(default, default.model, by_name[name], cache)})
    for variant in VARIANTS:
        s = build(variant, bases)
        trials = {t.name: t for t in s.trials}
        for name in IN_SAMPLE:
            t0 = time.perf_counter()
            model = fit(s, [trials[name]], cache)
            emit({"variant": variant, "case": "in_sample", "trial": name,
                  **knee_ankle_r2(s, model, trials[name], cache), "seconds": round(time.perf_counter() - t0, 1)})
            if name in WALKS:
                other = WALKS[1 - WALKS.index(name)]
                emit({"variant": variant, "case": "sibling", "calibrated_on": name, "trial": other,
                      **knee_ankle_r2(s, model, trials[other], cache)})
    return lines


if __name__ == "__main__":
    main()
