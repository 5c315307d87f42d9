"""Units that are not units: `nmsctl analyze units` says why a value is missing and flags
implausible units by the criteria docs/analyze.md lists (the table's ``flags`` column, a warning
with counts and the worst value, and the report's units table)."""
from __future__ import annotations

import re

import h5py
import numpy as np
import pandas as pd
import pytest
from analyze_cases import FS, decompose, run, write_recording
from conftest import REPO

from nmsctl.analysis.units import FLAG_CRITERIA, unit_properties


def read_props(folder):
    """unit_properties.csv, ``flags`` and ``missing`` as text (empty: none)."""
    props = pd.read_csv(folder / "unit_properties.csv", comment="#", dtype={"flags": str, "missing": str})
    props[["flags", "missing"]] = props[["flags", "missing"]].fillna("")
    return props


def steady_units(rng, n_units, dur=10.0, rate=10.0, cov=0.15):
    """Discharge samples of units firing steadily (Gaussian intervals, CoV ``cov``) over ``dur`` s."""
    out = []
    for _ in range(n_units):
        isi = np.clip(rng.normal(1.0 / rate, cov / rate, int(2 * dur * rate)), 0.02, None)
        t = 0.2 + np.cumsum(isi)
        out.append(np.round(t[t < dur - 0.2] * FS).astype(np.int64))
    return out


def expected_flags(discharges, fs, sil_centroid=None):
    """The criteria of docs/analyze.md, written out here: steady firing without a plateau is the
    intervals shorter than 0.5 s; CoV with ddof 1; rate = mean of 1 / interval."""
    out = []
    for k, d in enumerate(discharges):
        isi = np.diff(np.sort(d)) / fs
        steady = isi[isi < 0.5]
        f = []
        if len(d) < 30:
            f.append("few_discharges")
        if len(steady) >= 2 and 100 * np.std(steady, ddof=1) / np.mean(steady) > 50:
            f.append("irregular")
        if len(steady) >= 1 and np.mean(1 / steady) < 4:
            f.append("rate_low")
        if len(steady) >= 1 and np.mean(1 / steady) > 50:
            f.append("rate_high")
        if sil_centroid is not None and sil_centroid[k] < 0.9:
            f.append("low_sil")
        out.append(";".join(f))
    return out


