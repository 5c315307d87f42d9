"""``nmsctl analyze track`` next to openhdemg 0.1.2's own ``tracking`` on the same files.

    nice python studies/tracking_openhdemg_crosscheck.py [--workdir /tmp/track_xcheck]

openhdemg's test recording (vastus lateralis, GR08MM1305, 32.5 s) is cut into its first and
second half, two "trials" of the same muscle with the same motor units (the ramp up and the
ramp down of one contraction). Each half is decomposed by ``nmsctl decompose``; the two results
are tracked by ``nmsctl analyze track`` and, on the openhdemg JSON files the decompositions
wrote, by openhdemg's ``tracking`` (single differential, 2-D cross-correlation, threshold
0.8, its defaults otherwise, no GUI). Because both halves come from one recording, the
decomposition of the whole recording tells which units are the same (their discharges agree
within each half): both trackers' pairs are scored against that. openhdemg needs seaborn and tkinter here (not nmsctl's
dependencies). Prints both tables, their agreement, and one JSON line.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[1]


def _openhdemg_modules():
    sys.path.insert(0, str(REPO / "tests"))
    from openhdemg_peer import load_openhdemg

    load_openhdemg()
    root = Path(importlib.util.find_spec("openhdemg").submodule_search_locations[0])
    mods = {}
    for name in ("electrodes", "plotemg", "muap", "openfiles"):
        full = f"openhdemg.library.{name}"
        if full not in sys.modules:
            s = importlib.util.spec_from_file_location(full, root / "library" / f"{name}.py")
            m = importlib.util.module_from_spec(s)
            sys.modules[full] = m
            s.loader.exec_module(m)
        mods[name] = sys.modules[full]
    return mods


def main():
    from click.testing import CliRunner

    from nmsctl.cli.main import cli
    from nmsctl.io.emg import read_emg, write_emg_hdf5

    ap = argparse.ArgumentParser()
    ap.add_argument("--workdir", default="/tmp/nmsctl_track_xcheck")
    ap.add_argument("--threshold", type=float, default=0.8)
    a = ap.parse_args()
    work = Path(a.workdir)
    work.mkdir(parents=True, exist_ok=True)
    spec = importlib.util.find_spec("openhdemg")
    rec = read_emg(Path(list(spec.submodule_search_locations)[0]) / "library" / "decomposed_test_files" / "otb_testfile.mat")
    half = rec.n_samples // 2
    runner = CliRunner()
    dirs = []
    for k, (lo, hi) in enumerate(((0, half), (half, rec.n_samples))):
        f = work / f"half{k}.h5"
        out = work / f"half{k}_dec"
        if not (out / "decomposition.h5").is_file():
            write_emg_hdf5(f, rec.emg[lo:hi], rec.fs, grid=rec.grid, muscle="vastus_lateralis")
            r = runner.invoke(cli, ["decompose", "--emg", str(f), "-o", str(out)])
            assert r.exit_code == 0, r.output
        dirs.append(out)
    t0 = time.perf_counter()
    r = runner.invoke(cli, ["analyze", "track", str(dirs[0]), str(dirs[1]), "-o", str(work / "track"),
                            "--threshold", str(a.threshold)])
    t_ours = time.perf_counter() - t0
    assert r.exit_code == 0, r.output
    ours = pd.read_csv(work / "track" / "tracking.csv", comment="#")
    full = pd.read_csv(work / "track" / "tracking_similarity.csv", comment="#")
    print(r.output.strip())
    mods = _openhdemg_modules()
    files = [mods["openfiles"].emg_from_json(str(next(d.glob("*_openhdemg.json")))) for d in dirs]
    t0 = time.perf_counter()
    theirs = mods["muap"].tracking(files[0], files[1], firings="all", derivation="sd", timewindow=50,
                                   threshold=a.threshold, matrixcode="GR08MM1305", orientation=180,
                                   exclude_belowthreshold=True, filter=True, multiprocessing=False, show=False,
                                   gui=False)
    t_theirs = time.perf_counter() - t0
    theirs = theirs.astype({"MU_file1": int, "MU_file2": int, "XCC": float})
    p_ours = {(int(x), int(y)) for x, y in zip(ours.unit_a, ours.unit_b)}
    p_theirs = {(int(x), int(y)) for x, y in zip(theirs.MU_file1, theirs.MU_file2)}
    both = p_ours & p_theirs
    sim_of = {(int(x), int(y)): float(s) for x, y, s in zip(full.unit_a, full.unit_b, full.similarity)}
    xcc_ours_at_theirs = [sim_of[p] for p in sorted(p_theirs)]
    xcc_theirs = [float(v) for v in theirs.sort_values(["MU_file1", "MU_file2"]).XCC]
    print("nmsctl pairs:", sorted(p_ours))
    print("openhdemg pairs:", sorted(p_theirs))
    print(f"common {len(both)}, only nmsctl {sorted(p_ours - p_theirs)}, only openhdemg {sorted(p_theirs - p_ours)}")
    for p, xo, xt in zip(sorted(p_theirs), xcc_ours_at_theirs, xcc_theirs):
        print(f"  {p}: openhdemg XCC {xt:.3f}, nmsctl similarity {xo:.3f}")
    # identities from the decomposition of the whole recording: a unit of a half is the unit of
    # the whole whose discharges inside that half agree with it at RoA >= 0.8 (same recording,
    # so the discharges can be compared); a tracked pair is correct when both halves' units are
    # the same unit of the whole
    from nmsctl.decomposition import match_units
    from nmsctl.io.analysis_io import read_decomposition_dir

    whole_dir = work / "whole_dec"
    if not (whole_dir / "decomposition.h5").is_file():
        f = work / "whole.h5"
        write_emg_hdf5(f, rec.emg, rec.fs, grid=rec.grid, muscle="vastus_lateralis")
        r = runner.invoke(cli, ["decompose", "--emg", str(f), "-o", str(whole_dir)])
        assert r.exit_code == 0, r.output
    whole = read_decomposition_dir(whole_dir)[0].discharges
    ident = []
    for k, (lo, hi) in enumerate(((0, half), (half, rec.n_samples))):
        units = read_decomposition_dir(dirs[k])[0].discharges
        part = [w[(w >= lo) & (w < hi)] - lo for w in whole]
        _, mat = match_units(units, part, rec.fs)
        ident.append([int(mat[i].argmax()) if mat[i].max() >= 0.8 else -1 for i in range(len(units))])
    both = set(i for i in ident[0] if i >= 0) & set(i for i in ident[1] if i >= 0)

    def judge(pairs):
        correct = sum(1 for a, b in pairs if ident[0][a] >= 0 and ident[0][a] == ident[1][b])
        judged = sum(1 for a, b in pairs if ident[0][a] >= 0 or ident[1][b] >= 0)
        return {"pairs": len(pairs), "correct": correct, "judged": judged, "units_of_whole_in_both": len(both)}

    scores = {"nmsctl": judge(p_ours), "openhdemg": judge(p_theirs)}
    print(f"identities (unit of the whole recording) half 0: {ident[0]}, half 1: {ident[1]}")
    print(f"units of the whole found in both halves: {len(both)}; nmsctl {scores['nmsctl']}, "
          f"openhdemg {scores['openhdemg']}")
    out = {"units": [int(full.unit_a.max()) + 1, int(full.unit_b.max()) + 1], "scores": scores,
           "identities": ident,
           "nmsctl_pairs": sorted(map(list, p_ours)), "openhdemg_pairs": sorted(map(list, p_theirs)),
           "common": len(both), "nmsctl_s": round(t_ours, 2), "openhdemg_s": round(t_theirs, 2),
           "openhdemg_xcc": xcc_theirs, "nmsctl_similarity_at_openhdemg_pairs": xcc_ours_at_theirs,
           "corr_similarity": float(np.corrcoef(xcc_ours_at_theirs, xcc_theirs)[0, 1]) if len(both) > 2 else None}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
