"""Leave-one-trial-out comparison of calibration variants on CEINMS' five test trials (the
table "Defaults chosen by held-out prediction" in the README).

    python studies/loto_variants.py                 # all 20 variants (about 20-40 min on 2 shared cores)
    python studies/loto_variants.py '[{"prior": 1, "dofs": ["R_knee_fe", "R_ankle_fe"]}]'

Base: setups/calibrate_ceinms_testdata_alldofs.xml with c1, c2 and shape factor per MTU (as the
comparison was run), then each variant's changes: ``prior`` (weight), ``dofs``, ``weights``
(per-DOF), ``drop`` (parameter names), ``emd`` (add the electromechanical delay per MTU, 0-0.08 s),
``share`` + ``share_mode`` ("groups": the strength groups, or "global"), ``starts``,
``maxEvaluations``, ``seed`` (of the multi-start), and (issue 9, second round) ``base``
("alldofs", the default, or "loto": ``setups/calibrate_ceinms_testdata_loto.xml`` as shipped;
the rounds below name its tendon and prior explicitly, and the rounds before 6, 7 and 8 get the
setup's earlier c1/c2 range, force-velocity curve and velocity parameters back (``as_before``),
so they mean the same after the default changed), ``tendon`` ("stiff" or "elastic": calibration and
held-out prediction both with that tendon), ``activation``
("exponential" or "piecewise": Manal & Buchanan; the model's shape factors are replaced by the
piecewise ones closest to their exponential curves, :func:`nmsctl.activation.piecewise_equivalent`,
and the shapeFactor range becomes [0.001, 0.119]), ``linear`` (true: shape factor 0 for every
MTU and not calibrated, a = u), ``add`` (extra parameters, each ``[name, sharing, mode, lo, hi]``,
e.g. ``["optimalFibreLength", "single", "relative", 0.85, 1.15]``; sharing "groups" uses the
strength groups), ``bounds`` (``{name: [lo, hi]}``: absolute range of a calibrated parameter), ``relative_bounds``
(the same as factors of the model's value), ``only`` (``{name: [MTU, ...]}``: the parameter
calibrated per listed MTU only), ``fv_scale`` (kappa
of the force-velocity curve of the setup's model file, fv -> 1 + kappa (fv - 1), replacing the
base setup's ``<forceVelocityScale>``, not multiplied onto it), ``damping0`` (true: damping 0
for every MTU). One JSON line per variant: mean held-out knee/ankle R² over the
walking-like trials and over all five, and per trial and DOF.

    python studies/loto_variants.py --round2        # the issue-9 round (tendon, activation)
    python studies/loto_variants.py --round3        # issue 9, elastic-tendon follow-ups
    python studies/loto_variants.py --round4        # issue 9, one shared electromechanical delay
    python studies/loto_variants.py --round5        # issue 9, one delay per strength group
    python studies/loto_variants.py --round6        # issue 9, c1/c2 range containing the start values
    python studies/loto_variants.py --round7        # issue 9, the force-velocity scale (max contraction velocity)
    python studies/loto_variants.py --round8        # issue 9, a weaker or no force-velocity effect (fixed)
    python studies/loto_variants.py --round9        # issue 9, the prior weight again, with the round-8 model
    python studies/loto_variants.py --round10       # issue 9, the tendon slack length's range
    python studies/loto_variants.py --round11       # issue 9, tendon slack lengths of the ankle's MTUs only

Criterion of the issue-9 round, declared before it was run: the score of a variant is the mean
of its ten held-out knee and ankle R² over all five trials; a variant replaces the default only
if its score beats the default's (same run, same code) by at least 0.01 *and* its walking-like
knee + ankle mean (FastWalking, FastWalking1, CrossOvers1) is not lower. A held-out trial's own
fit is never used to choose. (Among variants that pass, the highest score was taken; that
tie-break was not written here before the runs, it reads the score as the primary figure.)
"""
from __future__ import annotations

import copy
import json
import os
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
#: what rounds 7 and 8 added to the shipped "loto" setup, taken back out for the rounds declared
#: before them (so that they mean what they meant when they ran): the full force-velocity curve
#: and no calibrated maximum contraction velocity or damping
BEFORE_ROUND7 = {"fv_scale": 1.0, "drop": ["maxContractionVelocity", "damping"]}
#: and the c1/c2 range of the setup before round 6
BEFORE_ROUND6 = {"bounds": {"c1": [-0.95, -0.05], "c2": [-0.95, -0.05]}}


