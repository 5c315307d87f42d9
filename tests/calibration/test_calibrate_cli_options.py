"""`nmsctl calibrate --check` and `--print-template`, as `nmsctl run` has them (shared options)."""
from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from nmsctl.cli.main import cli


@pytest.fixture
def printed(tmp_path):
    r = CliRunner().invoke(cli, ["calibrate", "--print-template"])
    assert r.exit_code == 0, r.output
    (tmp_path / "elsewhere").mkdir()
    path = tmp_path / "elsewhere" / "my_calibration.xml"
    path.write_text(r.output)
    return path


def test_calibration_template_is_valid_against_the_schema(printed):
    from lxml import etree

    from nmsctl.setup.xml import _schema

    doc = etree.fromstring(printed.read_bytes())
    assert doc.tag == "nmsctlCalibration"
    assert _schema("nmsctl_calibrate.xsd")[0].validate(doc), _schema("nmsctl_calibrate.xsd")[0].error_log
    assert "../" not in printed.read_text().split("-->", 1)[1].replace("<resultsDirectory>results/", "").split(
        "<!-- Optional: held-out")[0]


def test_printed_calibration_template_checks_from_any_folder(printed, tmp_path, monkeypatch):
    """Saved anywhere, checked from another folder: OK, nothing written."""
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")
    r = CliRunner().invoke(cli, ["calibrate", str(printed), "--check"])
    assert r.exit_code == 0, r.output
    assert r.output.strip().splitlines()[-1] == (
        f"{printed}: OK (1 calibration trials, 0 validation trials, 1 steps, 6 parameters, DOFs knee_angle_r, "
        "ankle_angle_r)")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["cwd", "elsewhere", "my_calibration.xml"]


@pytest.mark.slow
def test_printed_calibration_template_calibrates_from_any_folder(printed, tmp_path, monkeypatch):
    """As printed: the shipped example calibrated (its results next to the saved template), and
    the fit better than the uncalibrated model on both DOFs."""
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")
    r = CliRunner().invoke(cli, ["calibrate", str(printed)])
    assert r.exit_code == 0, r.output
    rd = printed.parent / "results" / "calibrate_example"
    assert (rd / "gait2392_knee_ankle_r_calibrated.xml").is_file()
    step = json.loads((rd / "calibration.json").read_text())["steps"][0]
    assert step["objective"] < step["objective_start"]
    assert list((tmp_path / "cwd").iterdir()) == []


def _edited(printed, old, new):
    text = printed.read_text()
    assert old in text, old
    printed.write_text(text.replace(old, new))
    return printed


@pytest.mark.parametrize("old, new, says", [
    ('<timeRange start="6" end="10"/>', '<timeRange start="6" end="99"/>', "timeRange"),
    ("walk36/id.sto", "walk36/no_such_id.sto", "not found"),
    ("<dofs>knee_angle_r ankle_angle_r</dofs>", "<dofs>knee_angle_r hip_flexion_r</dofs>", "hip_flexion_r"),
    ('<absolute lo="0.5" hi="2.5"/>', '<absolute lo="2.5" hi="0.5"/>', "must be below"),
])
def test_calibrate_check_finds_what_calibrate_would_refuse(printed, old, new, says):
    """--check exits 2 with the problem calibrate itself would stop at, and writes nothing."""
    _edited(printed, old, new)
    r = CliRunner().invoke(cli, ["calibrate", str(printed), "--check"])
    assert r.exit_code == 2 and r.output.startswith("nmsctl: error: ") and says in r.output, r.output
    assert "Traceback" not in r.output
    assert not (printed.parent / "results").exists()


def test_calibrate_check_refuses_a_results_directory_it_would_refuse(printed, tmp_path):
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "thesis.tex").write_text("precious")
    r = CliRunner().invoke(cli, ["calibrate", str(printed), "--check", "-o", str(theirs)])
    assert r.exit_code == 2 and "was not written by nmsctl" in r.output, r.output
    assert [p.name for p in theirs.iterdir()] == ["thesis.tex"]


def test_calibrate_check_refuses_a_bootstrap_the_trial_cannot_support(printed):
    """A cycle bootstrap on 1 s of walking (no complete gait cycle) is refused by --check with
    the line calibrate itself stops at, before any work."""
    _edited(printed, "</nmsctlCalibration>", '<uncertainty bootstrap="3" over="cycles"/>\n</nmsctlCalibration>')
    _edited(printed, '<timeRange start="6" end="10"/>', '<timeRange start="6" end="7"/>')
    r = CliRunner().invoke(cli, ["calibrate", str(printed), "--check"])
    assert r.exit_code == 2 and "needs at least 2 complete gait cycles" in r.output, r.output
    r2 = CliRunner().invoke(cli, ["calibrate", str(printed)])
    assert (r2.exit_code, r2.output) == (r.exit_code, r.output)
    assert not (printed.parent / "results").exists()


def test_calibrate_needs_a_setup_or_print_template():
    r = CliRunner().invoke(cli, ["calibrate"])
    assert r.exit_code == 2 and "missing SETUP (or use --print-template)" in r.output, r.output
