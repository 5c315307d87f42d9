"""A command that fails after it started its results commit leaves nothing behind: not even the
folders it created for the results directory (an empty ``results/`` after a refused calibration)."""
from __future__ import annotations

from click.testing import CliRunner
from minimal import write_minimal

from nmsctl.cli.main import cli


def test_failed_run_removes_the_folders_it_created(tmp_path):
    setup = write_minimal(tmp_path)
    (tmp_path / "ik.mot").write_text("not a motion file\n")  # found by the trial loader, inside the commit
    before = sorted(p.name for p in tmp_path.iterdir())
    r = CliRunner().invoke(cli, ["run", str(setup), "-o", str(tmp_path / "new" / "deeper" / "out")])
    assert r.exit_code == 2, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_failed_run_keeps_folders_that_existed_or_hold_other_files(tmp_path):
    setup = write_minimal(tmp_path)
    (tmp_path / "ik.mot").write_text("not a motion file\n")
    (tmp_path / "new" / "deeper").mkdir(parents=True)
    (tmp_path / "new" / "mine.txt").write_text("x")
    r = CliRunner().invoke(cli, ["run", str(setup), "-o", str(tmp_path / "new" / "deeper" / "a" / "b" / "out")])
    assert r.exit_code == 2, r.output
    assert sorted(str(p.relative_to(tmp_path)) for p in (tmp_path / "new").rglob("*")) == ["new/deeper", "new/mine.txt"]


def test_successful_run_keeps_the_folders(tmp_path):
    setup = write_minimal(tmp_path)
    r = CliRunner().invoke(cli, ["run", str(setup), "-o", str(tmp_path / "new" / "out")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "new" / "out" / "metrics.json").is_file()
