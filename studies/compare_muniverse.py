"""Side by side with muniverse-emg's convolutive BSS (FastIcaCBSS) on openhdemg's test recording.

    pip download muniverse-emg==0.1.4 --no-deps -d /tmp/mu && unzip -q -o /tmp/mu/*.whl -d /tmp/mu/whl
    pip install scikit-learn          # muniverse's spike clustering uses sklearn's KMeans
    python studies/compare_muniverse.py /tmp/mu/whl [--seconds 32.5]

Only ``muniverse/algorithms/{core,cbss}.py`` and ``muniverse/evaluation/evaluate.py`` are loaded
(under empty package objects): the package ``__init__`` pulls in pyedflib, torch and container
tools that the CBSS does not use. Both decompositions run on the same EMG with their defaults;
muniverse's units are its candidates that pass its own peel-off criterion (SIL >= 0.9, CoV of
ISI <= 0.35); RoA against the file's 5 reference units with nmsctl's matching (best lag within
±50 ms, ±0.5 ms tolerance; duplicates do not matter for the best match). Prints the figures and one JSON line.
"""
from __future__ import annotations

import importlib.util
import json
import sys
import time
import types
from pathlib import Path

import numpy as np


def load_cbss(root: Path):
    root = Path(root) / "muniverse"
    for name, sub in (("muniverse", root), ("muniverse.algorithms", root / "algorithms"),
                      ("muniverse.evaluation", root / "evaluation")):
        m = types.ModuleType(name)
        m.__path__ = [str(sub)]
        sys.modules[name] = m
    for name, file in (("muniverse.evaluation.evaluate", root / "evaluation" / "evaluate.py"),
                       ("muniverse.algorithms.core", root / "algorithms" / "core.py"),
                       ("muniverse.algorithms.cbss", root / "algorithms" / "cbss.py")):
        spec = importlib.util.spec_from_file_location(name, file)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules["muniverse.algorithms.cbss"]


def main():
    import argparse

    from nmsctl.decomposition import Decomposer, match_units
    from nmsctl.io.emg import read_emg

    ap = argparse.ArgumentParser()
    ap.add_argument("wheel_dir")
    ap.add_argument("--seconds", type=float, default=None, help="only the first seconds of the recording")
    a = ap.parse_args()
    cbss = load_cbss(Path(a.wheel_dir))
    spec = importlib.util.find_spec("openhdemg")
    rec = read_emg(Path(list(spec.submodule_search_locations)[0]) / "library" / "decomposed_test_files" / "otb_testfile.mat")
    if a.seconds:
        rec = rec.crop(0, a.seconds)
    out = {}
    t = time.perf_counter()
    ours = [u.discharges for u in Decomposer().fit(rec.emg, rec.fs).units_]
    out["nmsctl"] = {"seconds": time.perf_counter() - t, "units": len(ours)}
    print(f"nmsctl: {out['nmsctl']}", flush=True)
    t = time.perf_counter()
    model = cbss.FastIcaCBSS(verbose=False)
    res = model.fit_predict(np.ascontiguousarray(rec.emg.T, dtype=np.float64), rec.fs)
    out["muniverse"] = {"seconds": time.perf_counter() - t}
    spikes, _, scores = res  # spikes: long table (onset, duration, sample, unit_id, event_type)
    by_unit = {int(u): g["sample"].to_numpy().astype(np.int64) for u, g in spikes.groupby("unit_id")}
    sil, cov = np.asarray(scores["sil"], float), np.asarray(scores["cov_isi"], float)
    # accepted as muniverse's own peel-off criterion does: SIL >= 0.9 and CoV of ISI <= 0.35
    keep = [i for i, x in by_unit.items() if len(x) >= 10 and sil[i] >= 0.9 and cov[i] <= 0.35]
    trains = [by_unit[i] for i in keep]
    out["muniverse"]["units"] = len(trains)
    out["muniverse"]["candidates"] = len(sil)
    for name, est in (("nmsctl", ours), ("muniverse", trains)):
        pairs, _ = match_units(rec.reference, est, rec.fs) if est else ([(None, None)] * 5, None)
        out[name]["roa_reference"] = [round(ag.roa, 3) if ag is not None else 0.0 for _, ag in pairs]
    for k, v in out.items():
        print(f"{k}: {v}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