def as_before(variants: list[dict], *knobs: dict) -> list[dict]:
    """``variants`` on the "loto" base with ``knobs`` (BEFORE_ROUND7, BEFORE_ROUND6) added; a
    variant's own ``fv_scale``/``bounds`` take precedence, ``drop`` lists are joined.
    """
    out = []
    for v in variants:
        if v.get("base") == "loto":
            v = dict(v)
            for k in knobs:
                for key, value in k.items():
                    if key == "drop":
                        v["drop"] = list(v.get("drop", [])) + [n for n in value if n not in v.get("drop", [])]
                    elif key == "bounds":
                        v["bounds"] = {**value, **v.get("bounds", {})}
                    else:
                        v.setdefault(key, value)
        out.append(v)
    return out


#: issue 9, second round: the shipped default against the elastic tendon and the activation forms
ROUND2 = as_before([
    {"base": "loto", "tendon": "stiff", "prior": 1},
    {"base": "loto", "tendon": "stiff", "prior": 1, "activation": "piecewise"},
    {"base": "loto", "tendon": "stiff", "prior": 1, "linear": True},
    {"base": "loto", "tendon": "elastic", "prior": 1},
], BEFORE_ROUND7, BEFORE_ROUND6)
#: issue 9, third round (declared after the second round and the knee diagnosis, before running;
#: same criterion): the elastic tendon with a weaker/stronger prior (the fit itself is low, so is
#: the prior holding the knee back?), a larger budget, optimal fibre length per MTU (the error sits
#: in late stance, where the force-length operating point moves), and all four DOFs.
ROUND3 = as_before([
    {"base": "loto", "tendon": "elastic", "prior": 0},
    {"base": "loto", "tendon": "elastic", "prior": 10},
    {"base": "loto", "tendon": "elastic", "prior": 1, "maxEvaluations": 12000},
    {"base": "loto", "tendon": "elastic", "prior": 1,
     "add": [["optimalFibreLength", "single", "relative", 0.85, 1.15]]},
    {"tendon": "elastic", "prior": 1, "starts": 3},
], BEFORE_ROUND7, BEFORE_ROUND6)
#: issue 9, fourth round (declared after the held-out knee diagnosis found the predicted knee
#: moment 20-36 ms early on every trial, before running; same criterion, now against the new
#: default, elastic tendon + prior 10): one electromechanical delay shared by all MTUs (one
#: parameter, 0-0.1 s; the per-MTU delay of the first round bought fit, not prediction).
ROUND4 = as_before([
    {"base": "loto", "tendon": "elastic", "prior": 10, "add": [["emDelay", "global", "absolute", 0.0, 0.1]]},
    {"base": "loto", "tendon": "stiff", "prior": 1, "add": [["emDelay", "global", "absolute", 0.0, 0.1]]},
], BEFORE_ROUND7, BEFORE_ROUND6)
#: issue 9, fifth round (declared after round 4: one shared delay settled at 19-24 ms, helped
#: the knee a little and cost the ankle, i.e. muscles want different delays; before running; same
#: criterion against the elastic + prior 10 default): one delay per strength group (7 parameters,
#: fewer than per MTU), 0-0.1 s.
ROUND5 = as_before([
    {"base": "loto", "tendon": "elastic", "prior": 10, "add": [["emDelay", "groups", "absolute", 0.0, 0.1]]},
], BEFORE_ROUND7, BEFORE_ROUND6)
#: issue 9, sixth round (declared before running, after reading the default's identifiability
#: report: c1 and c2 of 8 MTUs sit at the slowest bound, -0.95; the uncalibrated subject has
#: c1, c2 of -0.99 to -0.995 for many MTUs and the shipped 2015 calibrated subject goes down to
#: -0.995, so the setup's range [-0.95, -0.05] (copied from CEINMS' test calibration.xml) cuts
#: the start and CEINMS' own earlier calibration off. At the 2 kHz excitation rate of these trials
#: -0.95 is a 10 ms pole, -0.995 a 100 ms one. Same criterion, against the elastic + prior 10
#: default): the range [-0.995, -0.05] for c1 and c2 (``bounds``: {name: [lo, hi]}), with the
#: default's tendon and prior, and with the previous stiff + prior 1 for information.
ROUND6 = as_before([
    {"base": "loto", "tendon": "elastic", "prior": 10, "bounds": {"c1": [-0.995, -0.05], "c2": [-0.995, -0.05]}},
    {"base": "loto", "tendon": "stiff", "prior": 1, "bounds": {"c1": [-0.995, -0.05], "c2": [-0.995, -0.05]}},
], BEFORE_ROUND7)
#: issue 9, seventh round (declared before running, after studies/knee_lead_diagnosis.py found that
#: the predicted knee moment's lead on the recorded one comes from the velocity-dependent force
#: (force-velocity and damping), not from excitation timing: delaying the MTU lengths by 20 ms
#: lifts the uncalibrated knee on every trial, delaying the excitations does not, and with a flat
#: force-velocity curve and no damping the lead is gone; CEINMS 0.9's own outputs lead alike.
#: Same criterion against the round-6 default): the maximum contraction velocity (it scales the
#: velocity axis of force-velocity and damping) calibrated within a physiological range, 5-20
#: optimal fibre lengths per second (CEINMS' subject has 10): one value for all MTUs, one per
#: strength group, and one value plus one shared damping coefficient in [0, 0.1].
ROUND7 = as_before([
    {"base": "loto"},  # the round-6 default itself, same run and code
    {"base": "loto", "add": [["maxContractionVelocity", "global", "absolute", 5.0, 20.0]]},
    {"base": "loto", "add": [["maxContractionVelocity", "groups", "absolute", 5.0, 20.0]]},
    {"base": "loto", "add": [["maxContractionVelocity", "global", "absolute", 5.0, 20.0],
                             ["damping", "global", "absolute", 0.0, 0.1]]},
], BEFORE_ROUND7)
#: issue 9, eighth round (declared before running, after round 7 and a replication of the lead on
#: walk36/walk45 — another subject, lab and curve set (Thelen 2003): there too the uncalibrated
#: knee moment leads by 40-50 ms and a flat force-velocity curve without damping lifts knee and
#: ankle; same criterion against the round-7 default): the force-velocity curve's deviation from 1
#: scaled by a fixed kappa, fv_k(v) = 1 + kappa (fv(v) - 1) (the model's curve points scaled: the
#: interpolating spline is linear in them, so this is exact), not calibrated (calibration keeps
#: the velocity effect: round 7's fit chose 10.8 l0/s): kappa 0.5 with the round-7 parameters, and
#: kappa 0 (no velocity effect) with no damping and without the two velocity parameters (they
#: would then act on nothing). walk36 <-> walk45 is checked afterwards, not used to choose.
ROUND8 = [
    {"base": "loto", "fv_scale": 0.5},
    {"base": "loto", "fv_scale": 0.0, "damping0": True, "drop": ["maxContractionVelocity", "damping"]},
]
#: issue 9, ninth round (declared before running, after reading the knee diagnosis of the round-8
#: default: the uncalibrated subject with the halved force-velocity curve predicts the walks' knee
#: better than the calibration does (FastWalking 0.545 vs 0.326, FastWalking1 0.631 vs 0.579), so
#: the prior weight, chosen in round 3 with the full curve, is compared again; same criterion
#: against the round-8 default): prior 30 and 100.
ROUND9 = [
    {"base": "loto", "prior": 30},
    {"base": "loto", "prior": 100},
]
#: issue 9, tenth round (declared before running, after a diagnostic of the default calibrated on
#: CrossOvers1 only — CEINMS 0.9's problem size, where the walks' held-out ankle falls to -0.79 and
#: -0.95: putting back only the uncalibrated tendon slack lengths lifts it to 0.75 / 0.66 and the
#: walks' knee to 0.60 / 0.60; soleus alone -0.79 -> -0.05 for a 1.4 % change. The per-MTU tendon
#: slack length within +-15 % buys fit that does not transfer. Same criterion against the round-8
#: default): tendon slack length within +-5 % and +-2 % of the subject's, and not calibrated.
#: These five trials chose nine rounds already (selection optimism, said in the README).
ROUND10 = [
    {"base": "loto"},  # the round-8 default itself, same run and code
    {"base": "loto", "relative_bounds": {"tendonSlackLength": [0.95, 1.05]}},
    {"base": "loto", "relative_bounds": {"tendonSlackLength": [0.98, 1.02]}},
    {"base": "loto", "drop": ["tendonSlackLength"]},
]
#: issue 9, eleventh round (declared before running, after round 10: narrowing or fixing the tendon
#: slack lengths lifted the held-out knee (walking 0.554 -> 0.597-0.608, all five 0.641 ->
#: 0.658-0.671) and cost the ankle (walking 0.761 -> 0.479-0.600); same criterion against the
#: round-8 default): the tendon slack length calibrated (+-15 %, per MTU) only for the MTUs that
#: cross the ankle (the knee-only MTUs keep the subject's), and only for the ankle-only MTUs.
ANKLE_MTUS = ["gaslat_r", "gasmed_r", "perbrev_r", "perlong_r", "perter_r", "sol_r", "tibant_r"]
ROUND11 = [
    {"base": "loto", "only": {"tendonSlackLength": ANKLE_MTUS}},
    {"base": "loto", "only": {"tendonSlackLength": [m for m in ANKLE_MTUS if not m.startswith("gas")]}},
]
WALKING = ["FastWalking", "FastWalking1", "CrossOvers1"]
PIECEWISE_RANGE = (0.001, 0.119)


