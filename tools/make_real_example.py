"""Cut the real embedded example from CEINMS-RT's walk36 trial (Apache-2.0).

Writes ``example_data/walk36/`` (emg.sto, ik.sto, id.sto: 6-22 s of treadmill walking at
3.6 km/h, 100 Hz, right leg; only the columns the example uses), the licence and an attribution
file. Deterministic: the same source gives the same bytes.

    python tools/make_real_example.py [--source ../shared/data/gait-ceinms-rt] [--start 6 --end 22]
"""
from __future__ import annotations

import argparse
import hashlib
import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FILES = {  # source file -> (output name, columns kept besides time)
    "emgFilt.sto": ("emg.sto", None),  # all 9 envelope channels
    "ik.sto": ("ik.sto", ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"]),
    "id.sto": ("id.sto", ["hip_flexion_r_moment", "knee_angle_r_moment", "ankle_angle_r_moment"]),
}


def _cut(src: Path, dst: Path, keep, start: float, end: float) -> int:
    lines = src.read_text().splitlines()
    h = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    header, labels = lines[:h + 1], [c.strip() for c in lines[h + 1].split("\t") if c.strip()]
    cols = list(range(len(labels))) if keep is None else [0] + [labels.index(k) for k in keep]
    rows = []
    for ln in lines[h + 2:]:
        v = [c.strip() for c in ln.split("\t") if c.strip()]
        if v and start - 1e-9 <= float(v[0]) <= end + 1e-9:
            rows.append("\t".join(v[c] for c in cols))
    out = []
    for ln in header:  # keep the original header, with the new sizes
        if ln.startswith("nRows="):
            ln = f"nRows={len(rows)}"
        elif ln.startswith("nColumns="):
            ln = f"nColumns={len(cols)}"
        out.append(ln)
    out.append("\t".join(labels[c] for c in cols))
    dst.write_text("\n".join(out + rows) + "\n")
    return len(rows)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", type=Path, default=REPO.parent / "shared" / "data" / "gait-ceinms-rt")
    ap.add_argument("--start", type=float, default=6.0)
    ap.add_argument("--end", type=float, default=22.0)
    args = ap.parse_args(argv)
    out = REPO / "example_data" / "walk36"
    out.mkdir(parents=True, exist_ok=True)
    sums = []
    for name, (dst_name, keep) in FILES.items():
        src = args.source / "walk36" / name
        n = _cut(src, out / dst_name, keep, args.start, args.end)
        sums.append(f"{dst_name}: {n} rows from walk36/{name} "
                    f"(source SHA-256 {hashlib.sha256(src.read_bytes()).hexdigest()})")
    shutil.copyfile(args.source / "LICENSE-Apache-2.0.txt", out / "LICENSE-Apache-2.0.txt")
    (out / "ATTRIBUTION.md").write_text(
        "# walk36 excerpt: attribution\n\n"
        f"{args.start:g}-{args.end:g} s of trial `walk36` (treadmill walking at 3.6 km/h, subject 06, right leg,\n"
        "100 Hz) from the CEINMS-RT project's LowerLimbModel repository, licensed Apache-2.0\n"
        "(`LICENSE-Apache-2.0.txt`, copied unchanged). Original data: subject 06 of a locomotion study,\n"
        "Zenodo doi:10.5281/zenodo.6457662; OpenSim gait2392 model.\n\n"
        "Changes: rows outside the time window and unused columns removed, nRows/nColumns updated,\n"
        "values unchanged (text copied as is). Regenerate: `python tools/make_real_example.py`.\n\n"
        "- `emg.sto`: normalised EMG linear envelopes, 9 channels.\n"
        "- `ik.sto`: OpenSim IK joint angles (degrees) of hip flexion, knee and ankle.\n"
        "- `id.sto`: OpenSim inverse-dynamics moments (N·m) of the same coordinates.\n\n"
        + "\n".join(f"- {s}" for s in sums) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
