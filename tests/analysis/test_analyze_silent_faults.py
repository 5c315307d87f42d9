"""Silent NaN, nonsense and internal errors of `nmsctl analyze` found by an adversarial pass
(issue 21): each is now exit 2 with one line naming the option or file (and line), or a warning
that names the reason."""
from __future__ import annotations

import shutil

import h5py
import pandas as pd
import pytest
from analyze_cases import decompose, run, write_recording


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """A 6 s recording with a force channel and its decomposition (`nmsctl decompose`)."""
    root = tmp_path_factory.mktemp("faults")
    rec = write_recording(root / "rec.h5", duration_s=6.0)
    dec = decompose(rec, root / "dec")
    run("-q", "analyze", "units", dec, "-o", root / "units")
    return root, rec, dec


def one_error_line(r, *needles):
    """Exit 2, no traceback or internal error, one error line holding every needle."""
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output and "internal error" not in r.output, r.output
    errors = [ln for ln in r.output.splitlines() if ln.startswith(("nmsctl: error:", "Error:"))]
    assert len(errors) == 1, r.output
    for n in needles:
        assert n in errors[0], r.output
    return errors[0]


def test_decomposition_without_sources_warns_why_sil_and_pnr_are_empty(case, tmp_path):
    _, _, dec = case
    shutil.copytree(dec, tmp_path / "dec")
    with h5py.File(tmp_path / "dec" / "decomposition.h5", "a") as f:
        del f["sim/sources"]
    r = run("analyze", "units", tmp_path / "dec", "-o", tmp_path / "u")
    warn = [ln for ln in r.output.splitlines() if ln.startswith("warning:") and "/sim/sources" in ln]
    assert len(warn) == 1 and "sil" in warn[0] and "pnr_db" in warn[0], r.output
    props = pd.read_csv(tmp_path / "u" / "unit_properties.csv", comment="#")
    assert props.sil.isna().all() and props.pnr_db.isna().all()
    assert props.missing.str.contains("source_lag, sil, sil_centroid, pnr_db: no sources").all()


def test_plateau_outside_the_record_is_exit_2(case, tmp_path):
    _, _, dec = case
    one_error_line(run("analyze", "units", dec, "--plateau", "100:200", "-o", tmp_path / "u", code=2),
                   "--plateau", "100:200 s is outside the record of grid 'sim' (0-6 s")
    assert not (tmp_path / "u").exists()
    r = run("analyze", "units", dec, "--plateau", "4:10", "-o", tmp_path / "u")
    assert "warning: --plateau 4:10 s extends beyond the record of grid 'sim'" in r.output
    props = pd.read_csv(tmp_path / "u" / "unit_properties.csv", comment="#")
    assert (props.plateau_start_s == 4.0).all() and props.plateau_end_s.max() == pytest.approx(6.0, abs=1e-3)


def test_mvc_far_below_the_force_is_exit_2(case, tmp_path):
    _, _, dec = case
    one_error_line(run("analyze", "units", dec, "--mvc", "1e-300", "-o", tmp_path / "u", code=2),
                   "--mvc", "1e-300 makes the thresholds of grid 'sim' up to", "in the force channel's unit")
    assert not (tmp_path / "u").exists()
    # an MVC somewhat below the record's maximum (another session): a warning with the worst value
    props = pd.read_csv(case[0] / "units" / "unit_properties.csv", comment="#")
    mvc = props.rt_abs.max() / 1.2
    r = run("analyze", "units", dec, "--mvc", mvc, "-o", tmp_path / "u2")
    assert "recruited above 100 % of --mvc" in r.output and "worst 120.0 %" in r.output, r.output


@pytest.mark.parametrize("exponent", ["1e300", "1e-300", "0", "-1"])
def test_twitch_exponent_outside_its_range_is_exit_2(case, tmp_path, exponent):
    root, _, dec = case
    one_error_line(run("analyze", "twitch", dec, "--properties", root / "units" / "unit_properties.csv",
                       "--exponent", exponent, "-o", tmp_path / "tw", code=2), "--exponent")
    assert not (tmp_path / "tw").exists()


def test_coherence_window_without_two_segments_is_exit_2(case, tmp_path):
    _, _, dec = case
    one_error_line(run("analyze", "coherence", dec, "--window", "5", "-o", tmp_path / "c", code=2),
                   "--window", "fewer than 2 disjoint segments", "use at most 3 s")
    assert not (tmp_path / "c").exists()


def test_properties_file_that_is_not_utf8_is_exit_2_naming_the_line(case, tmp_path):
    root, _, dec = case
    raw = (root / "units" / "unit_properties.csv").read_bytes().splitlines(keepends=True)
    raw[-1] = raw[-1].replace(b"sim", b"s\xffm", 1)
    (tmp_path / "p.csv").write_bytes(b"".join(raw))
    one_error_line(run("analyze", "twitch", dec, "--properties", tmp_path / "p.csv", "-o", tmp_path / "tw", code=2),
                   f"p.csv:{len(raw)}:", "not valid UTF-8")


def test_negative_threshold_in_the_properties_is_exit_2_naming_the_line(case, tmp_path):
    root, _, dec = case
    text = (root / "units" / "unit_properties.csv").read_text().splitlines()
    header = next(i for i, ln in enumerate(text) if not ln.startswith("#"))
    cols = text[header].split(",")
    row = text[header + 2].split(",")  # unit 1
    row[cols.index("rt_pct_max")] = "-3.5"
    text[header + 2] = ",".join(row)
    (tmp_path / "p.csv").write_text("\n".join(text) + "\n")
    err = one_error_line(run("analyze", "twitch", dec, "--properties", tmp_path / "p.csv", "-o", tmp_path / "tw",
                             code=2), f"p.csv:{header + 3}: column 'rt_pct_max'", "unit 1", "-3.5 is negative")
    assert "offset" in err
    row[cols.index("rt_pct_max")] = "abc"
    text[header + 2] = ",".join(row)
    (tmp_path / "p.csv").write_text("\n".join(text) + "\n")
    one_error_line(run("analyze", "twitch", dec, "--properties", tmp_path / "p.csv", "-o", tmp_path / "tw",
                       code=2), f"p.csv:{header + 3}: column 'rt_pct_max'", "'abc' is not a number")
