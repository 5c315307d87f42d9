"""Start-up and first-run costs of the commands a new user types first.

Times, as whole processes (what a user waits for):

- ``nmsctl --help`` and ``nmsctl run setups/example_walk.xml --check`` (import cost only), N runs
  each, minimum and median, wall and CPU;
- the README's first command's calibration (``nmsctl calibrate setups/calibrate_example_walk36.xml``)
  and held-out run, cold (an empty numba cache: every kernel compiled) and warm (the cache that
  cold run filled), wall and CPU.

    python benchmarks/bench_startup.py              # all of it (the cold run compiles: minutes)
    python benchmarks/bench_startup.py --no-cold    # start-up and warm runs only
    python benchmarks/bench_startup.py --runs 10    # more start-up repetitions

The 1-minute load average before and after each figure and the number of cores are printed with
it: on a shared 2-core machine wall time is what a user waits, CPU time what the work costs.
The last line is one JSON object.
"""
from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _timed(cmd: list[str], env: dict[str, str]) -> dict[str, float]:
    """Run ``cmd`` once; wall and CPU seconds of the child, the load before and after."""
    load0 = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, cwd=REPO, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "load_before": load0, "load_after": os.getloadavg()[0]}


def _repeated(cmd: list[str], env: dict[str, str], runs: int) -> dict[str, float]:
    """``runs`` timings of ``cmd``: minimum and median of wall and CPU, the load range."""
    times = [_timed(cmd, env) for _ in range(runs)]
    walls = [t["wall_s"] for t in times]
    cpus = [t["cpu_s"] for t in times]
    loads = [t["load_before"] for t in times] + [t["load_after"] for t in times]
    return {"runs": runs, "wall_min_s": min(walls), "wall_median_s": statistics.median(walls),
            "cpu_min_s": min(cpus), "cpu_median_s": statistics.median(cpus),
            "load_min": min(loads), "load_max": max(loads)}


def main(argv: list[str]) -> None:
    runs = int(argv[argv.index("--runs") + 1]) if "--runs" in argv else 5
    cold = "--no-cold" not in argv
    nmsctl = [sys.executable, "-m", "nmsctl"]
    out: dict[str, object] = {"cores": os.cpu_count()}
    with tempfile.TemporaryDirectory(prefix="nmsctl-bench-startup-") as tmp:
        env = dict(os.environ)
        out["help"] = _repeated([*nmsctl, "--help"], env, runs)
        out["run_check"] = _repeated([*nmsctl, "run", "setups/example_walk.xml", "--check"], env, runs)
        for key in ("help", "run_check"):
            f = out[key]
            print(f"{key}: wall min {f['wall_min_s']:.3f} s, median {f['wall_median_s']:.3f} s; CPU min "
                  f"{f['cpu_min_s']:.3f} s, median {f['cpu_median_s']:.3f} s ({runs} runs, load "
                  f"{f['load_min']:.2f}-{f['load_max']:.2f})", file=sys.stderr)
        # The README's first command, with a cache of its own: cold fills it, warm reuses it.
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "numba"))
        cal = [*nmsctl, "-q", "calibrate", "setups/calibrate_example_walk36.xml", "-o", str(Path(tmp) / "cal")]
        model = Path(tmp) / "cal" / "gait2392_knee_ankle_r_calibrated.xml"
        run = [*nmsctl, "-q", "run", "setups/example_walk36.xml", "--model", str(model), "-o", str(Path(tmp) / "run")]
        phases = (["cold", "warm"] if cold else ["warm"])
        if not cold:  # warm needs a filled cache: fill it untimed
            subprocess.run(cal, env=env, cwd=REPO, capture_output=True, check=True)
            subprocess.run(run, env=env, cwd=REPO, capture_output=True, check=True)
        for phase in phases:
            for name, cmd in (("calibrate", cal), ("run", run)):
                f = _timed(cmd, env)
                out[f"{name}_{phase}"] = f
                print(f"{name} ({phase}): {f['wall_s']:.1f} s wall, {f['cpu_s']:.1f} s CPU (load "
                      f"{f['load_before']:.2f} -> {f['load_after']:.2f})", file=sys.stderr)
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