def test_flags_follow_the_documented_criteria(rng):
    n = int(10 * FS)
    good = steady_units(rng, 4)
    gappy = np.sort(rng.choice(good[0], size=len(good[0]) // 3, replace=False))  # two thirds missed
    few = good[1][:19]
    fast = np.arange(100, n, int(FS / 60))  # 60 Hz, regular
    slow = np.arange(100, n, int(FS / 3))   # 3 Hz, regular
    units = good + [gappy, few, fast, slow]
    df = unit_properties(units, FS)
    assert list(df["flags"]) == expected_flags(units, FS)
    assert list(df["flags"][4:]) == ["irregular", "few_discharges", "rate_high", "rate_low"]
    assert not any(df["flags"][:4])


def test_docs_list_every_flag_and_its_threshold():
    doc = (REPO / "docs" / "analyze.md").read_text()
    for name, (column, op, limit, _) in FLAG_CRITERIA.items():
        row = [ln for ln in doc.splitlines() if ln.startswith(f"| `{name}` |")]
        assert row, f"docs/analyze.md has no row for the flag {name}"
        assert f"`{column}` {op} {limit:g}" in row[0], row[0]


@pytest.fixture(scope="module")
def no_force(tmp_path_factory):
    """A recording without a force channel, decomposed by `nmsctl decompose`."""
    root = tmp_path_factory.mktemp("noforce")
    rec = write_recording(root / "rec.h5", force=False)
    return decompose(rec, root / "dec")


def test_missing_thresholds_say_why(no_force, tmp_path):
    r = run("analyze", "units", no_force, "-o", tmp_path / "u")
    warn = [ln for ln in r.output.splitlines() if ln.startswith("warning:") and "no force channel" in ln]
    assert len(warn) == 1 and "rt_*, dert_*" in warn[0] and "--plateau" in warn[0], r.output
    props = read_props(tmp_path / "u")
    assert props.rt_pct_max.isna().all() and props.rate_plateau_hz.isna().all()
    assert props.missing.str.contains("rt_\\*, dert_\\*: no force channel").all()
    assert props.missing.str.contains("rate_plateau_hz, cov_isi_plateau_pct, plateau_\\*: no force channel and no "
                                      "plateau given").all()
    # steady firing without a plateau: intervals < 0.5 s, and every unit has a value
    assert props.rate_steady_hz.notna().all() and props.cov_isi_steady_pct.notna().all()
    # with --plateau the plateau values come back, the thresholds still say why they are empty
    run("analyze", "units", no_force, "--plateau", "3:5", "-o", tmp_path / "u2")
    props = read_props(tmp_path / "u2")
    assert props.rate_plateau_hz.notna().all() and not props.missing.str.contains("plateau").any()


def test_flagged_units_are_warned_with_counts_and_the_worst_value(tmp_path, rng):
    n = int(10 * FS)
    units = steady_units(rng, 5)
    units[3] = units[3][50:69]  # 19 discharges of steady firing
    units[4] = np.sort(rng.choice(units[4], size=len(units[4]) // 3, replace=False))
    dec = tmp_path / "dec"
    dec.mkdir()
    with h5py.File(dec / "decomposition.h5", "w") as f:
        g = f.create_group("m")
        g.attrs.update({"muscle": "m", "fs": FS, "n_samples": n, "start_sample": 0, "source_file": ""})
        g["discharge_unit"] = np.concatenate([np.full(len(u), k) for k, u in enumerate(units)])
        g["discharge_sample"] = np.concatenate(units)
        g["n_discharges"] = np.array([len(u) for u in units])
    r = run("analyze", "units", dec, "-o", tmp_path / "u")
    line = [ln for ln in r.output.splitlines() if "flags column" in ln]
    assert len(line) == 1 and line[0].startswith("warning: grid 'm': 2 of 5 units flagged"), r.output
    cov = pd.read_csv(tmp_path / "u" / "unit_properties.csv", comment="#").cov_isi_steady_pct.max()
    assert "few_discharges 1 (worst n_discharges 19, unit 3)" in line[0]
    assert f"irregular 1 (worst cov_isi_steady_pct {cov:.3g}, unit 4)" in line[0]


def test_report_units_table_has_the_flags(tmp_path, rng):
    """The report's units table (from decomposition.h5: its own rate and CoV, intervals < 0.5 s)."""
    from nmsctl.report.build import decomposition_section
    from nmsctl.report.data import read_decomposition

    n = int(10 * FS)
    units = steady_units(rng, 3)
    units[2] = units[2][:19]
    with h5py.File(tmp_path / "decomposition.h5", "w") as f:
        g = f.create_group("m")
        g.attrs.update({"muscle": "m", "fs": FS, "n_samples": n, "start_sample": 0, "source_file": ""})
        g["discharge_unit"] = np.concatenate([np.full(len(u), k) for k, u in enumerate(units)])
        g["discharge_sample"] = np.concatenate(units)
        g["n_discharges"] = np.array([len(u) for u in units])
        g["sil"] = np.full(3, 0.95)
        g["pnr"] = np.full(3, 20.0)
        isi = [np.diff(u) / FS for u in units]
        g["mean_rate_hz"] = np.array([1 / np.mean(d[d < 0.5]) for d in isi])
        g["cov_isi"] = np.array([np.std(d[d < 0.5]) / np.mean(d[d < 0.5]) for d in isi])
    _, _, html = decomposition_section(read_decomposition(tmp_path / "decomposition.h5"))
    assert "<th" in html and ">flags</th>" in html
    cells = re.findall(r'<td class="l">([^<]*)</td></tr>', html)
    assert cells == ["", "", "few_discharges"]


@pytest.mark.slow
def test_real_recording_flags_the_units_that_are_not_units(tmp_path):
    """openhdemg's recording (see test_decomposition_real.py): the units nmsctl decodes that match
    the reference decomposition's regular units are not flagged; the 19-discharge unit and the
    one with a third of its discharges missed (reference unit 0, RoA 0.82) are."""
    from cases import openhdemg_testfile

    from nmsctl.decomposition import match_units
    from nmsctl.io.emg import read_emg

    path = openhdemg_testfile()
    run("-q", "decompose", "--emg", path, "-o", tmp_path / "dec", "--muscle", "vastus_lateralis", "--no-openhdemg")
    run("analyze", "units", tmp_path / "dec", "-o", tmp_path / "u")
    props = read_props(tmp_path / "u")
    d = pd.read_csv(tmp_path / "dec" / "discharges.csv", comment="#")
    est = [g["sample"].to_numpy() for _, g in d.groupby("unit")]
    pairs, _ = match_units(read_emg(path).reference, est, 2048.0)
    regular = [j for j, ag in pairs[1:] if ag.roa >= 0.9]
    assert len(regular) == 4 and (props["flags"].iloc[regular] == "").all()
    assert pairs[0][1].roa < 0.9 and "irregular" in props["flags"].iloc[pairs[0][0]]
    sparse = props[props.n_discharges < 30]
    assert len(sparse) >= 1 and sparse["flags"].str.contains("few_discharges").all()
    assert sparse["flags"].str.contains("irregular").all()  # 19 discharges over 21 s: CoV ~ 290 %
