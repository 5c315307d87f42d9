"""nmsctl report over a cohort whose results directories are not all readable."""
from __future__ import annotations

import shutil

from click.testing import CliRunner

from nmsctl.cli.main import cli
from tests.test_batch_cohort import _run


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