def read_bases() -> dict:
    """The two base setups of the variants (``"alldofs"`` with c1, c2 and shape factor per MTU)."""
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    alldofs = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_alldofs.xml",
                                     results_dir="/tmp/nmsctl-loto-variants")
    per_mtu = ("c1", "c2", "shapeFactor")
    alldofs.steps[0].parameters = [replace(p, sharing="single", groups=[]) if p.name in per_mtu else p
                                   for p in alldofs.steps[0].parameters]
    return {"alldofs": alldofs,
            "loto": read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_loto.xml",
                                           results_dir="/tmp/nmsctl-loto-variants")}


def variant_setup(bases: dict, cfg: dict):
    """A copy of ``bases[cfg["base"]]`` with the variant's changes (see the module docstring)."""
    from nmsctl.activation import piecewise_equivalent
    from nmsctl.calibration.parameters import ParameterSpec
    from nmsctl.setup.model_xml import read_model

    s = copy.deepcopy(bases[cfg.get("base", "alldofs")])
    s.tendon = cfg.get("tendon", s.tendon)
    if cfg.get("activation", s.activation) != s.activation or cfg.get("linear"):
        mtus = s.model.mtus
        if cfg.get("linear"):
            mtus = [replace(m, shape_factor=0.0) for m in mtus]
        else:
            s.activation = cfg["activation"]
            pw = piecewise_equivalent([m.shape_factor for m in mtus])
            pw = np.clip(pw, *PIECEWISE_RANGE)
            mtus = [replace(m, shape_factor=float(a)) for m, a in zip(mtus, pw)]
        s.model = replace(s.model, mtus=mtus, activation=s.activation)
        for st_ in s.steps:
            if cfg.get("linear"):
                st_.parameters = [p for p in st_.parameters if p.name != "shapeFactor"]
            else:
                st_.parameters = [replace(p, lo=PIECEWISE_RANGE[0], hi=PIECEWISE_RANGE[1], mode="absolute")
                                  if p.name == "shapeFactor" else p for p in st_.parameters]
    if "fv_scale" in cfg:
        # kappa of the model file's curve, whatever the base setup's <forceVelocityScale> is
        unscaled = read_model(s.model.path)
        prov = {k: v for k, v in s.model.provenance.items() if k != "forceVelocityScale"}
        s.model = replace(s.model, curves=unscaled.curves, provenance=prov
                          ).with_force_velocity_scale(float(cfg["fv_scale"]))
        s.force_velocity_scale = float(cfg["fv_scale"])
    if cfg.get("damping0"):
        s.model = replace(s.model, mtus=[replace(m, damping=0.0) for m in s.model.mtus])
    st = s.steps[0]
    st.prior_weight = cfg.get("prior", st.prior_weight)
    st.dofs = cfg.get("dofs", st.dofs)
    st.dof_weights = cfg.get("weights", {})
    st.parameters = [p for p in st.parameters if p.name not in cfg.get("drop", [])]
    strength_groups = next(p for p in st.parameters if p.name == "strengthCoefficient").groups
    for name, sharing, mode, lo, hi in cfg.get("add", []):
        # "groups": the step's strength groups
        st.parameters = st.parameters + [ParameterSpec(name, sharing, lo, hi, mode=mode,
                                                       groups=strength_groups if sharing == "groups" else [])]
    # a misspelled parameter or MTU would leave the variant equal to the default (or without that
    # MTU) and be scored as the variant: refused before any calibration
    known = {p.name for p in st.parameters}
    step_mtus = set(s.model.subset(st.dofs).mtu_names)
    for key in ("bounds", "relative_bounds", "only"):
        for name in cfg.get(key, {}):
            if name not in known:
                raise ValueError(f"{key}: '{name}' is not a calibrated parameter of the variant "
                                 f"({', '.join(sorted(known))})")
    for name, mtus in cfg.get("only", {}).items():
        unknown = [m for m in mtus if m not in step_mtus]
        if unknown:
            raise ValueError(f"only: {name}: {', '.join(unknown)} not among the step's MTUs")
    for name, (lo, hi) in cfg.get("bounds", {}).items():
        st.parameters = [replace(p, lo=lo, hi=hi, mode="absolute") if p.name == name else p for p in st.parameters]
    for name, mtus in cfg.get("only", {}).items():
        # one value per listed MTU (singleton groups); the other MTUs keep the model's value
        st.parameters = [replace(p, sharing="groups", groups=[[m] for m in mtus]) if p.name == name else p
                         for p in st.parameters]
    for name, (lo, hi) in cfg.get("relative_bounds", {}).items():
        st.parameters = [replace(p, lo=lo, hi=hi, mode="relative") if p.name == name else p for p in st.parameters]
    if cfg.get("emd"):
        st.parameters = st.parameters + [ParameterSpec("emDelay", "single", 0.0, 0.08)]
    if "share" in cfg:
        groups = next(p for p in st.parameters if p.name == "strengthCoefficient").groups
        st.parameters = [replace(p, sharing=cfg["share_mode"], groups=groups if cfg["share_mode"] == "groups" else [])
                         if p.name in cfg["share"] else p for p in st.parameters]
    for k in ("maxEvaluations", "starts", "seed"):
        if k in cfg:
            s.optimizer_options[k] = cfg[k]
    return s


