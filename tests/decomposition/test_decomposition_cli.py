"""``nmsctl decompose`` end to end: setup and quick-look modes, outputs, provenance, bad input."""
from __future__ import annotations

import gzip
import io
import json

import h5py
import numpy as np
import pandas as pd
import pytest
from cases import run_decompose as run
from click.testing import CliRunner
from conftest import REPO

from nmsctl.decomposition import match_units
from nmsctl.io.emg import write_emg_hdf5
from nmsctl.io.sto import read_table

EXAMPLE = REPO / "example_data" / "hdemg_example.h5"
TRUTH = REPO / "example_data" / "hdemg_example_truth.csv"
BAD = REPO / "tests" / "data" / "bad_emg"


def one_line_error(r, *needles):
    assert r.exit_code == 2, r.output
    out = r.output.strip()
    assert out.startswith("nmsctl: error: ") and "Traceback" not in out, out
    for n in needles:
        assert n in out, out
    return out


def setup_file(tmp_path, grids, extra=""):
    body = "\n".join(grids)
    p = tmp_path / "dec.xml"
    p.write_text(f"""<?xml version="1.0"?>
<nmsctlDecompose version="1">
  <resultsDirectory>out</resultsDirectory>
  <parameters><threads>1</threads><maxSources>64</maxSources></parameters>
  {extra}
  {body}
</nmsctlDecompose>
""")
    return p


@pytest.fixture(scope="module")
def decomposed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dec")
    p = setup_file(tmp, [f'<grid name="ta" muscle="tibialis_anterior"><file>{EXAMPLE}</file></grid>',
                         f'<grid name="ta_late" muscle="soleus"><file>{EXAMPLE}</file><timeRange start="1" end="6"/></grid>'])
    r = run(p)
    assert r.exit_code == 0, r.output
    return tmp / "out", r.output


def test_outputs_and_summary(decomposed):
    out, log = decomposed
    names = sorted(p.name for p in out.iterdir())
    assert names == [".nmsctl-results", "cst.sto", "decomposition.h5", "discharges.csv", "ta_late_openhdemg.json", "ta_openhdemg.json", "units.csv"]
    assert not [p for p in out.parent.iterdir() if ".nmsctl-stage-" in p.name or ".nmsctl-old-" in p.name]  # nothing half-written
    assert "ta (tibialis_anterior):" in log and "units" in log and "wrote" in log
    assert "channel 23 (ch23) left out: noisy" in log  # the example's disconnected electrode


def test_discharges_match_the_ground_truth(decomposed):
    out, _ = decomposed
    d = pd.read_csv(out / "discharges.csv", comment="#")
    assert list(d.columns) == ["muscle", "unit", "sample", "time_s", "grid"]
    np.testing.assert_allclose(d["time_s"], d["sample"] / 2048.0, atol=1e-8)
    truth = pd.read_csv(TRUTH, comment="#")
    true_trains = [g["sample"].to_numpy() for _, g in truth.groupby("unit")]
    ta = d[d.muscle == "tibialis_anterior"]
    est = [g["sample"].to_numpy() for _, g in ta.groupby("unit")]
    _, mat = match_units(true_trains, est, 2048.0)
    assert len(est) >= 10 and np.mean(mat.max(axis=0) >= 0.9) >= 0.9
    # the cropped grid counts samples from the file start, too
    late = d[d.muscle == "soleus"]
    assert late["sample"].min() >= 2048


def test_units_csv_and_cst(decomposed):
    out, _ = decomposed
    u = pd.read_csv(out / "units.csv", comment="#")
    assert list(u.columns) == ["muscle", "unit", "n_discharges", "sil", "pnr", "mean_rate_hz", "cov_isi", "grid",
                               "duplicate_of"]
    assert u.duplicate_of.isna().all()  # one grid per muscle: nothing to compare
    assert (u.sil >= 0.9).all() and (u.n_discharges >= 10).all()
    d = pd.read_csv(out / "discharges.csv", comment="#")
    assert u.n_discharges.sum() == len(d)
    # grids cropped differently share the file's time axis
    t = read_table(out / "cst.sto")
    assert t.labels == ["tibialis_anterior", "soleus"] and t.time[0] == 0.0 and len(t.time) == 6 * 2048
    assert t.data[:2048, 1].sum() == 0 and t.data.sum() == len(d)


