"""`nmsctl report` checks that the results belong to the setup it is given and to each other: the
setup's SHA-256 against the provenance, one run id in results.h5 and metrics.json, the files
against their commit's manifest, the results directory not replaced while it is read, and
joint moments that are numbers. Exit 2 naming the file, no page written."""
from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from minimal import write_minimal

from nmsctl.cli.main import cli


@pytest.fixture
def case(tmp_path):
    """Setup a.xml run into out_a; b.xml (another trial window) into out_b (a run is ~1 s; made in
    place, since the provenance names the setups where they are)."""
    d = tmp_path / "c"
    d.mkdir()
    a = write_minimal(d)
    a = a.rename(d / "a.xml")
    b = d / "b.xml"
    b.write_text(a.read_text().replace('<timeRange start="0.1" end="0.9"/>', '<timeRange start="0.2" end="0.8"/>'))
    for s, out in ((a, "out_a"), (b, "out_b")):
        r = CliRunner().invoke(cli, ["-q", "run", str(s), "-o", str(d / out)])
        assert r.exit_code == 0, r.output
    return d


def _report(*args):
    return CliRunner().invoke(cli, ["report", *map(str, args)])


def _refused(r, rep, *needles):
    assert r.exit_code == 2, r.output
    assert r.output.startswith("nmsctl: error: ") and "Traceback" not in r.output, r.output
    for n in needles:
        assert n in r.output, r.output
    assert not rep.exists()


def test_results_made_by_another_setup_are_refused(case):
    """`report b.xml --results out_a` gave exit 0 and a page of a.xml's results titled as b's."""
    rep = case / "rep"
    r = _report(case / "b.xml", "--results", case / "out_a", "-o", rep)
    _refused(r, rep, str(case / "out_a" / "metrics.json"), "another setup", str(case / "a.xml"))
    assert _report(case / "a.xml", "--results", case / "out_a", "-o", rep).exit_code == 0


def test_setup_edited_since_the_run_is_a_warning(case):
    """The same setup file, changed in what the results depend on (the tendon model): the page
    shows the earlier version's results, and says so; a comment added is no change."""
    a = case / "a.xml"
    a.write_text(a.read_text().replace("<nmsctlRun version=\"1\">", "<nmsctlRun version=\"1\">\n<!-- edited -->"))
    r = _report(a, "--results", case / "out_a", "-o", case / "rep")
    assert r.exit_code == 0 and "warning" not in r.output, r.output
    a.write_text(a.read_text().replace("<tendon>elastic</tendon>", "<tendon>stiff</tendon>"))
    r = _report(a, "--results", case / "out_a", "-o", case / "rep")
    assert r.exit_code == 0, r.output
    assert any(ln.startswith("warning: ") and str(a) in ln and "changed since" in ln for ln in r.output.splitlines())


@pytest.mark.parametrize("name", ["metrics.json", "results.h5"])
def test_a_file_of_another_run_beside_the_others_is_refused(case, name):
    """A metrics.json (or results.h5) of out_b copied into out_a: the page mixed two runs."""
    shutil.copy(case / "out_b" / name, case / "out_a" / name)
    rep = case / "rep"
    _refused(_report(case / "out_a", "-o", rep), rep, str(case / "out_a" / name), "another run")


def test_mixed_files_are_refused_without_the_manifest_too(case):
    """Results copied without their hidden marker (cp out/* elsewhere): the run ids still tell."""
    (case / "out_a" / ".nmsctl-results").unlink()
    shutil.copy(case / "out_b" / "metrics.json", case / "out_a" / "metrics.json")
    rep = case / "rep"
    _refused(_report(case / "out_a", "-o", rep), rep, "metrics.json", "another run", "run id")


def test_a_results_directory_replaced_while_it_is_read_is_refused(case, monkeypatch):
    """Another command's commit swapping out_a between the report's reads of results.h5 and
    metrics.json (a run finishing meanwhile): the page mixed both runs' files."""
    import nmsctl.report.data as data

    real = data._json

    def swap_then_read(path):
        if path.name == "metrics.json" and not (case / "old_a").exists():
            (case / "out_a").rename(case / "old_a")
            shutil.copytree(case / "out_b", case / "out_a")
        return real(path)

    monkeypatch.setattr(data, "_json", swap_then_read)
    rep = case / "rep"
    _refused(_report(case / "out_a", "-o", rep), rep, str(case / "out_a"), "replaced", "run the report again")


