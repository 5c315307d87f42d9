"""Calibration benchmark: wall and CPU time and evaluations of every shipped calibration setup,
and CEINMS 0.9's own calibration problem (CrossOvers1, hip aa + hip fe + knee + ankle, 147
parameters; 209,475 evaluations in 80 s in ../shared/data/ceinms09-reference) done by nmsctl,
with the held-out R² of both on the four trials neither saw.

    python benchmarks/bench_calibrate.py             # CEINMS 0.9's problem + every shipped setup
    python benchmarks/bench_calibrate.py --quick     # CEINMS 0.9's problem only
    python benchmarks/bench_calibrate.py --anneal    # also CEINMS-style annealing (100k evaluations) on walk36
    python benchmarks/bench_calibrate.py --defaults-crossovers1 [--tendon=stiff] [--prior=1]
        # the default setup's choices (calibrate_ceinms_testdata_loto.xml: knee + ankle ...)
        # calibrated on CrossOvers1 only, as CEINMS 0.9 was; held out on the other four

Cross-validation and bootstrap blocks of the setups are not run here (calibration only). The
machine load (1-min load average before and after, and the number of cores) is printed with
the timings: on a shared machine wall time is what a user waits, CPU time what the work costs.
The last line is one JSON object. Needs ../shared/data.
"""
from __future__ import annotations

import json
import os
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"
CEINMS_PROBLEM = REPO / "setups" / "calibrate_ceinms_testdata_crossovers1.xml"
CEINMS09 = {"wall_s": 80.0, "evaluations": 209475}


def _timed_calibration(setup):
    from nmsctl.calibration.calibrate import calibrate

    load0 = os.getloadavg()[0]
    c0, t0 = time.process_time(), time.perf_counter()
    result = calibrate(setup, identify=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return result, {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
                    "evaluations": sum(s.n_evaluations for s in result.steps),
                    "budget": setup.optimizer_options.get("maxEvaluations", setup.optimizer_options.get("maxNoEval")),
                    "objective": result.objective, "load_1min": [load0, os.getloadavg()[0]]}


def _held_out_vs_ceinms09(setup, model, trials, dofs):
    """Held-out R² of ``model`` and of CEINMS 0.9's calibration on ``trials``: ``{trial: {dof:
    {"nmsctl", "ceinms09"}}}`` and the means over the trials ``{dof: {"nmsctl", "ceinms09"}}``.
    """
    from nmsctl.calibration.calibrate import score

    sys.path.insert(0, str(REPO / "benchmarks"))
    from loto_table import ceinms_output_scores

    ours = score(setup, model, trials, dofs)
    theirs = {t.name: ceinms_output_scores(DATA / "ceinms09-reference" / "out_cal", t.name, dofs) for t in trials}
    table = {t: {d: {"nmsctl": round(ours[t][d]["r2"], 3), "ceinms09": round(theirs[t][d]["r2"], 3)} for d in dofs}
             for t in ours}
    mean = {d: {k: round(float(np.mean([table[t][d][k] for t in table])), 3) for k in ("nmsctl", "ceinms09")}
            for d in dofs}
    return table, mean


def ceinms_problem() -> dict:
    """CEINMS 0.9's calibration, by nmsctl, scored on the held-out trials next to 0.9's result."""
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    setup = read_calibration_setup(CEINMS_PROBLEM, results_dir="/tmp/nmsctl-bench-calibrate")
    setup = replace(setup, uncertainty={})
    # warm-up (JIT compilation), not timed
    from nmsctl.calibration.calibrate import build_problem
    p = build_problem(setup, setup.steps[0], setup.model)
    p.jacobian(p.space.start())
    result, fig = _timed_calibration(setup)
    dofs = ["R_hip_aa", "R_hip_fe", "R_knee_fe", "R_ankle_fe"]
    held, mean = _held_out_vs_ceinms09(setup, result.model, setup.validation_trials, dofs)
    print(f"CEINMS 0.9's problem (CrossOvers1, 4 DOFs, {result.steps[0].parameters.__len__()} parameters): "
          f"nmsctl {fig['wall_s']:.1f} s wall / {fig['cpu_s']:.1f} s CPU, {fig['evaluations']} evaluations "
          f"(budget {fig['budget']}); CEINMS 0.9: {CEINMS09['wall_s']:.0f} s, {CEINMS09['evaluations']} evaluations; "
          f"load {fig['load_1min'][0]:.1f} -> {fig['load_1min'][1]:.1f} on {os.cpu_count()} cores")
    print("held-out R² (nmsctl | CEINMS 0.9):")
    for t, dd in held.items():
        print(f"  {t:<13s} " + "  ".join(f"{d} {v['nmsctl']:6.3f} | {v['ceinms09']:6.3f}" for d, v in dd.items()))
    print("  mean          " + "  ".join(f"{d} {v['nmsctl']:6.3f} | {v['ceinms09']:6.3f}" for d, v in mean.items()))
    return dict(fig, held_out_r2=held, held_out_mean_r2=mean, ceinms09=CEINMS09,
                time_ratio=round(CEINMS09["wall_s"] / fig["wall_s"], 2))


def defaults_on_crossovers1(tendon: str | None = None, prior: float | None = None) -> dict:
    """The default setup's choices calibrated on CrossOvers1 only (CEINMS 0.9's calibration trial):
    wall time, and knee and ankle R² on the four other trials next to CEINMS 0.9's calibration.
    """
    from nmsctl.calibration.calibrate import build_problem
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    setup = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_loto.xml",
                                   results_dir="/tmp/nmsctl-bench-calibrate")
    train = [t for t in setup.trials if t.name == "CrossOvers1"]
    held = [t for t in setup.trials if t.name != "CrossOvers1"]
    setup = replace(setup, trials=train, validation_trials=held, leave_one_trial_out=False, uncertainty={},
                    tendon=tendon or setup.tendon)
    if prior is not None:
        for st in setup.steps:
            st.prior_weight = prior
    p = build_problem(setup, setup.steps[0], setup.model)  # warm-up (JIT compilation), not timed
    p.jacobian(p.space.start())
    result, fig = _timed_calibration(setup)
    dofs = ["R_knee_fe", "R_ankle_fe"]
    table, mean = _held_out_vs_ceinms09(setup, result.model, held, dofs)
    print(f"default choices ({setup.tendon} tendon, prior {setup.steps[0].prior_weight:g}, knee + ankle) "
          f"on CrossOvers1 only: {fig['wall_s']:.1f} s wall / "
          f"{fig['cpu_s']:.1f} s CPU, {fig['evaluations']} evaluations (budget {fig['budget']}); load "
          f"{fig['load_1min'][0]:.1f} -> {fig['load_1min'][1]:.1f} on {os.cpu_count()} cores")
    print("held-out R² (nmsctl | CEINMS 0.9):")
    for t, dd in {**table, "mean": mean}.items():
        print(f"  {t:<13s} " + "  ".join(f"{d} {v['nmsctl']:6.3f} | {v['ceinms09']:6.3f}" for d, v in dd.items()))
    return dict(fig, tendon=setup.tendon, held_out_r2=table, held_out_mean_r2=mean, ceinms09=CEINMS09)


