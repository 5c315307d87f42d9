"""The embedded real example: the README's first command and its figures, the walkthrough XML,
and the printed run template (which must run on the example data from any folder)."""
from __future__ import annotations

import json
import re

import pytest
from click.testing import CliRunner
from conftest import REPO
from numeric_text import assert_matches_printed

from nmsctl.cli.main import cli

README = (REPO / "README.md").read_text()


def _setup_section():
    a = README.index("## Set-up")
    return README[a:README.index("\n## ", a + 5)]


def test_readme_walkthrough_is_the_shipped_setup_verbatim():
    block = re.search(r"`setups/example_walk36.xml`, verbatim\):\n\n```xml\n(.*?)```", README, re.S).group(1)
    assert block.strip() in (REPO / "setups" / "example_walk36.xml").read_text()


def test_example_data_is_small_and_attributed():
    size = sum(p.stat().st_size for p in (REPO / "example_data").rglob("*") if p.is_file())
    assert size < 6.1e6  # 0.7 MB of it the lab example (example_data/lab_c3d, docs/lab-data.md)
    attribution = (REPO / "example_data" / "walk36" / "ATTRIBUTION.md").read_text()
    assert "Apache-2.0" in attribution and (REPO / "example_data" / "walk36" / "LICENSE-Apache-2.0.txt").is_file()


def test_printed_run_template_runs_from_any_folder(tmp_path, monkeypatch):
    runner = CliRunner()
    r = runner.invoke(cli, ["run", "--print-template"])
    assert r.exit_code == 0
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "my_run.xml").write_text(r.output)
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(cli, ["run", "elsewhere/my_run.xml"])
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "elsewhere" / "results" / "example" / "metrics.json").read_text())
    assert set(m["trials"]["walk36"]["dofs"]) == {"knee_angle_r", "ankle_angle_r"}


@pytest.mark.slow
def test_readme_first_command_gives_the_readme_figures(tmp_path):
    """calibrate -> run held-out with the calibrated model -> report, as the README's first command."""
    sec = _setup_section()
    cmd = re.search(r"```bash\n(.*?)\n```", sec, re.S).group(1)
    assert "nmsctl calibrate setups/calibrate_example_walk36.xml" in cmd and "nmsctl report setups/example_walk36.xml" in cmd
    obj = re.search(r"objective ([\d.]+) → ([\d.]+)", sec).groups()
    r2 = re.search(r"\*\*R² ([\d.]+) / ([\d.]+)\*\*, RMSE ([\d.]+) / ([\d.]+) N·m", sec).groups()
    unc = re.search(r"`nmsctl run setups/example_walk36.xml`: ([\d.]+) / ([\d.]+)\)", sec).groups()
    runner = CliRunner()
    cal, run, unc_dir = tmp_path / "cal", tmp_path / "run", tmp_path / "unc"
    r = runner.invoke(cli, ["-q", "calibrate", str(REPO / "setups" / "calibrate_example_walk36.xml"), "-o", str(cal)])
    assert r.exit_code == 0, r.output
    calj = json.loads((cal / "calibration.json").read_text())
    step = calj["steps"][0]
    # the README's figures to one unit of their last digit (another machine may round the other way)
    for value, printed, what in zip((step["objective_start"], step["objective"]), obj, ("objective start", "objective"),
                                    strict=True):
        assert_matches_printed(value, printed, what)
    model = calj["calibrated_model"]
    r = runner.invoke(cli, ["-q", "run", str(REPO / "setups" / "example_walk36.xml"), "--model", str(model), "-o", str(run)])
    assert r.exit_code == 0, r.output
    m = json.loads((run / "metrics.json").read_text())["trials"]["walk36"]["dofs"]
    got = (m["knee_angle_r"]["r2"], m["ankle_angle_r"]["r2"], m["knee_angle_r"]["rmse"], m["ankle_angle_r"]["rmse"])
    for value, printed, what in zip(got, r2, ("knee R2", "ankle R2", "knee RMSE", "ankle RMSE"), strict=True):
        assert_matches_printed(value, printed, what)
    r = runner.invoke(cli, ["-q", "run", str(REPO / "setups" / "example_walk36.xml"), "-o", str(unc_dir)])
    m = json.loads((unc_dir / "metrics.json").read_text())["trials"]["walk36"]["dofs"]
    for value, printed, what in zip((m["knee_angle_r"]["r2"], m["ankle_angle_r"]["r2"]), unc,
                                    ("uncalibrated knee R2", "uncalibrated ankle R2"), strict=True):
        assert_matches_printed(value, printed, what)
    r = runner.invoke(cli, ["-q", "report", str(run), "--calibration", str(cal), "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    html = (tmp_path / "rep" / "run.html").read_text()
    assert 'data-fig="calibration-history-knee_ankle"' in html and "at a bound" in html
