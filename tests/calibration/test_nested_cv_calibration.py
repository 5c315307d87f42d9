"""The nested cross-validation study of the calibration defaults (studies/nested_cv_calibration.py,
issue 22): the declared rule on hand-made numbers, the committed table's choices follow from its
numbers by that rule, and (slow, real data) one outer fold recomputed equals the committed table."""
from __future__ import annotations

import csv
import json
import sys

import numpy as np
import pytest
from conftest import REPO, shared_path

sys.path.insert(0, str(REPO / "studies"))
import nested_cv_calibration as study

RESULTS = REPO / "studies" / "tables" / "nested_cv_calibration.json"


def _summary(task_r2: dict, folds: dict) -> dict:
    """A cv_summary-like dict from {candidate: {task: (knee, ankle)}} and fold scores."""
    out = {}
    for name, tasks in task_r2.items():
        s = np.array(folds[name], dtype=float)
        out[name] = {"fold_scores": dict(zip(tasks, s)), "mean": float(s.mean()),
                     "se": float(s.std(ddof=1) / np.sqrt(s.size)),
                     "task_dof": {t: {"knee": {"r2": k}, "ankle": {"r2": a}} for t, (k, a) in tasks.items()}}
    return out


def test_rule_takes_the_simplest_within_one_standard_error_and_excludes_lost_tasks():
    tasks = ("walk", "run", "cut")
    r2 = {"S": dict(zip(tasks, [(0.5, 0.7), (0.6, 0.8), (0.5, 0.6)])),
          "A": dict(zip(tasks, [(0.55, 0.72), (0.62, 0.8), (0.5, 0.6)])),
          "B": dict(zip(tasks, [(0.7, 0.9), (0.8, 0.9), (0.3, 0.45)])),  # loses cut by 0.2 / 0.15
          "C": dict(zip(tasks, [(0.6, 0.75), (0.7, 0.85), (0.55, 0.62)]))}
    folds = {n: [np.mean(v[t]) for t in tasks] for n, v in r2.items()}
    s = _summary(r2, folds)
    order = ["S", "A", "C", "B"]
    ch = study.choose(s, order)
    assert ch["excluded"] == {"B": ["cut knee: 0.300 vs 0.500", "cut ankle: 0.450 vs 0.600"]}
    assert ch["best"] == "C"
    assert ch["threshold"] == pytest.approx(s["C"]["mean"] - s["C"]["se"])
    # C: folds 0.675, 0.775, 0.585, mean 0.678, SE 0.0549; A (0.632) is within one SE of it, S
    # (0.617) is not: the simplest within, A, is chosen
    assert s["C"]["se"] == pytest.approx(0.0549, abs=1e-4)
    assert ch["within"] == ["A", "C"] and ch["chosen"] == "A"
    # with the SE ten times smaller only C is within
    for n in s:
        s[n]["se"] /= 10
    assert study.choose(s, order)["chosen"] == "C"
    # the baseline is never excluded, and a lost task is judged against the baseline only
    s["S"]["task_dof"]["cut"]["ankle"]["r2"] = 0.3
    s["S"]["task_dof"]["cut"]["knee"]["r2"] = 0.3
    got = study.choose(s, order)
    assert "B" not in got["excluded"] and "S" not in got["excluded"]


def test_simplicity_order_is_free_parameters_then_the_declared_order():
    class Fake:
        pass

    order = [c["name"] for c in study.CANDIDATES]
    counts = {"U": 0, "U1": 0, "S": 7, "SV": 9, "SAg": 28, "SAgV": 30}
    real = study.n_free
    try:
        study.n_free = lambda subject, cand: counts[cand["name"]]
        assert study.simplicity_order(Fake(), ["SAgV", "SV", "U1", "S", "U", "SAg"]) == ["U", "U1", "S", "SV", "SAg", "SAgV"]
    finally:
        study.n_free = real
    assert order.index("U") < order.index("U1")


@pytest.fixture(scope="module")
def committed():
    if not RESULTS.exists():
        pytest.fail(f"{RESULTS} is missing: run studies/nested_cv_calibration.py")
    return json.loads(RESULTS.read_text())