def shipped_setups() -> dict:
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    out = {}
    for path in sorted((REPO / "setups").glob("calibrate_*.xml")):
        setup = read_calibration_setup(path, results_dir="/tmp/nmsctl-bench-calibrate")
        setup = replace(setup, validation_trials=[], leave_one_trial_out=False, uncertainty={})
        _, fig = _timed_calibration(setup)
        out[path.name] = fig
        print(f"{path.name}: {fig['wall_s']:.1f} s wall / {fig['cpu_s']:.1f} s CPU, {fig['evaluations']} evaluations, "
              f"objective {fig['objective']:.4g}, load {fig['load_1min'][0]:.1f} -> {fig['load_1min'][1]:.1f}")
    return out


def anneal_walk36() -> dict:
    from nmsctl.calibration.calibrate import build_problem
    from nmsctl.calibration.optimizers import simulated_annealing
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    setup = read_calibration_setup(REPO / "setups" / "calibrate_gait_ceinms_rt_walk36.xml",
                                   results_dir="/tmp/nmsctl-bench-calibrate")
    problem = build_problem(setup, setup.steps[0], setup.model)
    t0 = time.perf_counter()
    sa = simulated_annealing(problem, problem.space.start(), max_evaluations=100_000, seed=1,
                             T=20.0, rt=0.3, NS=15, NT=5, epsilon=1e-5, no_epsilon=4)
    wall = time.perf_counter() - t0
    print(f"walk36, simulated annealing ({sa.n_evaluations} evaluations): {wall:.1f} s, objective {sa.objective:.4g}")
    return {"wall_s": round(wall, 1), "evaluations": sa.n_evaluations, "objective": sa.objective}


def main() -> None:
    if not DATA.is_dir():
        sys.exit("needs ../shared/data")
    figures = {"cores": os.cpu_count(), "load_start": os.getloadavg()}
    if "--defaults-crossovers1" in sys.argv:
        tendon = next((a.split("=", 1)[1] for a in sys.argv if a.startswith("--tendon=")), None)
        prior = next((float(a.split("=", 1)[1]) for a in sys.argv if a.startswith("--prior=")), None)
        figures["defaults_crossovers1"] = defaults_on_crossovers1(tendon, prior)
        figures["load_end"] = os.getloadavg()
        print(json.dumps(figures, default=float))
        return
    figures["ceinms09_problem"] = ceinms_problem()
    if "--quick" not in sys.argv:
        figures["shipped_setups"] = shipped_setups()
    if "--anneal" in sys.argv:
        figures["walk36_annealing"] = anneal_walk36()
    figures["load_end"] = os.getloadavg()
    figures["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    print(json.dumps(figures, default=float))


if __name__ == "__main__":
    main()
