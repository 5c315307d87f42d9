"""Leave-one-trial-out comparison of calibration variants on CEINMS' five test trials (the
table "Defaults chosen by held-out prediction" in the README).

    python tools/loto_variants.py                 # all 20 variants (about 20-40 min on 2 shared cores)
    python tools/loto_variants.py '[{"prior": 1, "dofs": ["R_knee_fe", "R_ankle_fe"]}]'

Base: setups/calibrate_ceinms_testdata_alldofs.xml with c1, c2 and shape factor per MTU (as the
comparison was run), then each variant's changes: ``prior`` (weight), ``dofs``, ``weights``
(per-DOF), ``drop`` (parameter names), ``emd`` (add the electromechanical delay per MTU, 0-0.08 s),
``share`` + ``share_mode`` ("groups": the strength groups, or "global"), ``starts``,
``maxEvaluations``. One JSON line per variant: mean held-out knee/ankle R² over the
walking-like trials and over all five, and per trial and DOF.
"""
from __future__ import annotations

import copy
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
KA = ["R_knee_fe", "R_ankle_fe"]
GROUPED = {"share": ["c1", "c2", "shapeFactor"], "share_mode": "groups"}
VARIANTS = [
    {"prior": 0}, {"prior": 1}, {"prior": 10}, {"prior": 100},
    {"prior": 1, "dofs": KA}, {"prior": 10, "dofs": KA},
    {"prior": 1, "starts": 1}, {"prior": 1, "maxEvaluations": 15000}, {"prior": 1, "starts": 1, "dofs": KA},
    {"prior": 1, "starts": 1, "weights": {"R_hip_aa": 0.25, "R_hip_fe": 0.25}},
    {"prior": 1, "starts": 1, **GROUPED}, {"prior": 1, "starts": 1, "drop": ["tendonSlackLength"]},
    {"prior": 1, "starts": 1, **GROUPED, "drop": ["tendonSlackLength"]},
    {"prior": 1, "starts": 1, "share": ["c1", "c2"], "share_mode": "global"},
    {"prior": 10, "starts": 1, **GROUPED}, {"prior": 1, "starts": 3, **GROUPED},
    {"prior": 1, "starts": 1, **GROUPED, "dofs": KA}, {"prior": 10, "starts": 3, **GROUPED},
    {"prior": 1, "starts": 3, **GROUPED, "dofs": KA}, {"prior": 1, "starts": 3, "emd": True, "dofs": KA},
]
WALKING = ["FastWalking", "FastWalking1", "CrossOvers1"]


def main() -> None:
    from nmsctl.calibration.calibrate import CalibrationResult, validate
    from nmsctl.calibration.parameters import ParameterSpec
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    base = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_alldofs.xml",
                                  results_dir="/tmp/nmsctl-loto-variants")
    per_mtu = ("c1", "c2", "shapeFactor")
    base.steps[0].parameters = [replace(p, sharing="single", groups=[]) if p.name in per_mtu else p
                                for p in base.steps[0].parameters]
    variants = json.loads(sys.argv[1]) if len(sys.argv) > 1 else VARIANTS
    cache: dict = {}
    for cfg in variants:
        s = copy.deepcopy(base)
        st = s.steps[0]
        st.prior_weight = cfg.get("prior", st.prior_weight)
        st.dofs = cfg.get("dofs", st.dofs)
        st.dof_weights = cfg.get("weights", {})
        st.parameters = [p for p in st.parameters if p.name not in cfg.get("drop", [])]
        if cfg.get("emd"):
            st.parameters = st.parameters + [ParameterSpec("emDelay", "single", 0.0, 0.08)]
        if "share" in cfg:
            groups = next(p for p in st.parameters if p.name == "strengthCoefficient").groups
            st.parameters = [replace(p, sharing=cfg["share_mode"], groups=groups if cfg["share_mode"] == "groups" else [])
                             if p.name in cfg["share"] else p for p in st.parameters]
        for k in ("maxEvaluations", "starts"):
            if k in cfg:
                s.optimizer_options[k] = cfg[k]
        t = time.perf_counter()
        loto = validate(s, CalibrationResult(model=s.model), cache=cache)["leave_one_trial_out"]
        knee = {t_: loto[t_]["R_knee_fe"]["r2"] for t_ in loto}
        ankle = {t_: loto[t_]["R_ankle_fe"]["r2"] for t_ in loto}
        print(json.dumps({"variant": cfg, "seconds": round(time.perf_counter() - t, 1),
                          "walking_knee": round(float(np.mean([knee[w] for w in WALKING])), 3),
                          "walking_ankle": round(float(np.mean([ankle[w] for w in WALKING])), 3),
                          "all_knee": round(float(np.mean(list(knee.values()))), 3),
                          "all_ankle": round(float(np.mean(list(ankle.values()))), 3),
                          "per_trial": {t_: {d: round(m["r2"], 3) for d, m in dd.items()} for t_, dd in loto.items()}}),
              flush=True)


if __name__ == "__main__":
    main()
