"""nmsctl report over a cohort whose results directories are not all readable."""
from __future__ import annotations

import shutil

from cases import walk36_run_setup as _run
from click.testing import CliRunner

from nmsctl.cli.main import cli


def test_report_names_every_damaged_run_of_a_cohort_at_once(tmp_path):
    """Two of three results directories damaged (metrics.json cut short, results.h5 deleted):
    exit 2 naming both in one pass (not the first only, to be found one rerun at a time), and
    no report written."""
    setup = _run(tmp_path / "S01.xml", tmp_path / "res" / "S01")
    r = CliRunner().invoke(cli, ["run", str(setup)])
    assert r.exit_code == 0, r.output
    good = tmp_path / "res" / "S01"
    for n in ("S02", "S03"):
        shutil.copytree(good, tmp_path / "res" / n)
    (tmp_path / "res" / "S02" / "metrics.json").write_text('{"broken')
    (tmp_path / "res" / "S03" / "results.h5").unlink()
    out = tmp_path / "report"
    r = CliRunner().invoke(cli, ["report", *(str(tmp_path / "res" / n) for n in ("S01", "S02", "S03")),
                                 "-o", str(out)])
    assert r.exit_code == 2, r.output
    assert "2 problems found" in r.output, r.output
    assert "S02/metrics.json" in r.output and "S03/results.h5" in r.output
    assert "Traceback" not in r.output and not out.exists()


def test_report_of_a_cohort_glob_that_holds_decomposition_results(tmp_path):
    """`results/*/` with two decomposition results directories among the runs: each was told
    'results.h5 not found; run `nmsctl run`'; now named as decomposition results, with the way
    to show one (--decomposition)."""
    for n in ("dec1", "dec2"):
        (tmp_path / n).mkdir()
        (tmp_path / n / "decomposition.h5").write_bytes(b"")
    setup = _run(tmp_path / "S01.xml", tmp_path / "res" / "S01")
    (tmp_path / "res" / "S01").mkdir(parents=True)  # refused before any run is read
    r = CliRunner().invoke(cli, ["report", str(tmp_path / "res" / "S01"), str(tmp_path / "dec1"), str(tmp_path / "dec2"),
                                 "-o", str(tmp_path / "report")])
    assert r.exit_code == 2, r.output
    assert "holds a decomposition's results" in r.output and "--decomposition" in r.output
    assert "dec1" in r.output and "dec2" in r.output and "run `nmsctl run`" not in r.output
    assert not (tmp_path / "report").exists() and setup.is_file()


def test_report_takes_one_decomposition_results_directory_as_decomposition(tmp_path):
    (tmp_path / "dec1").mkdir()
    (tmp_path / "dec1" / "decomposition.h5").write_bytes(b"")  # damaged: read as a decomposition, not a run
    assert CliRunner().invoke(cli, ["run", str(_run(tmp_path / "S01.xml", tmp_path / "res" / "S01"))]).exit_code == 0
    r = CliRunner().invoke(cli, ["report", str(tmp_path / "res" / "S01"), str(tmp_path / "dec1"),
                                 "-o", str(tmp_path / "report")])
    assert r.exit_code == 2 and "dec1/decomposition.h5: cannot be read as an nmsctl decomposition" in r.output, r.output
