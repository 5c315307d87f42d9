"""Whether a setup's results are up to date is judged by every file of its results (the
manifest of sizes and SHA-256 that the commit writes) and the setup's identity, not by
metrics.json alone: a truncated results.h5, another setup's results.h5 copied in, a deleted
.sto file, an edited metrics.json, an edited calibrated model: each makes `batch` run the setup
again, saying why, and `slurm` include it."""
from __future__ import annotations

import json
import shutil

import pytest
from cases import CAL_MODEL
from cases import quick_calibration_setup as _calibration
from cases import walk36_run_setup as _run
from click.testing import CliRunner

from nmsctl.cli.main import cli


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """S1 and S2 (another time range) run once into out/; copied for each case."""
    d = tmp_path_factory.mktemp("made")
    s1 = _run(d / "S1.xml", d / "unused")
    s2 = _run(d / "S2.xml", d / "unused")
    s2.write_text(s2.read_text().replace('<timeRange start="10" end="22"/>', '<timeRange start="12" end="20"/>'))
    r = CliRunner().invoke(cli, ["batch", str(s1), str(s2), "-o", str(d / "out")])
    assert r.exit_code == 0, r.output
    return d


def _truncate(rd):
    p = rd / "results.h5"
    p.write_bytes(p.read_bytes()[:1000])
    return "results.h5"


def _other_setups_results(rd):
    shutil.copy(rd.parent / "S2" / "results.h5", rd / "results.h5")
    return "results.h5"


def _delete_sto(rd):
    (rd / "walk36" / "joint_moments.sto").unlink()
    return "walk36/joint_moments.sto"


def _edit_metrics(rd):
    m = json.loads((rd / "metrics.json").read_text())
    m["trials"]["walk36"]["dofs"]["knee_angle_r"]["r2"] = 0.999
    (rd / "metrics.json").write_text(json.dumps(m))
    return "metrics.json"


def _no_manifest(rd):
    (rd / ".nmsctl-results").write_text('{"command": "run"}\n')
    return "manifest"


CASES = [_truncate, _other_setups_results, _delete_sto, _edit_metrics, _no_manifest]


@pytest.mark.parametrize("damage", CASES, ids=[c.__name__.strip("_") for c in CASES])
def test_batch_runs_again_results_that_are_not_what_their_run_wrote(made, tmp_path, damage):
    s1 = made / "S1.xml"
    out = tmp_path / "out"
    shutil.copytree(made / "out", out)
    said = damage(out / "S1")
    r = CliRunner().invoke(cli, ["batch", str(s1), "-o", str(out)])
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "batch_summary.json").read_text())
    assert (summary["ok"], summary["skipped"]) == (1, 0), (r.output, summary)
    line = next((ln for ln in r.output.splitlines() if "not up to date" in ln), "")
    assert str(s1) in line and said in line, r.output
    # made again: complete and up to date now
    r = CliRunner().invoke(cli, ["batch", str(s1), "-o", str(out)])
    assert json.loads((out / "batch_summary.json").read_text())["skipped"] == 1, r.output


def test_untouched_results_are_skipped_and_slurm_includes_damaged_ones(made, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(made / "out", out)
    s1, s2 = made / "S1.xml", made / "S2.xml"
    r = CliRunner().invoke(cli, ["batch", str(s1), str(s2), "-o", str(out)])
    assert json.loads((out / "batch_summary.json").read_text())["skipped"] == 2, r.output
    _truncate(out / "S1")
    r = CliRunner().invoke(cli, ["slurm", str(s1), str(s2), "-o", str(tmp_path / "jobs"), "--results-root", str(out)])
    assert r.exit_code == 0, r.output
    rows = [ln.split("\t") for ln in (tmp_path / "jobs" / "setups.tsv").read_text().splitlines()]
    assert rows == [["run", str(s1), str(out / "S1")]], rows
    assert any("not up to date" in ln and "results.h5" in ln for ln in r.output.splitlines()), r.output


@pytest.mark.slow
def test_an_edited_calibrated_model_is_calibrated_again(tmp_path):
    cal = _calibration(tmp_path / "cal.xml", tmp_path / "res" / "cal")
    args = ["batch", str(cal), "--summary", str(tmp_path / "s.json")]
    assert CliRunner().invoke(cli, args).exit_code == 0
    model = tmp_path / "res" / "cal" / CAL_MODEL
    model.write_text(model.read_text().replace("<strengthCoefficient>", "<strengthCoefficient> ", 1))
    r = CliRunner().invoke(cli, args)
    summary = json.loads((tmp_path / "s.json").read_text())
    assert (summary["ok"], summary["skipped"]) == (1, 0), (r.output, summary)
    assert CAL_MODEL in r.output and "not up to date" in r.output, r.output