def test_committed_choices_follow_from_the_committed_numbers(committed):
    """Every choice in the committed table is what the declared rule makes of the committed
    numbers: the default of each subject (outer folds) and the choice inside each outer fold
    (its inner folds); the nested score is the chosen candidate's outer-fold score."""
    assert committed["declared"]["baseline"] == study.BASELINE == "S"
    assert committed["declared"]["lost_task_margin"] == study.LOST_TASK_MARGIN == 0.1
    assert [c["name"] for c in committed["declared"]["candidates"]] == [c["name"] for c in study.CANDIDATES]
    for name, res in committed["subjects"].items():
        order = res["order"]
        assert [res["n_free"][n] for n in order] == sorted(res["n_free"][n] for n in order), name
        for key, paired in (("choice", False), ("choice_paired", True)):
            got = study.choose(res["outer"], order, paired=paired)
            assert got["chosen"] == res[key]["chosen"], (name, key)
        calibrating = [n for n in order if study.BY_NAME[n]["blocks"]]
        assert study.choose(res["outer"], calibrating)["chosen"] == res["choice_calibrated"]["chosen"], name
        for n, s in res["outer"].items():
            scores = list(s["fold_scores"].values())
            assert s["mean"] == pytest.approx(np.mean(scores), abs=1e-5), (name, n)  # stored to 6 decimals
            assert s["se"] == pytest.approx(np.std(scores, ddof=1) / np.sqrt(len(scores)), abs=1e-5)
        for lab, f in (res.get("nested") or {}).get("folds", {}).items():
            assert study.choose(f["inner"], order)["chosen"] == f["chosen"], (name, lab)
            test = res["outer"][f["chosen"]]["task_dof"][lab]
            for d in res["dofs"]:
                assert np.mean([f["test"][t][d]["r2"] for t in f["test"]]) == pytest.approx(test[d]["r2"], abs=1e-5)


def test_committed_csv_is_the_json(committed):
    with open(RESULTS.with_suffix(".csv")) as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        if r["scheme"] != "outer":
            continue
        m = committed["subjects"][r["subject"]]["outer"][r["candidate"]]["task_dof"][r["task"]][r["dof"]]
        assert float(r["r2"]) == pytest.approx(m["r2"], abs=1e-4)
        assert float(r["rmse"]) == pytest.approx(m["rmse"], abs=1e-3)
    assert {r["subject"] for r in rows} == set(committed["subjects"])


@pytest.mark.slow
@pytest.mark.requires_data
def test_one_outer_fold_recomputed_equals_the_committed_table(committed):
    """CEINMS' test subject, the run fold (calibrated on the other four trials, Running1 held out),
    recomputed from the study's own functions without the cache: the shipped default's candidate
    (the rule's choice among calibrations, S), the previous default (D) and the rule's choice (U);
    their held-out R² and RMSE equal the committed table's."""
    shared_path("gait-ceinms-testdata")
    res = committed["subjects"]["ceinms"]
    subject = study.ceinms_subject()
    train = [t for t in subject.trial_names if t != "Running1"]
    names = dict.fromkeys([res["choice_calibrated"]["chosen"], "D", res["choice"]["chosen"]])
    for name in names:
        rec = study.calibration_record(subject, study.BY_NAME[name], train, recompute=True, store=False)
        pinned = res["outer"][name]["task_dof"]["run"]
        for d in subject.dofs:
            assert rec["scores"]["Running1"][d]["r2"] == pytest.approx(pinned[d]["r2"], abs=0.01), (name, d)
            assert rec["scores"]["Running1"][d]["rmse"] == pytest.approx(pinned[d]["rmse"], rel=0.02), (name, d)


@pytest.mark.requires_data
def test_shipped_default_is_the_chosen_calibrating_candidate(committed):
    """setups/calibrate_ceinms_testdata_default.xml calibrates what the study chose among the
    calibrating candidates on CEINMS' subject: same parameters, ranges, prior, band and
    force-velocity scale, on all five shared trials."""
    shared_path("gait-ceinms-testdata")
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    chosen = committed["subjects"]["ceinms"]["choice_calibrated"]["chosen"]
    subject = study.ceinms_subject()
    want = study.candidate_setup(subject, study.BY_NAME[chosen])
    got = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_default.xml", results_dir="/tmp/x")
    key = [(p.name, p.sharing, p.lo, p.hi, p.mode, p.groups) for p in want.steps[0].parameters]
    assert [(p.name, p.sharing, p.lo, p.hi, p.mode, p.groups) for p in got.steps[0].parameters] == key
    for attr in ("prior_weight", "fibre_band", "fibre_weight", "dofs", "unidentifiable"):
        assert getattr(got.steps[0], attr) == getattr(want.steps[0], attr), attr
    assert got.force_velocity_scale == want.force_velocity_scale and got.tendon == want.tendon
    assert [t.name for t in got.trials] == subject.trial_names
    assert got.optimizer_options == want.optimizer_options
