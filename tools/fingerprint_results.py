"""Fingerprint the results of every shipped setup, to check that a refactoring changed no number.

    python tools/fingerprint_results.py OUT.json            # run everything, write the fingerprints
    python tools/fingerprint_results.py OUT.json --compare BEFORE.json   # ... and compare

The setups, models and example data are copied into a temporary workspace (so their
``../results`` land there, never in the repository), ``../shared/data`` is linked beside it, the
three-muscle ankle example is simulated, decomposed and analysed first (its runs read those
files), and then every setup of ``setups/`` runs through ``nmsctl batch`` (which orders the runs
of calibrated models after their calibrations). Every numeric array the results hold is hashed
(SHA-256 of its bytes): each HDF5 dataset, the data rows of every ``.sto``/``.csv`` (headers hold
provenance and are skipped), and the calibration's parameter values. Two runs of the same code
on the same machine give identical fingerprints; ``--compare`` prints every array that differs
and exits 1 if any does. Setups whose data are absent are recorded as failed, not compared.
The last line printed is one JSON object (counts).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py

REPO = Path(__file__).resolve().parents[1]


def _nmsctl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "nmsctl", "-q", *args], cwd=cwd, capture_output=True, text=True)


def _hash_h5(path: Path) -> dict[str, str]:
    out: dict[str, str] = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            data = obj[()]
            if getattr(data, "dtype", None) is not None and data.dtype.kind in "OSU":
                # strings: their text (an object array's bytes are pointers)
                raw = json.dumps([v.decode() if isinstance(v, bytes) else str(v) for v in data.ravel()]).encode()
            else:
                raw = data.tobytes() if hasattr(data, "tobytes") else repr(data).encode()
            out[f"{path.name}:{name}"] = hashlib.sha256(raw).hexdigest()

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return out


def _hash_table(path: Path) -> str:
    lines = path.read_text(errors="replace").splitlines()
    start = next((i + 1 for i, line in enumerate(lines) if line.strip().lower() == "endheader"), 0)
    body = [line for line in lines[start:] if not line.startswith("#")]
    return hashlib.sha256("\n".join(body).encode()).hexdigest()


def _fingerprint_dir(results: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    for path in sorted(results.rglob("*")):
        rel = str(path.relative_to(results))
        if path.suffix == ".h5":
            out.update({f"{rel}:{k.split(':', 1)[1]}": v for k, v in _hash_h5(path).items()})
        elif path.suffix in (".sto", ".mot", ".csv") and "report" not in path.parts:
            out[rel] = _hash_table(path)
        elif path.name == "calibration.json":
            cal = json.loads(path.read_text())
            values = [step.get("parameters") for step in cal.get("steps", [])]
            out[rel + ":parameters"] = hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()
    return out


def run_all(workspace: Path) -> dict[str, dict[str, str]]:
    """Run every shipped setup inside ``workspace``; fingerprints per results directory."""
    repo = workspace / "repo"
    for name in ("setups", "models", "example_data"):
        shutil.copytree(REPO / name, repo / name, ignore=shutil.ignore_patterns("__pycache__"))
    if (REPO.parent / "shared").exists():
        os.symlink(REPO.parent / "shared", workspace / "shared")
    ankle = repo / "results" / "ankle_example"
    steps = [("simulate", "ankle", "-o", str(ankle / "data")),
             ("decompose", "setups/ankle_decompose.xml"),
             ("decompose", "setups/decompose_example.xml"),
             ("analyze", "units", str(ankle / "decomposition"), "-o", str(ankle / "units")),
             ("analyze", "twitch", str(ankle / "decomposition"), "--properties",
              str(ankle / "units" / "unit_properties.csv"), "-o", str(ankle / "twitch"))]
    for step in steps:
        r = _nmsctl(*step, cwd=repo)
        if r.returncode != 0:
            print(f"{' '.join(step)}: exit {r.returncode}: {r.stderr.strip()[-500:]}", file=sys.stderr)
    setups = sorted(str(p.relative_to(repo)) for p in (repo / "setups").glob("*.xml")
                    if "nmsctlDecompose" not in p.read_text())
    summary = workspace / "batch_summary.json"
    _nmsctl("batch", *setups, "-j", "2", "--summary", str(summary), cwd=repo)
    status = {Path(s["setup"]).name if "setup" in s else k: s for k, s in _summary_items(summary)}
    prints = {"_status": {k: v.get("status", "?") for k, v in status.items()}}
    for results in sorted((repo / "results").rglob("*")):
        if results.is_dir() and ((results / "metrics.json").exists() or (results / "calibration.json").exists()
                                 or (results / "decomposition.h5").exists() or (results / "unit_properties.csv").exists()
                                 or (results / "mu_twitch.sto").exists() or (results / "truth.json").exists()):
            prints[str(results.relative_to(repo / "results"))] = _fingerprint_dir(results)
    return prints


def _summary_items(path: Path):
    if not path.exists():
        return []
    data = json.loads(path.read_text())
    items = data.get("setups", data) if isinstance(data, dict) else data
    if isinstance(items, dict):
        return list(items.items())
    return [(str(i), s) for i, s in enumerate(items)]


def compare(before: dict, after: dict) -> int:
    """Print every difference; the number of differing or missing arrays."""
    bad = 0
    for key in sorted(set(before) | set(after)):
        if key == "_status":
            continue
        b, a = before.get(key, {}), after.get(key, {})
        for name in sorted(set(b) | set(a)):
            if b.get(name) != a.get(name):
                bad += 1
                print(f"differs: {key}/{name}", file=sys.stderr)
    return bad


def main(argv: list[str]) -> int:
    out = Path(argv[0])
    with tempfile.TemporaryDirectory(prefix="nmsctl-fingerprint-") as tmp:
        prints = run_all(Path(tmp))
    out.write_text(json.dumps(prints, indent=1, sort_keys=True))
    n_arrays = sum(len(v) for k, v in prints.items() if k != "_status")
    result = {"results_directories": len(prints) - 1, "arrays": n_arrays,
              "setups_failed": sorted(k for k, v in prints["_status"].items() if v not in ("ok", "skipped"))}
    code = 0
    if "--compare" in argv:
        before = json.loads(Path(argv[argv.index("--compare") + 1]).read_text())
        result["differing"] = compare(before, prints)
        code = 1 if result["differing"] else 0
    print(json.dumps(result))
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
