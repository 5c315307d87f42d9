"""Calibration benchmark: the walk36 set-up (knee + ankle, 11 MTUs, c1/c2/shape/tendon slack/EMD
per MTU, strength per group; elastic tendon), nmsctl's default optimiser against CEINMS-style
simulated annealing with a 100,000-evaluation budget.

    python benchmarks/bench_calibrate.py            # default optimiser only
    python benchmarks/bench_calibrate.py --anneal   # also simulated annealing, 100k evaluations (minutes)

Prints wall time, evaluations, evaluations per second and the final objective of each; the
last line is one JSON object. Needs ../shared/data.
"""
from __future__ import annotations

import json
import resource
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SETUP = REPO / "setups" / "calibrate_gait_ceinms_rt_walk36.xml"


def main() -> None:
    from nmsctl.calibration.calibrate import build_problem, calibrate
    from nmsctl.calibration.optimizers import simulated_annealing
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    if not (REPO.parent / "shared" / "data" / "gait-ceinms-rt").is_dir():
        sys.exit("needs ../shared/data/gait-ceinms-rt")
    setup = read_calibration_setup(SETUP, results_dir="/tmp/nmsctl-bench-calibrate")
    # warm-up: JIT compilation and a first evaluation, not counted
    problem = build_problem(setup, setup.steps[0], setup.model)
    z0 = problem.space.start()
    problem.objective(np.repeat(z0[None], problem.space.size + 1, axis=0))
    t = time.perf_counter()
    problem.objective(np.repeat(z0[None], 200, axis=0))
    batch_rate = 200 / (time.perf_counter() - t)
    t = time.perf_counter()
    for _ in range(50):
        problem.objective(z0[None])
    single_rate = 50 / (time.perf_counter() - t)

    t0 = time.perf_counter()
    result = calibrate(setup)
    wall = time.perf_counter() - t0
    step = result.steps[0]
    figures = {
        "setup": SETUP.name, "n_parameters": problem.space.size, "n_mtus": len(problem.space.mtu_names),
        "frames": int(sum(t.time.size for t in problem.trials)),
        "evals_per_s_batched": round(batch_rate, 1), "evals_per_s_single": round(single_rate, 1),
        "default_wall_s": round(wall, 2), "default_evaluations": step.n_evaluations,
        "default_objective": step.objective, "start_objective": step.objective_start,
    }
    print(f"default (least squares, {step.n_evaluations} evaluations): {wall:.1f} s, objective "
          f"{step.objective_start:.4g} -> {step.objective:.4g}")
    print(f"objective evaluations per second: {batch_rate:.0f} batched, {single_rate:.0f} one at a time")
    if "--anneal" in sys.argv:
        problem = build_problem(setup, setup.steps[0], setup.model)
        t0 = time.perf_counter()
        sa = simulated_annealing(problem, problem.space.start(), max_evaluations=100_000, seed=1,
                                 T=20.0, rt=0.3, NS=15, NT=5, epsilon=1e-5, no_epsilon=4)
        sa_wall = time.perf_counter() - t0
        figures.update({"anneal_wall_s": round(sa_wall, 1), "anneal_evaluations": sa.n_evaluations,
                        "anneal_objective": sa.objective})
        print(f"simulated annealing ({sa.n_evaluations} evaluations): {sa_wall:.1f} s, objective {sa.objective:.4g}")
    figures["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