def test_cst_one_file_when_grids_align(tmp_path):
    p = setup_file(tmp_path, [f'<grid name="a" muscle="m1"><file>{EXAMPLE}</file></grid>',
                              f'<grid name="b" muscle="m2"><file>{EXAMPLE}</file><parameters><maxSources>16</maxSources></parameters></grid>'],
                   extra="<writeOpenhdemg>false</writeOpenhdemg><writeSources>false</writeSources>")
    r = run(p)
    assert r.exit_code == 0, r.output
    t = read_table(tmp_path / "out" / "cst.sto")
    assert t.labels == ["m1", "m2"] and t.time[1] - t.time[0] == pytest.approx(1 / 2048)
    d = pd.read_csv(tmp_path / "out" / "discharges.csv", comment="#")
    assert t.data[:, 0].sum() == (d.muscle == "m1").sum() and t.data[:, 1].sum() == (d.muscle == "m2").sum()
    assert t.metadata.get("nmsctl_version") and "setup_sha256" in t.metadata
    assert not list((tmp_path / "out").glob("*.json"))
    with h5py.File(tmp_path / "out" / "decomposition.h5") as f:
        assert "sources" not in f["a"]


def test_decomposition_h5(decomposed):
    out, _ = decomposed
    d = pd.read_csv(out / "discharges.csv", comment="#")
    with h5py.File(out / "decomposition.h5") as f:
        assert "provenance:setup_sha256" in f.attrs and "provenance:nmsctl_version" in f.attrs
        g = f["ta"]
        n = len(g["sil"])
        assert g.attrs["muscle"] == "tibialis_anterior" and g.attrs["fs"] == 2048.0
        assert g["sources"].shape == (n, g.attrs["n_samples"])
        assert g["muap_templates"].shape[:2] == (n, 64)
        assert g["separation_vectors"].shape == (g.attrs["n_components"], n)
        assert g["filters"].shape == (len(g["channels_used"]) * g.attrs["extension_factor"], n)
        assert len(g["discharge_sample"]) == (d.muscle == "tibialis_anterior").sum()
        params = json.loads(g.attrs["parameters"])
        assert params["sil_threshold"] == 0.9 and params["n_threads"] == 1
        assert json.loads(g.attrs["excluded_channels"]) == {"22": "noisy or saturated (RMS 205 = 8.1 x the median of channels)"}
        assert f["ta_late"].attrs["start_sample"] == 2048


def test_openhdemg_json_layout(decomposed):
    """The file is what openhdemg.library.emg_from_json reads (same calls, without openhdemg)."""
    out, _ = decomposed
    with gzip.open(out / "ta_openhdemg.json", "rt", encoding="utf-8") as fh:
        j = json.load(fh)
    assert set(j) == {"SOURCE", "FILENAME", "RAW_SIGNAL", "REF_SIGNAL", "ACCURACY", "IPTS", "MUPULSES", "FSAMP",
                      "IED", "EMG_LENGTH", "NUMBER_OF_MUS", "BINARY_MUS_FIRING", "EXTRAS"}
    assert json.loads(j["SOURCE"]) == "CUSTOMCSV" and float(json.loads(j["FSAMP"])) == 2048.0
    raw = pd.read_json(io.StringIO(j["RAW_SIGNAL"]), orient="split")
    n_mu = int(json.loads(j["NUMBER_OF_MUS"]))
    assert raw.shape == (int(json.loads(j["EMG_LENGTH"])), 64)
    ipts = pd.read_json(io.StringIO(j["IPTS"]), orient="split")
    bmf = pd.read_json(io.StringIO(j["BINARY_MUS_FIRING"]), orient="split")
    acc = pd.read_json(io.StringIO(j["ACCURACY"]), orient="split")
    pulses = json.loads(j["MUPULSES"])
    assert ipts.shape == (raw.shape[0], n_mu) and bmf.shape == (raw.shape[0], n_mu) and acc.shape == (n_mu, 1)
    assert len(pulses) == n_mu and all(bmf[k].sum() == len(p) for k, p in enumerate(pulses))
    assert all(np.all(bmf[k].to_numpy()[p] == 1) for k, p in enumerate(pulses))
    assert float(json.loads(j["IED"])) == 8.0


