"""Properties of the 5 reference units of openhdemg's test recording: nmsctl next to openhdemg.

    python studies/compare_openhdemg_units.py

openhdemg 0.1.2's own functions (compute_dr, compute_thresholds, compute_covisi, compute_sil,
compute_pnr, mle_cv_est) are called on the same discharges, force and sources (loaded as in
tests/openhdemg_peer.py). Prints a Markdown table, "ours / openhdemg" per cell.
"""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from cases import openhdemg_testfile  # noqa: E402
from openhdemg_peer import load_openhdemg  # noqa: E402

from nmsctl.analysis.units import conduction_velocity, double_differential, plateau_from_force, unit_properties  # noqa: E402
from nmsctl.io.emg import read_emg  # noqa: E402

rec = read_emg(openhdemg_testfile())
an, tools, mt = load_openhdemg()
f = rec.force
pl = plateau_from_force(f, rec.fs)
df = unit_properties(rec.reference, rec.fs, emg=rec.emg, grid=rec.grid, force=f, mvc=100.0, plateau=pl,
                     sources=rec.reference_sources.T)
emgfile = {"NUMBER_OF_MUS": 5, "MUPULSES": [np.asarray(r) for r in rec.reference], "REF_SIGNAL": pd.DataFrame(f),
           "FSAMP": rec.fs, "IPTS": pd.DataFrame(rec.reference_sources), "EMG_LENGTH": rec.n_samples}
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    dr = an.compute_dr(emgfile, start_steady=pl[0], end_steady=pl[1])
    th = an.compute_thresholds(emgfile, mvc=100.0)
    cov = an.compute_covisi(emgfile, start_steady=pl[0], end_steady=pl[1])
lag = int(df.source_lag[0])
pulses = [np.asarray(r) + lag for r in rec.reference]
sil = [mt.compute_sil(emgfile["IPTS"][k], pulses[k]) for k in range(5)]
pnr = [mt.compute_pnr(emgfile["IPTS"][k], pulses[k], rec.fs) for k in range(5)]
cvo = []
for k in range(5):
    c = conduction_velocity(df.attrs["templates"][k], rec.grid, rec.fs)
    dd = double_differential(df.attrs["templates"][k], rec.grid)[c["cv_line"], c["cv_first"]:c["cv_first"] + c["cv_channels"]]
    d0 = np.mean([np.argmax(np.correlate(dd[j + 1], dd[j], "full")) - (dd.shape[1] - 1) for j in range(len(dd) - 1)])
    cvo.append(abs(mt.mle_cv_est(dd, float(d0), rec.grid.ied_mm, rec.fs)[0]))
print(f"plateau {pl[0] / rec.fs:.2f}-{pl[1] / rec.fs:.2f} s (force >= 90 % of its maximum); discharges {lag:+d} samples "
      "to the source peaks for SIL/PNR")
cols = [("DR all (Hz)", df.rate_all_hz, dr.DR_all), ("DR rec", df.rate_rec_hz, dr.DR_rec),
        ("DR derec", df.rate_derec_hz, dr.DR_derec), ("DR plateau", df.rate_plateau_hz, dr.DR_all_steady),
        ("CoV ISI all (%)", df.cov_isi_all_pct, cov.COVisi_all), ("CoV ISI plateau", df.cov_isi_plateau_pct, cov.COVisi_steady),
        ("RT (% MVC)", df.rt_pct_max, th.rel_RT), ("DERT", df.dert_pct_max, th.rel_DERT),
        ("SIL", df.sil_centroid, sil), ("PNR (dB)", df.pnr_db, pnr), ("CV (m/s)", df.cv_m_s, cvo)]
print("| unit | " + " | ".join(c[0] for c in cols) + " | MUAP p2p (µV), row/col |")
print("|---" * (len(cols) + 2) + "|")
for k in range(5):
    cells = [f"{float(np.asarray(a)[k]):.2f} / {float(np.asarray(b)[k]):.2f}" for _, a, b in cols]
    print(f"| {k} | " + " | ".join(cells) + f" | {df.p2p_max_uv[k]:.0f}, {int(df.peak_row[k])}/{int(df.peak_column[k])} |")
print("max |difference|: " + ", ".join(f"{n} {np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))):.3g}" for n, a, b in cols))
