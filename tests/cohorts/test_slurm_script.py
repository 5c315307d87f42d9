"""The generated SLURM array script, run as a task would run it (bash with SLURM_ARRAY_TASK_ID
set; the real one-node cluster is tests/cohorts/test_batch_slurm.py): a task without a line, a node
without the submit host's files, and hostile option values and paths."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from cases import walk36_run_setup as _run
from click.testing import CliRunner
from conftest import DEADLINE_S

from nmsctl.cli.main import cli


def _script(tmp_path, *extra, setups=None) -> Path:
    setups = setups or [_run(tmp_path / "S1.xml", tmp_path / "unused")]
    r = CliRunner().invoke(cli, ["slurm", *map(str, setups), "-o", str(tmp_path / "jobs"), "--results-root",
                                 str(tmp_path / "res"), *extra])
    assert r.exit_code == 0, r.output
    return tmp_path / "jobs" / "nmsctl_array.sbatch"


def _task(script: Path, task_id, cwd=None, **env):
    e = {k: v for k, v in os.environ.items() if not k.startswith("SLURM_")}
    if task_id is not None:
        e["SLURM_ARRAY_TASK_ID"] = str(task_id)
    e.update(env)
    return subprocess.run(["bash", str(script)], env=e, capture_output=True, text=True, cwd=cwd or script.parent,
                          timeout=DEADLINE_S)


def _last_line(p) -> str:
    lines = p.stderr.strip().splitlines()
    return lines[-1] if lines else ""


def test_a_task_runs_its_line(tmp_path):
    script = _script(tmp_path)
    p = _task(script, 1)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "res" / "S1" / "metrics.json").is_file()


@pytest.mark.parametrize("task_id, says", [(2, "task 2 has no line in"), (0, "task 0 has no line in"),
                                           (None, "SLURM_ARRAY_TASK_ID is not set"),
                                           ("1p;e touch PWNED", "is not a task number"),
                                           ("", "SLURM_ARRAY_TASK_ID is not set")])
def test_a_task_without_a_line_says_so(tmp_path, task_id, says):
    """`read ... < <(sed ...)` under set -e exited 1 at once for a task id with no line: the
    'has no line' message never printed."""
    script = _script(tmp_path)
    p = _task(script, task_id)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert _last_line(p).startswith("nmsctl: error: ") and says in _last_line(p), p.stderr
    assert not (tmp_path / "jobs" / "PWNED").exists() and not (tmp_path / "res").exists()


def test_a_node_without_the_interpreter_says_the_job_needs_a_shared_file_system(tmp_path, monkeypatch):
    """The script calls the submit host's venv Python by its absolute path: on a node that does
    not see it, say which path is missing and what the job needs."""
    monkeypatch.setattr(sys, "executable", str(tmp_path / "venv-on-the-login-node" / "bin" / "python"))
    script = _script(tmp_path)
    p = _task(script, 1)
    assert p.returncode == 2, p.stderr
    line = _last_line(p)
    assert str(tmp_path / "venv-on-the-login-node" / "bin" / "python") in line, line
    assert "shared with the submit host" in line and "docs/cohorts.md" in line, line


@pytest.mark.parametrize("missing", ["setup", "list"])
def test_a_node_without_the_setup_or_the_list_says_which_path(tmp_path, missing):
    setup = _run(tmp_path / "S1.xml", tmp_path / "unused")
    script = _script(tmp_path, setups=[setup])
    gone = setup if missing == "setup" else tmp_path / "jobs" / "setups.tsv"
    gone.unlink()
    p = _task(script, 1)
    assert p.returncode == 2, p.stderr
    line = _last_line(p)
    assert str(gone) in line and "shared with the submit host" in line, line
    assert not (tmp_path / "res").exists()


def test_job_folder_with_a_newline_cannot_inject_commands(tmp_path):
    """`-o $'jobs\\n$(touch PWNED)\\n'` exited 0 and the script, run as a task, created PWNED
    (the newline ended the '#SBATCH --output' comment line)."""
    setup = _run(tmp_path / "S1.xml", tmp_path / "unused")
    jobs = str(tmp_path / "jobs") + "\n$(touch PWNED)\n"
    r = CliRunner().invoke(cli, ["slurm", str(setup), "-o", jobs, "--results-root", str(tmp_path / "res")])
    assert r.exit_code == 2 and "control character" in r.output and "-o" in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S1.xml"]


@pytest.mark.parametrize("option, value", [("--mem", "2G\n"), ("--time", "01:00:00\n"), ("--mem", "2G\n#SBATCH -x"),
                                           ("--time", "30\n"), ("--partition", "p\n"), ("--account", "a\n"),
                                           ("--job-name", "n\n"), ("--results-root", "res\n$(touch PWNED)")])
def test_option_values_with_a_final_newline_are_refused(tmp_path, monkeypatch, option, value):
    """A regex '$' matches before a final newline: '2G\\n' and '01:00:00\\n' passed and wrote a
    broken script."""
    monkeypatch.chdir(tmp_path)
    setup = _run(tmp_path / "S1.xml", tmp_path / "unused")
    args = ["slurm", str(setup), "-o", str(tmp_path / "jobs"), option, value]
    if option != "--results-root":
        args += ["--results-root", str(tmp_path / "res")]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2 and option in r.output, r.output
    assert not (tmp_path / "jobs").exists() and not (tmp_path / "PWNED").exists()


@pytest.mark.parametrize("char", ["\r", "\x1b", "\x7f", "\t"])
def test_setup_paths_with_control_characters_are_refused(tmp_path, char):
    setup = _run(tmp_path / f"S{char}1.xml", tmp_path / "unused")
    r = CliRunner().invoke(cli, ["slurm", str(setup), "-o", str(tmp_path / "jobs")])
    assert r.exit_code == 2 and "control character" in r.output, r.output
    assert not (tmp_path / "jobs").exists()


def test_shell_characters_in_every_path_stay_data(tmp_path):
    """A job folder, results root and setup whose names are shell code (no control characters,
    so allowed): quoted everywhere in the script; a task runs and nothing else happens."""
    d = tmp_path / "$(touch PWNED) `touch PWNED2`; touch PWNED3 'q\" 50%j"
    d.mkdir()
    setup = _run(d / "S1.xml", d / "unused")
    r = CliRunner().invoke(cli, ["slurm", str(setup), "-o", str(d / "jobs $(id)"), "--results-root",
                                 str(d / "res;ls")])
    assert r.exit_code == 0, r.output
    script = d / "jobs $(id)" / "nmsctl_array.sbatch"
    assert subprocess.run(["bash", "-n", str(script)]).returncode == 0
    p = _task(script, 1, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (d / "res;ls" / "S1" / "metrics.json").is_file()
    assert not [p for p in tmp_path.rglob("PWNED*")]