def test_quick_look_mode_and_check(tmp_path):
    r = run("--emg", EXAMPLE, "-o", tmp_path / "q", "--muscle", "ta", "--param", "maxSources=16", "--param", "threads=1",
            "--no-openhdemg", "--bad-channels", "23")
    assert r.exit_code == 0, r.output
    with h5py.File(tmp_path / "q" / "decomposition.h5") as f:
        assert json.loads(f["ta"].attrs["excluded_channels"])["22"] == "excluded by the user"
    r = run("--emg", EXAMPLE, "--check")
    assert r.exit_code == 0 and "64 channels, 2048 Hz, 6.00 s, grid GR08MM1305" in r.output
    r = run("--print-template")
    assert r.exit_code == 0 and "<nmsctlDecompose" in r.output


def test_usage_errors():
    r = run()
    assert r.exit_code == 2 and "missing SETUP" in r.output
    r = run("a.xml", "--emg", "b.h5")
    assert r.exit_code == 2 and "either SETUP or --emg" in r.output


@pytest.mark.parametrize("args, needles", [
    (["--emg", BAD / "wrong_fs_negative.h5"], ["wrong_fs_negative.h5", "-2048 is not a positive number"]),
    (["--emg", BAD / "truncated.h5"], ["truncated.h5", "truncated"]),
    (["--emg", BAD / "truncated.csv", "--fs", "2048"], ["truncated.csv:65", "incomplete last row"]),
    (["--emg", BAD / "missing_fs.h5"], ["no sampling rate"]),
    (["--emg", "nope.h5"], ["nope.h5", "not found"]),
    (["--emg", EXAMPLE, "--param", "silthreshold=0.8"], ["did you mean 'silThreshold'"]),
    (["--emg", EXAMPLE, "--fs", "2000"], ["file says fs = 2048 Hz but 2000 Hz was given"]),
    (["--emg", EXAMPLE, "--time-range", "5:2"], ["need 0 <= start < end"]),
    (["--emg", EXAMPLE, "--time-range", "2:60"], ["end=60 s is past the end"]),
    (["--emg", EXAMPLE, "--bad-channels", "99"], ["channel 99 does not exist"]),
])
def test_bad_input_is_one_clear_line(args, needles):
    one_line_error(run(*args), *needles)


def test_bad_setup_lists_every_problem(tmp_path):
    p = tmp_path / "bad.xml"
    p.write_text('<?xml version="1.0"?>\n<nmsctlDecompose>\n<grid name="a"><file>x.h5</file></grid>\n'
                 '<grid name="a"><file>y.h5</file></grid>\n</nmsctlDecompose>\n')
    r = run(p)
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "3 problems found" in r.output and "bad.xml:3" in r.output and "used twice" in r.output


def test_nan_and_flat_channels_are_left_out_not_fatal(tmp_path):
    from nmsctl.io.emg import read_emg

    rec = read_emg(EXAMPLE)
    emg = rec.emg.copy()
    emg[1000:1010, 4] = np.nan
    emg[:, 30] = 0.0
    f = write_emg_hdf5(tmp_path / "nan.h5", emg, rec.fs, grid=rec.grid)
    r = run("--emg", f, "-o", tmp_path / "o", "--param", "maxSources=16", "--param", "threads=1", "--no-openhdemg")
    assert r.exit_code == 0, r.output
    assert "channel 5 (ch5) left out: 10 non-finite" in r.output and "channel 31 (ch31) left out: flat" in r.output
    emg[1000:1010, :] = np.nan  # a gap in every channel: no silent guess
    g = write_emg_hdf5(tmp_path / "gap.h5", emg, rec.fs)
    one_line_error(run("--emg", g, "-o", tmp_path / "o2"), "non-finite", "64 of 64 channels", "samples 1000..1009")


def test_wrong_rate_in_the_file_is_caught(tmp_path):
    from nmsctl.io.emg import read_emg

    rec = read_emg(EXAMPLE)
    f = write_emg_hdf5(tmp_path / "slow.h5", rec.emg, 204.8)  # a factor 10 typo
    one_line_error(run("--emg", f, "-o", tmp_path / "o"), "204.8 Hz is too low for HD-EMG")


@pytest.mark.parametrize("case", ["short window, --emg", "short window, setup", "rate too low, setup",
                                  "one channel left", "NaN in most channels"])