def _set_moments(run, fn):
    with h5py.File(run / "results.h5", "r+") as h5:
        ds = h5["t1"]["joint_moments"]
        ds[...] = fn(ds[()])
    (run / ".nmsctl-results").unlink()  # a hand-edited file: only the values can tell


def test_all_nan_joint_moments_are_refused(case):
    _set_moments(case / "out_a", lambda m: np.full_like(m, np.nan))
    rep = case / "rep"
    _refused(_report(case / "out_a", "-o", rep), rep, "results.h5", "'/t1/joint_moments'", "knee",
             "not a number in every frame")


def test_some_nan_joint_moments_are_a_warning_with_the_count(case):
    def some(m):
        m = m.copy()
        m[:7, 0] = np.nan
        return m

    _set_moments(case / "out_a", some)
    r = _report(case / "out_a", "-o", case / "rep")
    assert r.exit_code == 0, r.output
    line = next((ln for ln in r.output.splitlines() if ln.startswith("warning: ") and "joint_moments" in ln), "")
    assert "7 of" in line and "knee" in line and "t1" in line, r.output


def test_consistent_results_still_report(case):
    r = _report(case / "out_a", case / "out_b", "-o", case / "rep")
    assert r.exit_code == 0, r.output
    assert (case / "rep" / "cohort.html").is_file()
    m = json.loads((case / "out_a" / "metrics.json").read_text())
    with h5py.File(case / "out_a" / "results.h5") as h5:
        assert m["provenance"]["run_id"] == h5.attrs["run_id"]


def test_a_copy_given_cycle_starts_after_the_run_is_the_same_setup(case):
    """<cycleStarts> (ignored by run) added to a copy of the setup for the report: the results
    are still that setup's (same inputs, same values); a copy that names other data is not."""
    a = case / "a.xml"
    copy = case / "a_report.xml"
    copy.write_text(a.read_text().replace('<timeRange start="0.1" end="0.9"/>',
                                          '<timeRange start="0.1" end="0.9"/>\n    <cycleStarts>0.2 0.6</cycleStarts>')
                    .replace("<resultsDirectory>out</resultsDirectory>", "<resultsDirectory>out_a</resultsDirectory>"))
    r = _report(copy, "-o", case / "rep")
    assert r.exit_code == 0 and "warning" not in r.output, r.output
    other = case / "other_emg.sto"
    other.write_text((case / "emg.sto").read_text().replace("0.2", "0.25", 1))
    copy.write_text(copy.read_text().replace('file="emg.sto"', 'file="other_emg.sto"'))
    rep = case / "rep2"
    _refused(_report(copy, "-o", rep), rep, "another setup")


def test_setup_results_identity_follows_what_run_computes_with(tmp_path):
    """The identity ignores what run ignores (cycleStarts, resultsDirectory, description, comments,
    layout, how a file is named) and sees every value and each file's contents in its role."""
    from nmsctl.setup.run_xml import setup_results_identity

    setup = write_minimal(tmp_path)
    base = setup_results_identity(setup)
    text = setup.read_text()
    same = [text.replace("<resultsDirectory>out</resultsDirectory>", "<resultsDirectory>elsewhere</resultsDirectory>"),
            text.replace('<timeRange start="0.1" end="0.9"/>', '<timeRange start="0.1" end="0.9"/><cycleStarts>0.2'
                         '</cycleStarts>\n<!-- a note -->'),
            text.replace("<model>model.xml</model>", f"<model>{tmp_path / 'model.xml'}</model>").replace("  ", "    "),
            text.replace('<nmsctlRun version="1">', '<nmsctlRun version="1"><description>x</description>')]
    other = [text.replace("<tendon>elastic</tendon>", "<tendon>stiff</tendon>"),
             text.replace('<timeRange start="0.1" end="0.9"/>', '<timeRange start="0.1" end="0.8"/>'),
             text.replace('file="ik.mot"', 'file="ik2.mot"')]
    (tmp_path / "ik2.mot").write_text((tmp_path / "ik.mot").read_text().replace("endheader", "endheader\n", 1))
    for k, t in enumerate(same):
        (tmp_path / f"same{k}.xml").write_text(t)
        assert setup_results_identity(tmp_path / f"same{k}.xml") == base, k
    for k, t in enumerate(other):
        (tmp_path / f"other{k}.xml").write_text(t)
        assert setup_results_identity(tmp_path / f"other{k}.xml") != base, k
    (tmp_path / "ik.mot").write_text((tmp_path / "ik.mot").read_text() + "\n")  # same name, other contents
    assert setup_results_identity(setup) != base
