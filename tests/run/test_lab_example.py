"""The lab example of docs/lab-data.md: its files, and its four commands giving the docs' figures.

C3D trials of raw EMG + MVC series + trimmed .osim (example_data/lab_c3d) + walk36's IK and ID
-> import -> normalise -> calibrate -> run -> report, by tools/lab_example.py.
"""
from __future__ import annotations

import importlib.util
import re

import pytest
from conftest import REPO
from numeric_text import assert_matches_printed, printed_line_problem

from nmsctl.io.c3d import read_c3d_analogs, read_c3d_events
from nmsctl.setup.calibrate_xml import read_calibration_setup

DOC = (REPO / "docs" / "lab-data.md").read_text()
LAB = REPO / "example_data" / "lab_c3d"


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("lab_example", REPO / "tools" / "lab_example.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_lab_files_are_small_attributed_and_readable():
    size = sum(p.stat().st_size for p in LAB.iterdir())
    assert size < 1e6
    text = (LAB / "ATTRIBUTION.md").read_text()
    assert "Apache-2.0" in text and "synthetic" in text and (LAB / "LICENSE-Apache-2.0.txt").is_file()
    a, b = read_c3d_analogs(LAB / "walk_a.c3d"), read_c3d_analogs(LAB / "walk_b.c3d")
    assert a.table.labels == b.table.labels and len(a.table.labels) == 9
    assert a.analog_rate == 1000 and a.table.time[0] == pytest.approx(6.0) and b.table.time[0] == pytest.approx(10.0)
    assert b.first_frame == 1001
    strikes = [e for e in read_c3d_events(LAB / "walk_b.c3d") if (e.context, e.label) == ("Right", "Foot Strike")]
    assert len(strikes) == 5
    assert [e.label for e in read_c3d_events(LAB / "mvc.c3d")][0] == "MVC plantarflexion"


def test_setups_read_and_walkthrough_commands_are_the_tools(tool, tmp_path):
    block = re.search(r"## The example end to end.*?```bash\n(.*?)```", DOC, re.S).group(1)
    cmd = " ".join(block.replace("\\\n", " ").split())
    assert " ".join(["nmsctl", *tool.IMPORT]) in cmd
    for line in ("nmsctl calibrate setups/calibrate_lab_c3d.xml",
                 "nmsctl run setups/lab_c3d.xml --model results/calibrate_lab_c3d/gait2392_knee_ankle_r_calibrated.xml",
                 "nmsctl report setups/lab_c3d.xml --calibration results/calibrate_lab_c3d"):
        assert line in cmd
    model = tmp_path / "results" / "lab_c3d_model" / "gait2392_knee_ankle_r.xml"
    model.parent.mkdir(parents=True)
    model.write_text((REPO / "models" / "gait2392_knee_ankle_r.xml").read_text())
    cal = tool._copy_setup("calibrate_lab_c3d.xml", tmp_path, {
        "<model>../results/lab_c3d_model/gait2392_knee_ankle_r.xml</model>": f"<model>{model}</model>"})
    setup = read_calibration_setup(cal)
    assert setup.normalisation.method == "mvc" and [t.name for t in setup.trials] == ["walk_a"]
    assert [t.name for t in setup.validation_trials] == ["walk_b"]
    assert LAB / "mvc.c3d" in setup.input_files
    # the C3D foot strikes are the cycles of the calibration's cycle bootstrap
    text = cal.read_text().replace("<step ", '<uncertainty bootstrap="2" over="cycles"/>\n  <step ', 1)
    cal.write_text(text)
    setup = read_calibration_setup(cal)
    strikes = [e.time_s for e in read_c3d_events(LAB / "walk_a.c3d")]
    assert setup.uncertainty["cycle_starts"]["walk_a"] == pytest.approx(strikes) and len(strikes) == 3


@pytest.mark.slow
def test_lab_example_gives_the_docs_figures(tool, tmp_path):
    """Import -> calibrate -> run -> report; the table of docs/lab-data.md is this run's."""
    pytest.importorskip("opensim")
    res = tool.run_example(tmp_path)
    assert res["import"].startswith("nmsctl import-osim")
    start, end, n = res["objective"]
    # the document's figures to one unit of their last digit (another machine may round the other way)
    printed = re.search(r"objective ([\d.]+) → ([\d.]+) in ([\d,]+) of at most 4,000 evaluations", DOC).groups()
    for value, text, what in zip((start, end, n), (printed[0], printed[1], printed[2].replace(",", "")),
                                 ("objective start", "objective", "evaluations"), strict=True):
        assert_matches_printed(value, text, what)
    for row in tool.markdown(res).splitlines() + tool.agreement_markdown(res).splitlines():
        assert printed_line_problem(row, DOC) is None, printed_line_problem(row, DOC)
    html = (tmp_path / "results" / "report" / "run.html").read_text()
    assert "walk_b: excitations" in html and "MVC mvc.c3d" in html and "method mvc" in html