def test_check_refuses_what_the_run_refuses(tmp_path, case):
    """``--check`` runs the run's record checks: same exit code, same one line, nothing written."""
    if case == "short window, --emg":
        args = ["--emg", EXAMPLE, "--time-range", "1:1.01", "-o", tmp_path / "o"]
        needle = "the EMG has 20 samples (0.01 s); at least 1 s is needed"
    elif case == "short window, setup":
        args = [setup_file(tmp_path, [f'<grid name="ta"><file>{EXAMPLE}</file><timeRange start="1" end="1.01"/></grid>'])]
        needle = "<grid 'ta'>: the EMG has 20 samples (0.01 s); at least 1 s is needed"
    elif case == "one channel left":
        args = ["--emg", EXAMPLE, "--bad-channels", ",".join(map(str, range(1, 64))), "-o", tmp_path / "o"]
        needle = "only 1 usable channel(s) of 64"
    elif case == "NaN in most channels":
        from nmsctl.io.emg import read_emg

        rec = read_emg(EXAMPLE)
        emg = rec.emg.copy()
        emg[100:200, :40] = np.nan
        args = ["--emg", write_emg_hdf5(tmp_path / "nan.h5", emg, rec.fs), "-o", tmp_path / "o"]
        needle = "non-finite (NaN/inf) values in 40 of 64 channels"
    else:
        from nmsctl.io.emg import read_emg

        rec = read_emg(EXAMPLE)
        f = write_emg_hdf5(tmp_path / "slow.h5", rec.emg, 204.8)
        args = [setup_file(tmp_path, [f'<grid name="ta"><file>{f}</file></grid>'])]
        needle = "204.8 Hz is too low for HD-EMG"
    # -q: the run's per-channel warnings (also made by --check) stay out of the one line
    from nmsctl.cli.main import cli

    checked = one_line_error(CliRunner().invoke(cli, ["-q", "decompose", *map(str, args), "--check"]), needle)
    assert one_line_error(CliRunner().invoke(cli, ["-q", "decompose", *map(str, args)]), needle) == checked
    assert not (tmp_path / "o").exists() and not (tmp_path / "out").exists()


def test_no_units_still_writes_valid_outputs(tmp_path, rng):
    f = write_emg_hdf5(tmp_path / "noise.h5", rng.normal(size=(4096, 16)), 2048.0)
    r = run("--emg", f, "-o", tmp_path / "o", "--param", "maxSources=16", "--param", "threads=1")
    assert r.exit_code == 0, r.output
    assert "0 units" in r.output
    assert len(pd.read_csv(tmp_path / "o" / "discharges.csv", comment="#")) == 0
    assert read_table(tmp_path / "o" / "cst.sto").data.sum() == 0
    with gzip.open(tmp_path / "o" / "noise_openhdemg.json", "rt") as fh:
        assert json.loads(json.load(fh)["NUMBER_OF_MUS"]) == 0


def _multi_grid_run(tmp_path, grids):
    """Decompose ``grids`` (no JSON, no sources); (run result, units.csv, discharges.csv, results dir)."""
    p = setup_file(tmp_path, grids, extra="<writeOpenhdemg>false</writeOpenhdemg><writeSources>false</writeSources>")
    r = run(p)
    assert r.exit_code == 0, r.output
    out = tmp_path / "out"
    u = pd.read_csv(out / "units.csv", comment="#", keep_default_na=False)
    d = pd.read_csv(out / "discharges.csv", comment="#")
    return r, u, d, out


