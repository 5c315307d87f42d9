"""What nmsctl reads from a real Vicon Nexus C3D, against Nexus' own CSV export of the same analogs.

    python tools/c3d_crosscheck.py            # needs ../shared/data/c3d-delsys-pyomeca

Every analog channel of ``markers_analogs.c3d`` (38 channels, 2 kHz, Delsys Trigno EMG) read by
:func:`nmsctl.io.c3d.read_c3d_analogs` is matched to its column of ``analogs_nexus_export.csv`` by
device and channel name (the C3D's ``ANALOG:DESCRIPTIONS`` ``"<device>::<sensor> [..]"`` and the part
of its label after the first ``.``, against the export's device row ``"Imported <device> - <sensor>"``
and channel row), and its time by the export's Frame and Sub Frame:
``(frame - 1) / 100 + sub_frame / 2000`` s. Per channel: the largest absolute difference over every
sample, and the largest difference relative to the export's rounding (half a unit of the last digit
each value is printed with: Nexus prints 6 significant digits, fewer for small values): <= 1 means
equal to the export's precision. Prints a Markdown table, then one JSON line.
"""
from __future__ import annotations

import csv
import json
import sys
from decimal import Decimal
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nmsctl.io.c3d import read_c3d_analogs  # noqa: E402

DATA = REPO.parent / "shared" / "data" / "c3d-delsys-pyomeca"


def _half_ulp(text: str) -> float:
    """Half a unit of the last printed digit of a number written as text ("-2.61E-05" -> 5e-08)."""
    exp = Decimal(text.strip()).as_tuple().exponent
    return 0.5 * 10.0 ** int(exp)


def read_export(path: Path):
    """The export's (device, channel) per column, the sample times and the values with their rounding."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    rate = float(rows[1][0])
    devices, current = [], ""
    for cell in rows[2]:
        current = cell.strip() or current
        devices.append(current)
    names = [c.strip() for c in rows[3]]
    data = [r for r in rows[5:] if r and r[0].strip()]
    frame = np.array([int(r[0]) for r in data])
    sub = np.array([int(r[1]) for r in data])
    cols = list(range(2, len(names)))
    values = np.array([[float(r[j]) for j in cols] for r in data])
    ulp = np.array([[_half_ulp(r[j]) for j in cols] for r in data])
    keys = [(devices[j], names[j]) for j in cols]
    return keys, frame, sub, rate, values, ulp


def c3d_key(label: str, description: str) -> tuple[str, str]:
    """The export's (device, channel) of a C3D channel."""
    device, _, rest = description.partition("::")
    sensor = rest.split(" [")[0]
    return f"Imported {device} - {sensor}", label.split(".", 1)[1]


def crosscheck(data_dir: Path = DATA) -> dict:
    """Per-channel comparison (see the module docstring)."""
    a = read_c3d_analogs(data_dir / "markers_analogs.c3d")
    keys, frame, sub, rate, values, ulp = read_export(data_dir / "analogs_nexus_export.csv")
    t_export = (frame - 1) / a.point_rate + sub / rate
    out = {"n_samples": int(a.table.time.size), "n_export_rows": int(frame.size),
           "max_time_difference_s": float(np.max(np.abs(t_export - a.table.time))) if frame.size == a.table.time.size
           else None, "analog_rate_hz": a.analog_rate, "channels": {}}
    index = {k: j for j, k in enumerate(keys)}
    for j, (label, desc) in enumerate(zip(a.table.labels, a.descriptions, strict=True)):
        k = c3d_key(label, desc)
        col = index[k]
        diff = np.abs(a.table.data[:, j] - values[:, col])
        out["channels"][label] = {
            "export_column": f"{k[0]} / {k[1]}", "stored_unit": a.stored_units[j],
            "max_abs_diff_v": float(diff.max()),
            "max_diff_over_rounding": float(np.max(diff / ulp[:, col])),
            "peak_abs_v": float(np.max(np.abs(values[:, col]))),
        }
    out["matched_columns"] = len(out["channels"])
    out["export_columns"] = len(keys)
    return out


def markdown(res: dict) -> str:
    lines = ["| C3D label | Nexus export column | unit | max \\|value\\| (V) | max \\|Δ\\| (V) "
             "| max \\|Δ\\| / export rounding |",
             "|---|---|---|---|---|---|"]
    for lab, c in res["channels"].items():
        lines.append(f"| {lab} | {c['export_column']} | {c['stored_unit']} | {c['peak_abs_v']:.3g} | "
                     f"{c['max_abs_diff_v']:.2g} | {c['max_diff_over_rounding']:.3f} |")
    return "\n".join(lines)


def main() -> None:
    res = crosscheck()
    print(markdown(res))
    worst = max(res["channels"].values(), key=lambda c: c["max_diff_over_rounding"])
    print(json.dumps({"channels": res["matched_columns"], "export_columns": res["export_columns"],
                      "n_samples": res["n_samples"], "max_time_difference_s": res["max_time_difference_s"],
                      "max_abs_diff_v": max(c["max_abs_diff_v"] for c in res["channels"].values()),
                      "worst_diff_over_rounding": worst["max_diff_over_rounding"]}))


if __name__ == "__main__":
    main()
