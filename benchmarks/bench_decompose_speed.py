"""Speed of ``nmsctl decompose`` against another commit in the same run, and peak memory.

The speed is a ratio against a baseline commit; the memory that of a 4-grid decomposition.

    nice python benchmarks/bench_decompose_speed.py [--baseline REV] [--repeats 2] [--memory]

* ``speed``: openhdemg's real recording (64 channels, 32.5 s) decomposed by this checkout and by
  ``--baseline`` (default ``HEAD~1``; checked out with ``git worktree`` into a temporary folder),
  alternately, each in a fresh subprocess with the same BLAS threads (``--threads``, default 1:
  on a shared machine one thread is the reproducible setting); the median wall times, their
  ratio, the units found and the 1-minute load average before every run. A ratio is what can be
  compared across runs on a machine whose other load changes.
* ``memory``: 4 simulated grids x 64 channels x 60 s (``nmsctl simulate hdemg`` then
  ``nmsctl decompose`` of a 4-grid setup) in a subprocess: its peak resident memory (max RSS of
  the child, data included) against the 4 GB requirement, and the wall time.

The last line is one JSON object.
"""
from __future__ import annotations

import argparse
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

CHILD = r"""
import json, sys, time, importlib.util
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from nmsctl.decomposition import Decomposer
from nmsctl.io.emg import read_emg
spec = importlib.util.find_spec("openhdemg")
rec = read_emg(Path(list(spec.submodule_search_locations)[0]) / "library" / "decomposed_test_files" / "otb_testfile.mat")
t0 = time.perf_counter(); c0 = time.process_time()
d = Decomposer(n_threads=int(sys.argv[2])).fit(rec.emg, rec.fs)
print("RESULT " + json.dumps({"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                              "n_units": len(d.units_), "n_candidates": d.n_candidates_}))
"""


def _run_child(src_dir, threads):
    load = os.getloadavg()[0]
    p = subprocess.run([sys.executable, "-c", CHILD, str(src_dir), str(threads)], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(src_dir)})
    line = next((ln for ln in p.stdout.splitlines()[::-1] if ln.startswith("RESULT ")), None)
    if line is None:
        raise RuntimeError(p.stderr.strip().splitlines()[-1] if p.stderr.strip() else "child failed")
    out = json.loads(line[7:])
    out["load_1min_before"] = round(load, 2)
    return out


def speed(baseline, repeats, threads):
    """Time the real recording by the baseline and this checkout, alternately."""
    tmp = Path(tempfile.mkdtemp(prefix="nmsctl_baseline_"))
    wt = tmp / "tree"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(wt), baseline], check=True,
                   capture_output=True)
    try:
        rev = subprocess.run(["git", "-C", str(wt), "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
        runs = {"current": [], "baseline": []}
        for _ in range(repeats):
            runs["baseline"].append(_run_child(wt, threads))
            runs["current"].append(_run_child(REPO, threads))
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(wt)], capture_output=True)
    med = {k: statistics.median(r["wall_s"] for r in v) for k, v in runs.items()}
    return {"baseline_rev": rev, "threads": threads, "runs": runs, "median_wall_s": med,
            "ratio_current_over_baseline": round(med["current"] / med["baseline"], 3)}


def memory(threads):
    """Peak memory of decomposing 4 simulated grids x 64 channels x 60 s in one setup."""
    tmp = Path(tempfile.mkdtemp(prefix="nmsctl_mem_"))
    grids = []
    for k in range(4):
        f = tmp / f"g{k}.h5"
        subprocess.run([sys.executable, "-m", "nmsctl", "-q", "simulate", "hdemg", "-o", str(f), "--duration", "60",
                        "--ramp", "5", "--seed", str(50 + k), "--muscle", f"m{k}"], check=True, capture_output=True)
        grids.append(f)
    setup = tmp / "setup.xml"
    setup.write_text("<nmsctlDecompose version=\"1\">\n  <resultsDirectory>out</resultsDirectory>\n"
                     f"  <parameters><threads>{threads}</threads></parameters>\n"
                     + "".join(f"  <grid name=\"g{k}\" muscle=\"m{k}\"><file>{g.name}</file></grid>\n" for k, g in enumerate(grids))
                     + "</nmsctlDecompose>\n")
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "nmsctl", "-q", "decompose", str(setup)], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {"exit_code": p.returncode, "wall_s": round(wall, 1), "peak_rss_mb": round(rss), "within_4gb": rss < 4096,
            "load_1min_before": round(load, 2), "grids": 4, "channels": 64, "seconds": 60}


def main(argv=None):
    """Run the cases and print the figures; the last line is JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="HEAD~1")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--memory", action="store_true", help="also the 4 x 64 channels x 60 s memory case")
    ap.add_argument("--no-speed", action="store_true")
    a = ap.parse_args(argv)
    out = {"cpus": os.cpu_count()}
    if not a.no_speed:
        out["speed"] = speed(a.baseline, a.repeats, a.threads)
        s = out["speed"]
        print(f"real recording, {a.threads} thread(s): current {s['median_wall_s']['current']:.1f} s, baseline "
              f"{s['baseline_rev']} {s['median_wall_s']['baseline']:.1f} s: ratio {s['ratio_current_over_baseline']}; "
              f"units {[r['n_units'] for r in s['runs']['current']]} vs {[r['n_units'] for r in s['runs']['baseline']]}; "
              f"loads {[r['load_1min_before'] for v in s['runs'].values() for r in v]}", flush=True)
    if a.memory:
        out["memory"] = memory(a.threads)
        m = out["memory"]
        print(f"4 x 64 ch x 60 s: {m['wall_s']} s, peak {m['peak_rss_mb']} MB (within 4 GB: {m['within_4gb']}), "
              f"load {m['load_1min_before']}", flush=True)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