@pytest.mark.slow
def test_two_grids_of_one_muscle_count_a_shared_unit_once(tmp_path):
    """Two grids over one muscle decode the same motor units: the muscle's CST counts each once,
    units.csv and decomposition.h5 say which unit repeats which, and a warning counts them."""
    r, u, d, out = _multi_grid_run(tmp_path, [
        f'<grid name="a" muscle="ta"><file>{EXAMPLE}</file></grid>',
        f'<grid name="b" muscle="ta"><file>{EXAMPLE}</file><parameters><maxSources>16</maxSources></parameters></grid>',
        f'<grid name="c" muscle="other"><file>{EXAMPLE}</file><parameters><maxSources>16</maxSources></parameters></grid>'])
    a, b, c = (u[u.grid == g] for g in "abc")
    marked = u[u.duplicate_of != ""]
    # the same EMG: each of b's units is one of a's (b looked for fewer); of each pair the unit of
    # lower SIL is marked as repeating the other, and the other muscle's grid is not compared
    assert len(b) >= 3 and len(marked) == len(b) and (c.duplicate_of == "").all()
    for _, row in marked.iterrows():
        grid, k = row.duplicate_of.split(":")
        assert grid == ("b" if row.grid == "a" else "a")
        kept = u[(u.grid == grid) & (u.unit == int(k))].iloc[0]
        assert kept.duplicate_of == "" and kept.sil >= row.sil
        sa = d[(d.grid == row.grid) & (d.unit == row.unit)]["sample"].to_numpy()
        sb = d[(d.grid == grid) & (d.unit == int(k))]["sample"].to_numpy()
        assert len(np.intersect1d(sa, sb)) >= 0.9 * min(len(sa), len(sb))
    t = read_table(out / "cst.sto")
    assert t.labels == ["ta", "other"]
    assert t.data[:, 0].sum() == (d.muscle == "ta").sum() - marked.n_discharges.sum()
    assert t.data[:, 1].sum() == (d.grid == "c").sum()
    with h5py.File(out / "decomposition.h5") as f:
        for g in "abc":
            assert [v.decode() for v in f[g]["duplicate_of"][()]] == list(u[u.grid == g].duplicate_of)
    assert f"muscle ta: {len(b)} unit(s) found on more than one of its grids (a, b)" in r.output


def test_grids_of_one_muscle_at_different_rates_are_refused(tmp_path, rng):
    """One muscle's grids are summed sample by sample into its CST: different rates are exit 2."""
    slow = tmp_path / "slow.h5"
    write_emg_hdf5(slow, rng.standard_normal((4000, 8)), 1000.0)
    p = setup_file(tmp_path, [f'<grid name="a" muscle="ta"><file>{EXAMPLE}</file></grid>',
                              f'<grid name="b" muscle="ta"><file>{slow}</file></grid>'])
    # before any decomposition: one line (the check's own channel warnings come first with --check)
    one_line_error(run(p), "dec.xml:7: <grid>: grid 'b' of muscle 'ta' is sampled at 1000 Hz, grid 'a'", "2048 Hz")
    r = run(p, "--check")
    assert r.exit_code == 2 and r.output.strip().splitlines()[-1].startswith("nmsctl: error: ") and "1000 Hz" in r.output
    assert not (tmp_path / "out").exists()


def test_every_grid_is_checked_before_any_is_decomposed(tmp_path):
    """A problem of the last grid is found before the first grid is decomposed, with the others."""
    p = setup_file(tmp_path, [f'<grid name="a" muscle="ta"><file>{EXAMPLE}</file></grid>',
                              f'<grid name="b" muscle="sol"><file>{EXAMPLE}</file><channels>1-70</channels></grid>',
                              f'<grid name="c" muscle="gm"><file>{EXAMPLE}</file><timeRange start="0" end="99"/></grid>'])
    r = run(p)
    out = one_line_error(r, "2 problems found", "channel 65 does not exist", "end=99 s is past the end")
    assert "left out" not in out and "units" not in out  # nothing was decomposed


def test_grids_of_one_muscle_cropped_differently_keep_every_discharge_once(tmp_path):
    """Grid 'b' covers 3-6 s of the record, grid 'a' all of it: a unit both found is compared where
    both recorded, and outside b's span the muscle's CST still counts a's copy of it (only a
    recorded there), so before 3 s the CST is grid a's discharges exactly."""
    r, u, d, out = _multi_grid_run(tmp_path, [
        f'<grid name="a" muscle="ta"><file>{EXAMPLE}</file></grid>',
        f'<grid name="b" muscle="ta"><file>{EXAMPLE}</file><timeRange start="3" end="6"/>'
        '<parameters><maxSources>24</maxSources></parameters></grid>'])
    assert (u.duplicate_of != "").any()  # the example's units are under both grids
    t = read_table(out / "cst.sto")
    before = t.time < 3.0
    assert t.data[before, 0].sum() == ((d.grid == "a") & (d.time_s < 3.0)).sum()
    # where both recorded, a unit found twice counts once: the kept units' discharges only
    kept = u[u.duplicate_of == ""]
    in_b = d[(d.time_s >= 3.0) & d.set_index(["grid", "unit"]).index.isin(list(zip(kept.grid, kept.unit)))]
    assert t.data[~before, 0].sum() == len(in_b)