def main() -> None:
    from nmsctl.calibration.calibrate import CalibrationResult, validate

    args = sys.argv[1:]
    if args and args[0] in ("-h", "--help"):
        print(__doc__)
        return
    bases = read_bases()
    rounds = {"--round2": ROUND2, "--round3": ROUND3, "--round4": ROUND4, "--round5": ROUND5, "--round6": ROUND6, "--round7": ROUND7, "--round8": ROUND8, "--round9": ROUND9, "--round10": ROUND10, "--round11": ROUND11}
    variants = rounds[args[0]] if args and args[0] in rounds else json.loads(args[0]) if args else VARIANTS
    cache: dict = {}
    for cfg in variants:
        s = variant_setup(bases, cfg)
        t = time.perf_counter()
        val = validate(s, CalibrationResult(model=s.model), cache=cache)
        loto, folds = val["leave_one_trial_out"], val["folds"]
        knee = {t_: loto[t_]["R_knee_fe"]["r2"] for t_ in loto}
        ankle = {t_: loto[t_]["R_ankle_fe"]["r2"] for t_ in loto}
        load = os.getloadavg()[0]
        print(json.dumps({"variant": cfg, "seconds": round(time.perf_counter() - t, 1), "load_1min": round(load, 2),
                          "evaluations": [f["evaluations"] for f in folds],
                          "walking_knee": round(float(np.mean([knee[w] for w in WALKING])), 3),
                          "walking_ankle": round(float(np.mean([ankle[w] for w in WALKING])), 3),
                          "all_knee": round(float(np.mean(list(knee.values()))), 3),
                          "all_ankle": round(float(np.mean(list(ankle.values()))), 3),
                          "score": round(float(np.mean(list(knee.values()) + list(ankle.values()))), 4),
                          "walking_score": round(float(np.mean([knee[w] for w in WALKING]
                                                               + [ankle[w] for w in WALKING])), 4),
                          "per_trial": {t_: {d: round(m["r2"], 4) for d, m in dd.items()} for t_, dd in loto.items()}}),
              flush=True)


if __name__ == "__main__":
    main()
