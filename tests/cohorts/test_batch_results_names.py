"""With ``-o`` (batch) or ``--results-root`` (slurm), each setup's results go to DIR/<setup file
name without .xml>: that name follows the rules of trial names (nmsctl.check.check_name), so a
setup named ``...xml`` (stem ``..``) cannot put its results beside DIR and replace another run's,
nor ``..xml`` (stem ``.``) write into DIR itself."""
from __future__ import annotations

import json
import shutil

import pytest
from cases import walk36_run_setup as _run
from click.testing import CliRunner

from nmsctl.batch import shown
from nmsctl.cli.main import cli

BAD_NAMES = [("...xml", "'..'"), ("..xml", "not allowed"), (".hidden.xml", "not allowed"),
             ("a..b.xml", "'..'"), ("two words.xml", "not allowed"), ("metrics.json.xml", "reserved"),
             ("nul.xml", "reserved"), ("x\n.xml", "not allowed"), ("-x.xml", "not allowed"),
             ("caf\u00e9.xml", "not allowed")]


def _snapshot(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture(scope="module")
def earlier_run(tmp_path_factory):
    """Results of an earlier batch (prev/S1), made once and copied into each case."""
    d = tmp_path_factory.mktemp("earlier")
    r = CliRunner().invoke(cli, ["batch", str(_run(d / "S1.xml", d / "prev" / "S1")), "--summary", str(d / "s.json")])
    assert r.exit_code == 0, r.output
    return d / "prev"


@pytest.mark.parametrize("name, reason", BAD_NAMES, ids=[repr(n)[1:-5] for n, _ in BAD_NAMES])
@pytest.mark.parametrize("command", ["batch", "slurm"])
def test_results_name_from_a_setup_file_name_follows_the_name_rules(tmp_path, earlier_run, name, reason, command):
    """Exit 2 naming the setup file, before anything is written; the previous run's results
    beside -o (prev/) are untouched."""
    setups = tmp_path / "setups"
    setups.mkdir()
    setup = _run(setups / name, tmp_path / "unused")
    prev = tmp_path / "prev"
    shutil.copytree(earlier_run, prev)
    before = _snapshot(tmp_path)
    if command == "batch":
        args = ["batch", str(setup), "-o", str(prev / "batch")]
    else:
        args = ["slurm", str(setup), "-o", str(tmp_path / "jobs"), "--results-root", str(prev / "batch")]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("nmsctl: error: "), r.output
    assert shown(setup) in lines[0] and reason in lines[0] and "rename the setup file" in lines[0], lines[0]
    assert _snapshot(tmp_path) == before
    assert json.loads((prev / "S1" / "metrics.json").read_text())["provenance"]["setup"] == str(
        earlier_run.parent / "S1.xml")


@pytest.mark.slow
def test_all_bad_names_at_once_and_good_names_run(tmp_path):
    """Every bad name in one message; without -o the file name does not matter (the setup's own
    <resultsDirectory> is used) and a good name runs."""
    bad = [_run(tmp_path / n, tmp_path / f"r{k}") for k, n in enumerate(("...xml", "..xml"))]
    good = _run(tmp_path / "S01_run.2.xml", tmp_path / "unused")
    r = CliRunner().invoke(cli, ["batch", *map(str, bad), str(good), "-o", str(tmp_path / "out")])
    assert r.exit_code == 2 and r.output.startswith("nmsctl: error: 2 problems found:"), r.output
    assert all(str(b) in r.output for b in bad) and str(good) not in r.output
    assert not (tmp_path / "out").exists()
    r = CliRunner().invoke(cli, ["batch", str(bad[0]), "--summary", str(tmp_path / "s.json")])
    assert r.exit_code == 0 and (tmp_path / "r0" / "metrics.json").is_file(), r.output
    r = CliRunner().invoke(cli, ["batch", str(good), "-o", str(tmp_path / "out")])
    assert r.exit_code == 0 and (tmp_path / "out" / "S01_run.2" / "metrics.json").is_file(), r.output


@pytest.mark.parametrize("name", ["t1\n", "t1\r", "S01\n\n"])
def test_a_name_ending_in_a_newline_is_refused(name):
    """NAME_PATTERN used ``match`` with ``$``, which matches before a final newline: ``"t1\\n"``
    passed as a trial (and results directory) name."""
    from nmsctl.check import check_name
    from nmsctl.errors import InputError

    with pytest.raises(InputError, match="not allowed"):
        check_name(name, "trial name")
