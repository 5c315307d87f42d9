"""The README's first command, timed as a new user meets it: cold (no compiled kernels) and warm.

    python benchmarks/bench_first_command.py            # cold, then warm twice (about 3-6 min)
    python benchmarks/bench_first_command.py --warm 1   # one warm repetition

Runs the three nmsctl commands of the README's set-up line, each in a fresh process, in a
temporary folder (nothing is written in the repository):

    nmsctl calibrate setups/calibrate_example_walk36.xml -o TMP/cal
    nmsctl run setups/example_walk36.xml --model TMP/cal/gait2392_knee_ankle_r_calibrated.xml -o TMP/run
    nmsctl report setups/example_walk36.xml --results TMP/run --calibration TMP/cal -o TMP/report
        (the report only if matplotlib is installed)

*Cold*: ``NUMBA_CACHE_DIR`` points to a new, empty folder, so every compiled kernel is compiled
again, as on the first run after ``pip install``. *Warm*: the same folder again, the kernels
loaded from it. Per command: wall seconds, CPU seconds of the child (user + system,
``RUSAGE_CHILDREN``), the 1-min load average before and after, the machine's core count. The
last line is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _commands(tmp: Path, with_report: bool) -> list[tuple[str, list[str]]]:
    cal = tmp / "cal"
    cmds = [("calibrate", ["calibrate", str(REPO / "setups" / "calibrate_example_walk36.xml"), "-o", str(cal)]),
            ("run", ["run", str(REPO / "setups" / "example_walk36.xml"), "--model",
                     str(cal / "gait2392_knee_ankle_r_calibrated.xml"), "-o", str(tmp / "run")])]
    if with_report:
        cmds.append(("report", ["report", str(REPO / "setups" / "example_walk36.xml"), "--results", str(tmp / "run"),
                                "--calibration", str(cal), "-o", str(tmp / "report")]))
    return cmds


def _timed(args: list[str], env: dict, run_dir: Path) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "nmsctl", *args], env=env, cwd=run_dir, capture_output=True,
                          text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(f"nmsctl {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "load_1min": [round(load0, 2),
                                                                         round(os.getloadavg()[0], 2)]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--warm", type=int, default=2, help="warm repetitions (default 2)")
    args = ap.parse_args()
    try:
        import matplotlib  # noqa: F401

        with_report = True
    except ImportError:
        with_report = False
    figures = {"cores": os.cpu_count(), "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               "with_report": with_report, "runs": []}
    with tempfile.TemporaryDirectory(prefix="nmsctl-first-command-") as tmp:
        tmp = Path(tmp)
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba-cache"))
        for rep in range(1 + args.warm):
            kind = "cold" if rep == 0 else "warm"
            out = tmp / f"rep{rep}"
            out.mkdir()
            row = {"kind": kind}
            for name, cmd in _commands(out, with_report):
                row[name] = _timed(cmd, env, out)
            row["total_wall_s"] = round(sum(v["wall_s"] for k, v in row.items() if isinstance(v, dict)), 1)
            row["total_cpu_s"] = round(sum(v["cpu_s"] for k, v in row.items() if isinstance(v, dict)), 1)
            figures["runs"].append(row)
            print(f"{kind}: " + ", ".join(f"{k} {v['wall_s']} s wall / {v['cpu_s']} s CPU (load {v['load_1min'][0]})"
                                          for k, v in row.items() if isinstance(v, dict)), flush=True)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
