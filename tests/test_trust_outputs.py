"""Fault injection for what nmsctl writes: containment, inputs never written, all-or-nothing
results, locks, signals on real subprocesses, disk full, and the install/cache layout.

Organised by the kinds of the trust issue: (1) names become paths, (2) inputs overwritten,
(3) all-or-nothing results, (4) signals and faults, (8) install and kernel cache. Every case
asserts the exit code, the one line that names the file:line or the option, and what is on disk
afterwards (nothing outside the results directory, inputs byte-identical, previous results
intact or new results complete).
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from badinput import edit
from conftest import DEADLINE_S
from minimal import write_minimal
from nmsctl.cli.main import cli
from nmsctl.setup.model_xml import read_model

REPO = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------------------- helpers
@pytest.fixture
def runner():
    return CliRunner()


def minimal_case(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    return write_minimal(folder)


@pytest.fixture
def setup(tmp_path):
    return minimal_case(tmp_path / "case")


def snapshot(root: Path) -> dict[str, str]:
    """SHA-256 of every file below ``root`` (relative names), to prove nothing changed."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def error_line(result, code=2, *needles):
    assert result.exit_code == code, result.output
    out = result.output.strip()
    assert "Traceback" not in out, out
    assert out.startswith("nmsctl: error: "), out
    for n in needles:
        assert n in out, out
    return out


def no_leftovers(parent: Path):
    return not [p for p in parent.iterdir() if any(k in p.name for k in (".nmsctl-stage-", ".nmsctl-old-", ".nmsctl-lock"))]


def set_trial_name(setup: Path, name: str) -> None:
    setup.write_text(setup.read_text().replace('<trial name="t1">', f'<trial name="{name}">'))


def nmsctl_cmd(*args) -> list[str]:
    return [sys.executable, "-m", "nmsctl", *map(str, args)]


def subprocess_env(**extra) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.update(extra)
    return env


def wait_for(predicate, timeout=DEADLINE_S, interval=0.005):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if predicate():
            return True
        time.sleep(interval)
    return False


# ------------------------------------------------------------------------- (1) names become paths
UNSAFE_TRIAL_NAMES = [
    ("../../x", "path separator"), ("../x", "path separator"), ("x..y", "'..'"), ("a/b", "path separator"), ("a\\\\b", "path separator"),
    ("/tmp/abs", "path separator"), ("..", "'..'"), (".", "not allowed"), ("", "empty"),
    ("results.h5", "reserved"), ("metrics.json", "reserved"), ("CON", "reserved"), ("nul.txt", "reserved"),
    ("x" * 150, "characters long"), ("two words", "not allowed"), ("-leading", "not allowed"),
    (".hidden", "not allowed"), ("tab\tname", "not allowed"), ("caf\u00e9", "not allowed"),
    ("semi;colon", "not allowed"), ("star*", "not allowed"),
]


@pytest.mark.parametrize("name, reason", UNSAFE_TRIAL_NAMES, ids=[repr(n[0])[:20] for n in UNSAFE_TRIAL_NAMES])
def test_unsafe_trial_name_is_rejected_before_anything_is_written(runner, setup, tmp_path, name, reason):
    set_trial_name(setup, name)
    before = snapshot(tmp_path)
    for extra in ([], ["--check"]):
        r = runner.invoke(cli, ["run", str(setup), *extra])
        error_line(r, 2, f"{setup}:", "<trial>", reason)
        assert len(r.output.strip().splitlines()) == 1
    assert snapshot(tmp_path) == before  # nothing written anywhere (no results, no stray .sto)


@pytest.mark.parametrize("name", ["walk-1", "S01_run.2", "trial+3", "A"])
def test_safe_trial_names_run(runner, setup, name):
    set_trial_name(setup, name)
    r = runner.invoke(cli, ["run", str(setup)])
    assert r.exit_code == 0, r.output
    assert (setup.parent / "out" / name / "joint_moments.sto").is_file()


@pytest.fixture(scope="module")
def emg_example():
    return REPO / "example_data" / "hdemg_example.h5"


@pytest.mark.parametrize("muscle", ["../../x", "/abs/x", "a/b", "..", "results.h5", ""])
def test_decompose_muscle_option_cannot_become_a_path(runner, tmp_path, emg_example, muscle):
    out = tmp_path / "dec" / "out"
    r = runner.invoke(cli, ["decompose", "--emg", str(emg_example), "--muscle", muscle, "-o", str(out)])
    error_line(r, 2, "--muscle")
    assert not (tmp_path / "dec").exists() and not list(tmp_path.rglob("*openhdemg.json"))


DECOMPOSE = """<?xml version="1.0" encoding="UTF-8"?>
<nmsctlDecompose version="1">
  <resultsDirectory>out</resultsDirectory>
  <grid name="{name}" muscle="{muscle}"><file>{emg}</file></grid>
</nmsctlDecompose>
"""


@pytest.mark.parametrize("name, muscle", [("../x", "ta"), ("ta", "../x"), ("/abs", "ta"), ("ok", "a\\\\b"),
                                          ("decomposition.h5", "ta")])
def test_decompose_setup_grid_and_muscle_names(runner, tmp_path, emg_example, name, muscle):
    setup = tmp_path / "d" / "dec.xml"
    setup.parent.mkdir()
    setup.write_text(DECOMPOSE.format(name=name, muscle=muscle, emg=emg_example))
    before = snapshot(tmp_path)
    r = runner.invoke(cli, ["decompose", str(setup), "--check"])
    error_line(r, 2, f"{setup}:4", "<grid>")
    r = runner.invoke(cli, ["decompose", str(setup)])
    error_line(r, 2, f"{setup}:4", "<grid>")
    assert snapshot(tmp_path) == before


def test_default_decompose_name_from_an_odd_file_name_is_made_safe(runner, tmp_path, emg_example):
    odd = tmp_path / "my recording (1).h5"
    odd.write_bytes(emg_example.read_bytes())
    r = runner.invoke(cli, ["decompose", "--emg", str(odd), "-o", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "o" / "my_recording__1__openhdemg.json").is_file()


@pytest.mark.parametrize("results", ["/dev/null", "/dev", "/proc/self", "/"])
def test_results_directory_in_system_places(runner, setup, results):
    error_line(runner.invoke(cli, ["run", str(setup), "-o", results]), 2, results)


# --------------------------------------------------------------------------- (2) inputs overwritten
CALIBRATION = """<?xml version="1.0" encoding="UTF-8"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <resultsDirectory>cal</resultsDirectory>
  {calibrated}
  <optimizer><leastSquares starts="1" maxEvaluations="40" polishEvaluations="0"/></optimizer>
  <step name="s"><dofs>knee</dofs>
    <parameter name="strengthCoefficient" sharing="global"><absolute lo="0.5" hi="2"/></parameter>
  </step>
  <trial name="t1">
    <excitations file="emg.sto" type="envelope">
      <mtu name="extensor"><channel weight="1">ext</channel></mtu>
    </excitations>
    <jointAngles file="ik.mot"/>
    <jointMoments file="id.sto"/>
    <timeRange start="0.1" end="0.9"/>
  </trial>
</nmsctlCalibration>
"""


def write_calibration(setup: Path, calibrated: str = "") -> Path:
    cal = setup.parent / "calibrate.xml"
    cal.write_text(CALIBRATION.format(calibrated=calibrated))
    return cal


@pytest.mark.parametrize("target", ["../model.xml", "{abs}/model.xml", "../emg.sto", "{abs}/id.sto",
                                    "../../elsewhere.xml", "sub/model.xml", "model.txt", "../cal/../model.xml"])
def test_calibrated_model_can_never_replace_an_input(runner, setup, target):
    folder = setup.parent
    cal = write_calibration(setup, f"<calibratedModel>{target.format(abs=folder)}</calibratedModel>")
    before = snapshot(folder.parent)
    r = runner.invoke(cli, ["calibrate", str(cal)])
    error_line(r, 2, f"{cal}:6", "<calibratedModel>")
    assert snapshot(folder.parent) == before


def test_calibrated_model_goes_where_minus_o_says(runner, setup, tmp_path):
    cal = write_calibration(setup, "<calibratedModel>subject_cal.xml</calibratedModel>")
    before = snapshot(setup.parent)
    r = runner.invoke(cli, ["calibrate", str(cal), "-o", str(tmp_path / "elsewhere")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "elsewhere" / "subject_cal.xml").is_file()
    assert (tmp_path / "elsewhere" / "calibration.json").is_file()
    assert snapshot(setup.parent) == before  # nothing beside the setup, not even the default 'cal'
    report = json.loads((tmp_path / "elsewhere" / "calibration.json").read_text())
    assert report["calibrated_model"].endswith("subject_cal.xml")


def test_calibrated_model_old_style_path_inside_results_is_accepted(runner, setup):
    cal = write_calibration(setup, "<calibratedModel>cal/old_style.xml</calibratedModel>")
    r = runner.invoke(cli, ["calibrate", str(cal)])
    assert r.exit_code == 0, r.output
    assert (setup.parent / "cal" / "old_style.xml").is_file()


@pytest.mark.parametrize("where", ["setup_dir", "model_file", "data_file"])
def test_results_directory_that_holds_or_is_an_input(runner, setup, where):
    folder = setup.parent
    target = {"setup_dir": folder, "model_file": folder / "model.xml", "data_file": folder / "emg.sto"}[where]
    before = snapshot(folder)
    r = runner.invoke(cli, ["run", str(setup), "-o", str(target)])
    error_line(r, 2, str(target))
    assert snapshot(folder) == before


def test_model_inside_the_results_directory_it_would_replace(runner, setup):
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    out = setup.parent / "out"
    inside = out / "model_copy.xml"
    inside.write_bytes((setup.parent / "model.xml").read_bytes())
    # a file that the user put in a results directory is an input here: never deleted by the swap
    before = snapshot(out)
    r = runner.invoke(cli, ["run", str(setup), "--model", str(inside)])
    error_line(r, 2, "model_copy.xml", "inside the results directory")
    assert snapshot(out) == before


def test_non_nmsctl_directory_is_never_replaced(runner, setup, tmp_path):
    mine = tmp_path / "my_thesis"
    mine.mkdir()
    (mine / "chapter1.tex").write_text("precious")
    r = runner.invoke(cli, ["run", str(setup), "-o", str(mine)])
    error_line(r, 2, "not written by nmsctl")
    assert (mine / "chapter1.tex").read_text() == "precious" and len(list(mine.iterdir())) == 1


def test_empty_existing_directory_is_used(runner, setup, tmp_path):
    (tmp_path / "empty").mkdir()
    assert runner.invoke(cli, ["run", str(setup), "-o", str(tmp_path / "empty")]).exit_code == 0
    assert (tmp_path / "empty" / "results.h5").is_file()


def test_import_ceinms_rt_cannot_overwrite_its_subject(runner, shared_data):
    subject = shared_data / "gait-ceinms-rt" / "subject_calibrated.xml"
    splines = shared_data / "gait-ceinms-rt" / "spline_coefficients"
    before = subject.read_bytes()
    r = runner.invoke(cli, ["import-ceinms-rt", str(subject), "--splines", str(splines), "-o", str(subject)])
    error_line(r, 2, "-o", "also an input")
    assert subject.read_bytes() == before


@pytest.mark.requires_data
def test_import_never_replaces_a_file_nmsctl_did_not_write(runner, shared_data, tmp_path):
    """-o onto someone's file used to replace it silently (any name, even notes.txt)."""
    subject = shared_data / "gait-ceinms-rt" / "subject_calibrated.xml"
    splines = shared_data / "gait-ceinms-rt" / "spline_coefficients"
    args = ["import-ceinms-rt", str(subject), "--splines", str(splines), "-o"]
    for name, needle in (("notes.xml", "exists and was not written by nmsctl"), ("notes.txt", "must end with .xml")):
        (tmp_path / name).write_text("precious\n")
        error_line(runner.invoke(cli, [*args, str(tmp_path / name)]), 2, f"{tmp_path / name}", needle)
        assert (tmp_path / name).read_text() == "precious\n"
    out = tmp_path / "model.xml"
    for _ in range(2):  # a model nmsctl wrote is replaced
        r = runner.invoke(cli, [*args, str(out)])
        assert r.exit_code == 0, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.xml", "notes.txt", "notes.xml"]


def test_inputs_byte_identical_after_a_full_run_and_calibration(runner, setup):
    folder = setup.parent
    cal = write_calibration(setup)
    inputs = {p: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    assert runner.invoke(cli, ["calibrate", str(cal)]).exit_code == 0
    assert runner.invoke(cli, ["run", str(setup), "--model", str(folder / "cal" / "calibrated_model.xml")]).exit_code == 0
    assert {p: p.read_bytes() for p in inputs} == inputs


# --------------------------------------------------------------------- (3) all-or-nothing results
def test_renamed_trial_leaves_no_stale_folder(runner, setup):
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    set_trial_name(setup, "renamed")
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    out = setup.parent / "out"
    assert sorted(p.name for p in out.iterdir()) == [".nmsctl-results", "metrics.json", "renamed", "results.h5"]


def test_stiff_rerun_after_elastic_leaves_no_elastic_only_files(runner, setup):
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    assert (setup.parent / "out" / "t1" / "tendon_stiffness.sto").is_file()
    setup.write_text(setup.read_text().replace("<tendon>elastic</tendon>", "<tendon>stiff</tendon>"))
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    assert not (setup.parent / "out" / "t1" / "tendon_stiffness.sto").exists()
    assert no_leftovers(setup.parent)


@pytest.mark.parametrize("fail_at", [1, 3, 10])
def test_failure_while_writing_keeps_previous_results_exactly(runner, setup, monkeypatch, fail_at):
    import nmsctl.io.results as results

    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    out = setup.parent / "out"
    before = snapshot(out)
    setup.write_text(setup.read_text().replace("<tendon>elastic</tendon>", "<tendon>stiff</tendon>"))
    calls = {"n": 0}
    real = results.write_sto

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == fail_at:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(results, "write_sto", flaky)
    r = runner.invoke(cli, ["run", str(setup)])
    assert r.exit_code == 130 and r.output.strip() == "nmsctl: interrupted (SIGINT); no partial results were written"
    assert snapshot(out) == before
    assert no_leftovers(setup.parent)


def test_locked_results_directory_is_refused(runner, setup):
    import fcntl

    out = setup.parent / "out"
    with open(setup.parent / ".out.nmsctl-lock", "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        fh.write("nmsctl pid 99999\n")
        fh.flush()
        r = runner.invoke(cli, ["run", str(setup)])
        error_line(r, 2, "being written by", "choose another results directory")
    assert not out.exists()
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0  # free again once released


def test_leftovers_of_a_killed_run_are_recovered(runner, setup):
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    out = setup.parent / "out"
    before = snapshot(out)
    # as if SIGKILL struck between the two renames: the previous results sit in the 'old' folder
    os.replace(out, setup.parent / ".out.nmsctl-old-deadbeef")
    (setup.parent / ".out.nmsctl-stage-cafecafe").mkdir()
    (setup.parent / ".out.nmsctl-stage-cafecafe" / "results.h5").write_text("half")
    set_trial_name(setup, "bad/name")  # this run fails on input: the recovery must not depend on success
    r = runner.invoke(cli, ["run", str(setup)])
    assert r.exit_code == 2
    set_trial_name(setup, "t1")
    setup.write_text(setup.read_text().replace('<trial name="bad/name">', '<trial name="t1">'))
    r = runner.invoke(cli, ["run", str(setup)])
    assert r.exit_code == 0, r.output
    assert snapshot(out) .keys() == before.keys()
    assert no_leftovers(setup.parent)


def _sto_data(path: Path) -> str:
    text = path.read_text()
    return text[text.index("endheader"):]  # the header holds the creation time (provenance)


def test_reruns_are_bit_identical(runner, setup):
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    out = setup.parent / "out"
    first = {p.name: _sto_data(p) for p in (out / "t1").glob("*.sto")}
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    assert {p.name: _sto_data(p) for p in (out / "t1").glob("*.sto")} == first


# --------------------------------------------------------- (3, 4) real subprocesses and signals
@pytest.fixture
def slow_setup(tmp_path):
    """A setup whose run lasts long enough (~1-3 s) to be interrupted while it works."""
    setup = minimal_case(tmp_path / "case")
    text = setup.read_text()
    trial = text[text.index("<trial"):text.index("</trial>") + len("</trial>")]
    trials = "\n".join(trial.replace('name="t1"', f'name="t{i}"') for i in range(1, 13))
    setup.write_text(text.replace(trial, trials))
    return setup


def has_stage(parent: Path) -> bool:
    return any(".nmsctl-stage-" in p.name for p in parent.iterdir())


def _interactive_sigint() -> None:
    """In the child: SIGINT as in a terminal. A suite started as a background job of a
    non-interactive shell inherits SIGINT ignored (as shells do for background jobs, and as nmsctl
    then rightly keeps), which would make the SIGINT case test nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_and_freeze_mid_work(cmd, parent: Path, **popen):
    """Start ``cmd`` and stop it (SIGSTOP) while its staging directory exists, i.e. mid-work.

    Freezing makes the test independent of the machine's speed: whatever is sent next is handled
    exactly at a point where the command has started writing but not committed.
    """
    for _ in range(5):
        proc = subprocess.Popen(cmd, env=subprocess_env(), preexec_fn=_interactive_sigint, **popen)
        assert wait_for(lambda: has_stage(parent) or proc.poll() is not None, timeout=DEADLINE_S)
        os.kill(proc.pid, signal.SIGSTOP)
        if has_stage(parent) and proc.poll() is None:
            return proc
        os.kill(proc.pid, signal.SIGCONT)  # finished before we froze it: try again
        proc.communicate(timeout=DEADLINE_S)
    pytest.fail("could not catch the command while it was working")


def _previous_results(setup: Path) -> dict:
    r = subprocess.run(nmsctl_cmd("-q", "run", setup), env=subprocess_env(), capture_output=True, text=True,
                       timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    return snapshot(setup.parent / "out")


def _signalled_mid_work(cmd, cwd, sig, code) -> str:
    """Run ``cmd``, freeze it mid-work, send ``sig``, let it go on; assert exit ``code``, return stderr."""
    proc = start_and_freeze_mid_work(cmd, cwd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    proc.send_signal(sig)
    os.kill(proc.pid, signal.SIGCONT)
    _, err = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == code, err
    return err


@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGINT, 130, "SIGINT"),
                                             (signal.SIGHUP, 129, "SIGHUP")])
def test_signal_during_run_keeps_previous_results(slow_setup, sig, code, word):
    before = _previous_results(slow_setup)
    parent = slow_setup.parent
    err = _signalled_mid_work(nmsctl_cmd("run", slow_setup), parent, sig, code)
    last = err.strip().splitlines()[-1]
    assert last == f"nmsctl: {'interrupted' if word == 'SIGINT' else 'terminated'} ({word}); no partial results were written"
    assert "Traceback" not in err
    assert snapshot(parent / "out") == before
    assert no_leftovers(parent)


def _cold_cache_files(cache: Path) -> list:
    return list(cache.rglob("*.nbi")) if cache.is_dir() else []


@pytest.mark.parametrize("when", ["stage created", "first kernel cached"])
def test_signal_during_kernel_compilation_ends_with_one_line(setup, tmp_path, when):
    """A cold kernel cache (first run after installing): SIGTERM while numba compiles used to end
    stderr with a traceback of the signal raised inside a compiler callback, or with llvmlite's
    'Exception ignored ... PassBuilder' from objects torn down at exit (a clean-clone CI run saw
    it); the one line saying what happened is now the last and only word. Signalled by readiness
    (the staging directory exists: compilation about to start; the first compiled kernel is in the
    cache: compilation under way), not after a delay that a loaded or fast machine misses."""
    cache = tmp_path / "cold-cache"
    proc = subprocess.Popen(nmsctl_cmd("run", setup, "-o", tmp_path / "out"), cwd=setup.parent,
                            env=subprocess_env(NUMBA_CACHE_DIR=str(cache)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ready = (lambda: has_stage(tmp_path)) if when == "stage created" else (lambda: bool(_cold_cache_files(cache)))
    assert wait_for(lambda: ready() or proc.poll() is not None)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=DEADLINE_S)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal (a fast machine)")
    assert proc.returncode == 143, err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("nmsctl: compiling")]
    assert lines == ["nmsctl: terminated (SIGTERM); no partial results were written"], err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGINT, 130, "SIGINT")])
def test_signal_during_calibrate_keeps_previous_calibration(setup, sig, code, word):
    """The calibrated model and calibration.json of an earlier calibration survive a signal during
    the next one (a long annealing polish keeps it busy), with no staging left behind."""
    cal = write_calibration(setup)
    r = subprocess.run(nmsctl_cmd("-q", "calibrate", cal), env=subprocess_env(), capture_output=True, text=True,
                       timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    folder = setup.parent
    before = snapshot(folder / "cal")
    cal.write_text(cal.read_text().replace('maxEvaluations="40" polishEvaluations="0"',
                                           'maxEvaluations="40" polishEvaluations="200000"'))
    err = _signalled_mid_work(nmsctl_cmd("calibrate", cal), folder, sig, code)
    assert err.strip().splitlines()[-1].startswith(f"nmsctl: {'interrupted' if word == 'SIGINT' else 'terminated'} "
                                                   f"({word}); no partial results were written")
    assert "Traceback" not in err
    assert snapshot(folder / "cal") == before
    assert no_leftovers(folder)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_signal_lost_where_it_arrived_still_stops_the_commit(tmp_path):
    """Python runs signal handlers between any two bytecodes; raised inside a weakref callback the
    exception is printed and lost (seen in CI: SIGTERM during decompose, exit 0 with new
    results). The signal is remembered, and the commit raises it before swapping anything in."""
    import weakref

    from nmsctl import interrupts
    from nmsctl.io.commit import results_transaction

    rd = tmp_path / "out"
    with results_transaction(rd, command="test") as stage:
        (stage / "a.txt").write_text("old")
    interrupts.reset()
    try:
        class Thing:
            pass

        with pytest.raises(interrupts.Terminated):
            with results_transaction(rd, command="test") as stage:
                (stage / "a.txt").write_text("new")
                thing = Thing()
                weakref.finalize(thing, interrupts.handle, signal.SIGTERM, None)
                del thing  # the handler's exception is lost here ("Exception ignored in ...")
        assert (rd / "a.txt").read_text() == "old"
        assert no_leftovers(tmp_path)
    finally:
        interrupts.reset()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_signal_lost_after_the_commit_is_still_the_exit_code():
    """Lost where it arrived and after the results were complete: the command still exits
    128 + n (a scheduler sees the termination) and says the results are complete."""
    import weakref

    import click

    from nmsctl import interrupts
    from nmsctl.cli.common import error_boundary

    class Thing:
        pass

    @click.command()
    @error_boundary
    def work():
        thing = Thing()
        weakref.finalize(thing, interrupts.handle, signal.SIGTERM, None)
        del thing  # the handler's exception is lost here

    interrupts.reset()
    try:
        r = CliRunner().invoke(work, [])
    finally:
        interrupts.reset()
    assert r.exit_code == 143, r.output
    assert r.output.strip() == "nmsctl: SIGTERM received after the results were written; they are complete"


def test_sigint_inherited_ignored_stays_ignored():
    """A background job of a shell gets SIGINT ignored; nmsctl keeps it so (as every tool)."""
    from nmsctl import interrupts

    before = signal.getsignal(signal.SIGINT)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        interrupts.install()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        signal.signal(signal.SIGINT, signal.default_int_handler)
        interrupts.install()
        assert signal.getsignal(signal.SIGINT) is interrupts.handle
    finally:
        signal.signal(signal.SIGINT, before)
        for name in ("SIGTERM", "SIGHUP"):
            signal.signal(getattr(signal, name), signal.SIG_DFL)


def test_sigkill_then_rerun_recovers(slow_setup):
    _previous_results(slow_setup)
    parent = slow_setup.parent
    proc = start_and_freeze_mid_work(nmsctl_cmd("run", slow_setup), parent, stderr=subprocess.DEVNULL)
    proc.kill()
    proc.wait(timeout=DEADLINE_S)
    assert has_stage(parent)  # what SIGKILL leaves behind ...
    assert (parent / "out" / "results.h5").is_file()  # ... beside the intact previous results
    r = subprocess.run(nmsctl_cmd("-q", "run", slow_setup), env=subprocess_env(), capture_output=True, text=True,
                       timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    assert no_leftovers(parent)


def test_concurrent_runs_into_one_directory(slow_setup):
    parent = slow_setup.parent
    first = start_and_freeze_mid_work(nmsctl_cmd("-q", "run", slow_setup), parent, stderr=subprocess.PIPE,
                                      text=True)
    try:
        second = subprocess.run(nmsctl_cmd("run", slow_setup), env=subprocess_env(), capture_output=True,
                                text=True, timeout=DEADLINE_S)
    finally:
        os.kill(first.pid, signal.SIGCONT)
    assert second.returncode == 2, second.stderr
    assert second.stderr.strip().startswith("nmsctl: error: results directory ")
    assert f"is being written by nmsctl pid {first.pid}" in second.stderr
    _, err = first.communicate(timeout=DEADLINE_S)
    assert first.returncode == 0, err
    assert len([p for p in (parent / "out").iterdir() if p.is_dir()]) == 12
    assert no_leftovers(parent)


def test_signal_during_decompose_keeps_previous_results(tmp_path):
    setup = REPO / "setups" / "decompose_example.xml"
    out = tmp_path / "dec"
    r = subprocess.run(nmsctl_cmd("-q", "decompose", setup, "-o", out), env=subprocess_env(), capture_output=True,
                       text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    before = snapshot(out)
    proc = start_and_freeze_mid_work(nmsctl_cmd("decompose", setup, "-o", out), tmp_path, stderr=subprocess.PIPE,
                                     stdout=subprocess.DEVNULL, text=True)
    proc.send_signal(signal.SIGTERM)
    os.kill(proc.pid, signal.SIGCONT)
    _, err = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "nmsctl: terminated (SIGTERM); no partial results were written"
    assert snapshot(out) == before
    assert no_leftovers(tmp_path)


def _limit_file_size(kib):
    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (kib * 1024, kib * 1024))
    return apply


@pytest.mark.parametrize("kib", [1, 300])
def test_file_size_limit_is_one_line_and_keeps_previous_results(slow_setup, kib):
    before = _previous_results(slow_setup)
    parent = slow_setup.parent
    slow_setup.write_text(slow_setup.read_text().replace("<tendon>elastic</tendon>", "<tendon>stiff</tendon>"))
    r = subprocess.run(nmsctl_cmd("run", slow_setup), env=subprocess_env(), capture_output=True, text=True,
                       timeout=DEADLINE_S, preexec_fn=_limit_file_size(kib))
    assert r.returncode == 3, (r.returncode, r.stderr)
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("nmsctl: error: file too large"), r.stderr
    assert "Traceback" not in r.stderr and "Segmentation" not in r.stderr
    assert snapshot(parent / "out") == before
    assert no_leftovers(parent)


def test_full_filesystem_is_one_line_and_keeps_previous_results(slow_setup, tmp_path):
    """A real full filesystem: a 600 KiB tmpfs (needs mount rights; skipped otherwise)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    m = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(mnt)], capture_output=True)
    if m.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {m.stderr.decode().strip()}")
    try:
        small = minimal_case(mnt / "case")
        r = subprocess.run(nmsctl_cmd("-q", "run", small), env=subprocess_env(), capture_output=True, text=True,
                           timeout=DEADLINE_S)
        assert r.returncode == 0, r.stderr
        before = snapshot(mnt / "case" / "out")
        big = slow_setup.read_text().replace("<resultsDirectory>out</resultsDirectory>",
                                             "<resultsDirectory>out</resultsDirectory>")
        small.write_text(big)
        r = subprocess.run(nmsctl_cmd("run", small), env=subprocess_env(), capture_output=True, text=True,
                           timeout=DEADLINE_S)
        assert r.returncode == 3, (r.returncode, r.stderr)
        assert r.stderr.strip().splitlines()[-1].startswith("nmsctl: error: no space left on the device"), r.stderr
        assert snapshot(mnt / "case" / "out") == before
        assert no_leftovers(mnt / "case")
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def test_results_parent_is_a_file(runner, setup, tmp_path):
    (tmp_path / "afile").write_text("x")
    error_line(runner.invoke(cli, ["run", str(setup), "-o", str(tmp_path / "afile" / "out")]), 2, "is a file")
    assert (tmp_path / "afile").read_text() == "x"


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root ignores directory permissions")
def test_results_parent_read_only(runner, setup, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        error_line(runner.invoke(cli, ["run", str(setup), "-o", str(ro / "out")]), 2, "not writable")
    finally:
        ro.chmod(0o755)


def test_simulate_creates_missing_folders(runner, tmp_path):
    out = tmp_path / "new" / "dir" / "sim.h5"
    r = runner.invoke(cli, ["simulate", "hdemg", "-o", str(out), "--duration", "6", "--units", "5"])
    assert r.exit_code == 0, r.output
    assert out.is_file()


# ------------------------------------------------------------------- (8) install and kernel cache
def test_kernel_cache_is_outside_the_package():
    import nmsctl

    cache = Path(os.environ["NUMBA_CACHE_DIR"]).resolve()
    package = Path(nmsctl.__file__).resolve().parent
    assert package not in cache.parents and cache != package


def test_numba_cache_dir_is_honoured_and_nothing_lands_in_the_package(tmp_path, setup):
    import nmsctl

    cache = tmp_path / "kernels"
    package = Path(nmsctl.__file__).resolve().parent
    before = {p for p in package.rglob("*.nb[ic]")}
    r = subprocess.run(nmsctl_cmd("-q", "run", setup), env=subprocess_env(NUMBA_CACHE_DIR=str(cache)),
                       capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    assert list(cache.rglob("*.nbi")), "compiled kernels were not cached where NUMBA_CACHE_DIR says"
    assert {p for p in package.rglob("*.nb[ic]")} == before


def test_kernel_cache_is_nmsctls_even_when_numba_was_imported_first(tmp_path):
    """A script that imports numba before nmsctl (as the benchmarks do) must not get numba's
    in-tree cache: there a kernel is re-validated only against its own file, so after an edit of
    a helper it inlines (curves.py) the stale kernel would be loaded."""
    import nmsctl

    package = Path(nmsctl.__file__).resolve().parent
    before = {p for p in package.rglob("*.nb[ic]")}
    code = ("import numba, numpy as np\n"
            "import nmsctl\n"
            "from numba.core import config\n"
            "from nmsctl.mtu.kernels import _stiff_x_kernel\n"
            "out = np.empty((1, 3))\n"
            "_stiff_x_kernel(np.ones((3, 1)), np.zeros(1), np.full(1, 0.5), np.ones(1), out)\n"
            "print(config.CACHE_DIR)\n")
    env = subprocess_env(XDG_CACHE_HOME=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    used = Path(r.stdout.strip())
    assert tmp_path / "nmsctl" / "numba" in used.parents
    assert list(used.rglob("*.nbi")), "the kernel was not cached in nmsctl's per-sources folder"
    assert {p for p in package.rglob("*.nb[ic]")} == before


def test_first_run_compilation_is_announced(tmp_path, monkeypatch):
    from nmsctl.cli import common

    import nmsctl.mtu

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert not common.kernels_cached()
    src = os.path.abspath(os.path.dirname(nmsctl.mtu.__file__))
    sub = tmp_path / f"mtu_{hashlib.sha1(src.encode()).hexdigest()}"
    sub.mkdir()
    (sub / "kernels._equilibrium_kernel-419.py311.nbi").write_bytes(b"")
    assert common.kernels_cached()


def test_ci_runs_the_readme_setup_commands_in_order():
    r = subprocess.run([sys.executable, str(REPO / ".ci" / "readme_commands.py"), str(REPO / "README.md")],
                       capture_output=True, text=True, check=True)
    commands = r.stdout.strip().splitlines()
    assert len(commands) == 2
    assert "nmsctl " in commands[0] and ("pip install . " in commands[0] or 'pip install ".[' in commands[0])
    assert "pytest" in commands[1] and 'pip install -e ".[test]"' in commands[1]
    ci = (REPO / ".ci" / "run").read_text()
    assert "readme_commands.py" in ci
    assert f"TEST_COMMAND='{commands[1]}'" in ci and "\npython -m pytest\n" in ci


def test_package_list_names_every_subpackage():
    """pyproject.toml lists the packages (two are mapped example folders): none may be forgotten."""
    tomllib = pytest.importorskip("tomllib")
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "nmsctl").rglob("__init__.py")}
    assert found <= set(config["packages"])
    for package, folder in config["package-dir"].items():
        assert package in config["packages"] and (REPO / folder).is_dir()


@pytest.mark.slow
def test_printed_run_template_finds_the_example_after_a_plain_install(tmp_path):
    """``pip install .`` (not editable), then the printed template names installed files that exist."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    for name in ("nmsctl", "example_data", "models"):
        shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.nb[ic]"))
    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-compile", "--target", str(site),
                        str(src)], capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr[-3000:]
    shutil.rmtree(src)  # nothing may point back at the source tree
    env = dict(os.environ, PYTHONPATH=str(site), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    home = tmp_path / "home"
    home.mkdir()

    def installed(*cmd):
        return subprocess.run(cmd, env=env, cwd=home, capture_output=True, text=True, timeout=DEADLINE_S)

    where = installed(sys.executable, "-c", "import nmsctl; print(nmsctl.__file__)").stdout.strip()
    assert Path(where).is_relative_to(site), where
    tpl = installed(*nmsctl_cmd("run", "--print-template"))
    assert tpl.returncode == 0, tpl.stderr
    assert f"<model>{site / 'nmsctl' / 'example_models' / 'gait2392_knee_ankle_r.xml'}</model>" in tpl.stdout
    assert f'file="{site / "nmsctl" / "example_data" / "walk36" / "emg.sto"}"' in tpl.stdout
    body = re.sub(r"<!--.*?-->", "", tpl.stdout, flags=re.S)
    assert "../" not in body.replace("<resultsDirectory>results/", "") and str(REPO) not in tpl.stdout
    (home / "my_run.xml").write_text(tpl.stdout)
    r = installed(*nmsctl_cmd("run", "my_run.xml", "--check"))
    assert r.returncode == 0, r.stderr
    assert "my_run.xml: OK (1 trials, 11 MTUs, DOFs knee_angle_r, ankle_angle_r)" in r.stderr


# ------------------------------------------------- found by an adversarial review (kinds 1-4)
def test_symlinked_results_path_cannot_hide_an_input(runner, setup, tmp_path):
    """-o through a symlinked folder is the same place as the real one: an input inside it is refused."""
    real = tmp_path / "preal"
    real.mkdir()
    (tmp_path / "plink").symlink_to(real)
    assert runner.invoke(cli, ["run", str(setup), "-o", str(real / "r")]).exit_code == 0
    model = real / "r" / "model_copy.xml"
    model.write_bytes((setup.parent / "model.xml").read_bytes())
    before = snapshot(real)
    r = runner.invoke(cli, ["run", str(setup), "--model", str(model), "-o", str(tmp_path / "plink" / "r")])
    error_line(r, 2, "inside the results directory")
    assert snapshot(real) == before


def test_results_directory_that_is_a_symlink(runner, setup, tmp_path):
    """-o naming a symlink to a results directory replaces the real directory and leaves nothing behind."""
    assert runner.invoke(cli, ["run", str(setup), "-o", str(tmp_path / "real")]).exit_code == 0
    (tmp_path / "link").symlink_to(tmp_path / "real")
    set_trial_name(setup, "renamed")
    for _ in range(2):
        assert runner.invoke(cli, ["run", str(setup), "-o", str(tmp_path / "link")]).exit_code == 0
    assert (tmp_path / "link").is_symlink()
    assert sorted(p.name for p in (tmp_path / "real").iterdir() if p.is_dir()) == ["renamed"]
    assert no_leftovers(tmp_path)


@pytest.mark.parametrize("target", ["emg.sto", "run.xml", "out/metrics.json", "notes.json"])
def test_batch_summary_never_replaces_another_file(runner, setup, target):
    folder = setup.parent
    (folder / "notes.json").write_text('{"mine": 1}')
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    before = snapshot(folder)
    r = runner.invoke(cli, ["batch", str(setup), "--summary", str(folder / target)])
    assert r.exit_code == 2, r.output
    assert "--summary" in r.output and "Traceback" not in r.output
    assert snapshot(folder) == before


def test_batch_without_output_writes_nothing_outside_the_results_directories(setup, tmp_path):
    """No -o, no --summary: the summary JSON is standard output (alone there); the working folder stays empty."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    before = snapshot(setup.parent)
    r = subprocess.run(nmsctl_cmd("batch", setup), env=subprocess_env(), capture_output=True, text=True, cwd=cwd,
                       timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert (summary["n_setups"], summary["ok"]) == (1, 1) and "summary on standard output" in r.stderr
    assert list(cwd.iterdir()) == []
    out = setup.parent / "out"  # the setup's own <resultsDirectory>: the only thing added
    assert sorted(set(snapshot(setup.parent)) - set(before)) == sorted(
        str(p.relative_to(setup.parent)) for p in out.rglob("*") if p.is_file())
    assert summary["setups"][0]["results_dir"] == str(out)


def test_batch_summary_dash_is_standard_output(runner, tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<nmsctlRun version='1'>\n")
    r = runner.invoke(cli, ["batch", str(bad), "-o", str(tmp_path / "res"), "--summary", "-"])
    assert r.exit_code == 4
    assert json.loads(r.stdout)["failed"] == 1 and "not well-formed XML" in r.stderr
    assert not (tmp_path / "res" / "batch_summary.json").exists()


def test_simulate_ankle_output_is_a_results_directory(runner, tmp_path):
    mine = tmp_path / "foreign"
    mine.mkdir()
    (mine / "ta.h5").write_text("mine")
    r = runner.invoke(cli, ["simulate", "ankle", "-o", str(mine), "--duration", "6", "--units", "5"])
    error_line(r, 2, "not written by nmsctl")
    assert (mine / "ta.h5").read_text() == "mine" and len(list(mine.iterdir())) == 1


def test_simulate_hdemg_writes_its_pair_together(runner, tmp_path, monkeypatch):
    """An interrupt while writing the truth file leaves neither file of the pair (and the old pair intact)."""
    import nmsctl.simulate.hdemg as hd

    out = tmp_path / "s.h5"
    assert runner.invoke(cli, ["simulate", "hdemg", "-o", str(out), "--duration", "6", "--units", "5"]).exit_code == 0
    before = snapshot(tmp_path)
    real = hd.write_simulation

    def interrupted(sim, path, **kw):
        real(sim, path, **kw)
        raise KeyboardInterrupt

    monkeypatch.setattr(hd, "write_simulation", interrupted)
    r = runner.invoke(cli, ["simulate", "hdemg", "-o", str(out), "--duration", "6", "--units", "5", "--seed", "3"])
    assert r.exit_code == 130
    assert snapshot(tmp_path) == before
    assert no_leftovers(tmp_path)


@pytest.mark.parametrize("partition", ["x\n#SBATCH --wrap=evil", "a b", "p;rm"])
def test_slurm_options_cannot_inject_directives(runner, setup, tmp_path, partition):
    r = runner.invoke(cli, ["slurm", str(setup), "-o", str(tmp_path / "jobs"), "--partition", partition])
    error_line(r, 2, "--partition")
    assert not (tmp_path / "jobs").exists()


@pytest.mark.parametrize("bad, needle", [("999", "channel 999 does not exist"),
                                         ("1-64", "only 0 usable channel(s) of 64")])
def test_decompose_check_validates_bad_channels_like_the_run(runner, tmp_path, emg_example, bad, needle):
    args = ["-q", "decompose", "--emg", str(emg_example), "--bad-channels", bad, "-o", str(tmp_path / "o")]
    checked = runner.invoke(cli, args + ["--check"])
    error_line(checked, 2, needle)
    assert runner.invoke(cli, args).output == checked.output  # the run's own line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args", [
    ["simulate", "hdemg", "-o", "{t}/s.h5", "--duration", "nan"],
    ["simulate", "hdemg", "-o", "{t}/s.h5", "--duration", "6", "--snr", "nan"],
    ["simulate", "hdemg", "-o", "{t}/s.h5", "--duration", "6", "--snr", "inf"],
    ["simulate", "ankle", "-o", "{t}/an", "--duration", "nan"],
    ["simulate", "ankle", "-o", "{t}/an", "--snr", "inf"],
    ["decompose", "--emg", "{emg}", "--fs", "nan", "-o", "{t}/d"],
    ["report", "{t}", "--window", "nan", "-o", "{t}/r"],
])
def test_non_finite_option_values_are_usage_errors(runner, tmp_path, emg_example, args):
    """NaN and inf pass click's ranges; every float option refuses them (exit 2, nothing written)."""
    r = runner.invoke(cli, [a.format(t=tmp_path / "w", emg=emg_example) for a in args])
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output and ("finite" in r.output or "nan" in r.output or "inf" in r.output)
    assert not (tmp_path / "w").exists()


def _calibrated_pair(runner, setup):
    """A calibration of ``setup``'s model, calibrated, and a run setup of its calibrated model."""
    folder = setup.parent
    cal = write_calibration(setup)
    run_cal = folder / "run_cal.xml"
    run_cal.write_text(setup.read_text().replace("<model>model.xml</model>", "<model>cal/calibrated_model.xml</model>")
                       .replace("<resultsDirectory>out", "<resultsDirectory>out_cal"))
    assert runner.invoke(cli, ["calibrate", str(cal)]).exit_code == 0
    return folder, cal, run_cal


def test_batch_runs_a_setup_after_the_calibration_it_reads(runner, setup):
    """A run of the calibrated model and its calibration in one batch: the run used to be judged
    up to date against the old calibrated model (skipped, stale) or to run beside the calibration."""
    folder, cal, run_cal = _calibrated_pair(runner, setup)
    assert runner.invoke(cli, ["run", str(run_cal)]).exit_code == 0
    edit(cal, 'hi="2"', 'hi="1.5"')  # the calibration changes: its model will, so must the run's results
    r = subprocess.run(nmsctl_cmd("batch", run_cal, cal, "-j", "2", "--summary", str(folder / "s.json")),
                       env=subprocess_env(), capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    summary = json.loads((folder / "s.json").read_text())
    assert [(Path(e["setup"]).name, e["status"]) for e in summary["setups"]] == [("run_cal.xml", "ok"),
                                                                                 ("calibrate.xml", "ok")]
    prov = json.loads((folder / "out_cal" / "metrics.json").read_text())["provenance"]
    model = folder / "cal" / "calibrated_model.xml"
    assert prov[f"input:{model.resolve()}"] == hashlib.sha256(model.read_bytes()).hexdigest()
    assert r.stderr.index("calibrate.xml ->") < r.stderr.index("run_cal.xml ->")


def test_slurm_refuses_a_setup_that_reads_another_tasks_results(runner, setup, tmp_path):
    """Array tasks run at once: the run of a calibrated model would read the old calibration."""
    folder, cal, run_cal = _calibrated_pair(runner, setup)
    before = snapshot(folder)
    r = runner.invoke(cli, ["slurm", str(cal), str(run_cal), "-o", str(tmp_path / "jobs"), "--force"])
    error_line(r, 2, f"{run_cal}: reads {folder / 'cal'} (the results of {cal})", "make two arrays")
    assert not (tmp_path / "jobs").exists() and snapshot(folder) == before
    r = runner.invoke(cli, ["slurm", str(run_cal), "-o", str(tmp_path / "jobs")])  # the calibration alone is done
    assert r.exit_code == 0, r.output


def _calibrated_with_bootstrap(runner, setup):
    """The setup's folder calibrated with two bootstrap replicates: (folder, model, sidecar)."""
    folder = setup.parent
    cal = write_calibration(setup)
    edit(cal, "<trial name=", '<uncertainty bootstrap="2"/><trial name=')
    assert runner.invoke(cli, ["calibrate", str(cal)]).exit_code == 0
    model = folder / "cal" / "calibrated_model.xml"
    sidecar = folder / "cal" / "calibrated_model.xml.bootstrap.json"
    assert sidecar.is_file()
    return folder, model, sidecar


def test_bootstrap_file_of_the_model_is_an_input_checked_before_the_run(runner, setup):
    """The replicates beside a calibrated model give the run's bands: a stale file used to pass
    --check and stop the run only after all the work; it is now an input (hashed, checked first)."""
    folder, model, sidecar = _calibrated_with_bootstrap(runner, setup)
    r = runner.invoke(cli, ["run", str(setup), "--model", str(model), "-o", str(folder / "o1")])
    assert r.exit_code == 0, r.output
    prov = json.loads((folder / "o1" / "metrics.json").read_text())["provenance"]
    assert prov[f"input:{sidecar.resolve()}"] == hashlib.sha256(sidecar.read_bytes()).hexdigest()
    model.write_text(model.read_text().replace("</nmsctlModel>", "<!-- edited -->\n</nmsctlModel>"))
    for args in (["--check"], []):
        r = runner.invoke(cli, ["run", str(setup), "--model", str(model), "-o", str(folder / "o2"), *args])
        error_line(r, 2, f"{sidecar}: <model_sha256>: was written for another version of calibrated_model.xml")
    assert not (folder / "o2").exists()


def test_bootstrap_prediction_residuals_are_checked(runner, setup):
    """One calibration trial, multi-start: the prediction band's residuals are in-sample (said);
    a hand-edited residual list (unsorted, or not numbers) is exit 2 naming the file."""
    folder, model, sidecar = _calibrated_with_bootstrap(runner, setup)
    side = json.loads(sidecar.read_text())
    assert side["prediction"]["source"].startswith("in-sample residuals of the replicates (one calibration trial")
    r = runner.invoke(cli, ["run", str(setup), "--model", str(model), "-o", str(folder / "o1")])
    assert r.exit_code == 0 and "prediction band of the joint moments" in r.output, r.output
    for bad in (lambda q: q[::-1], lambda q: ["x"] + q[1:], lambda q: [float("nan")] + q[1:]):
        edited = json.loads(sidecar.read_text())
        dof = next(iter(edited["prediction"]["dofs"]))
        edited["prediction"]["dofs"][dof]["quantiles"] = bad(side["prediction"]["dofs"][dof]["quantiles"])
        sidecar.write_text(json.dumps(edited))
        r = runner.invoke(cli, ["run", str(setup), "--model", str(model), "-o", str(folder / "o2")])
        error_line(r, 2, f"{sidecar}: <bootstrap>: not a readable bootstrap file (prediction residuals of {dof}")
        assert not (folder / "o2").exists()


def _run_with_hand_written_sidecar(runner, setup, parameters="{}", extra="", out="o2",
                                   head='"level": 0.9, "method": "hand-written"'):
    """``nmsctl run --model model.xml -o <out>`` beside a hand-written bootstrap file (``head``
    members, two replicates, the second with ``parameters``, then ``extra`` members):
    (result, sidecar path)."""
    folder = setup.parent
    model = folder / "model.xml"
    sidecar = folder / "model.xml.bootstrap.json"
    sha = hashlib.sha256(model.read_bytes()).hexdigest()
    # every replicate names every MTU of the model (as nmsctl writes them); kept as text so that
    # the cases' non-JSON values reach the file as written
    names = [m.name for m in read_model(model).mtus]
    given = json.loads(parameters) if parameters.strip().startswith("{") else {}
    rest = ", ".join(f'"{n}": {{}}' for n in names if n not in given)
    if rest:
        parameters = "{" + rest + ("" if parameters.strip() == "{}" else ", " + parameters.strip()[1:-1]) + "}"
    first = "{" + ", ".join(f'"{n}": {{}}' for n in names) + "}"
    sidecar.write_text(f'{{{head}, "replicates": [{{"parameters": {first}}}, '
                       f'{{"parameters": {parameters}}}], "model_sha256": "{sha}"{extra}}}')
    return runner.invoke(cli, ["run", str(setup), "--model", str(model), "-o", str(folder / out)]), sidecar


@pytest.mark.parametrize("parameters, needle", [
    ('{"extensor": {"bogus": 1}}', "'bogus' of extensor is not a calibratable MTU parameter"),
    ('{"extensor": {"c1": 5}}', "c1 of extensor = 5 is outside its admissible range"),
    ('{"extensor": {"c1": "x"}}', "c1 of extensor = 'x' is outside its admissible range"),
    ('{"extensor": 3}', "parameters of extensor are not an object"),
])
def test_replicate_parameters_the_model_cannot_take_are_exit_2(runner, setup, parameters, needle):
    """A hand-edited replicate with an unknown or inadmissible parameter was an internal error when
    the run applied it; now exit 2 naming the file before any work."""
    r, sidecar = _run_with_hand_written_sidecar(runner, setup, parameters=parameters)
    error_line(r, 2, f"{sidecar}: <bootstrap>: not a readable bootstrap file (replicate 2: {needle}")
    assert not (setup.parent / "o2").exists()


def test_replicate_mtus_must_be_the_models(runner, setup):
    """A replicate naming an MTU the model does not have was ignored, and one without values for
    an MTU of the model silently kept the model's value there (a narrower band); both are exit 2
    naming the file and the MTU, before any work."""
    folder = setup.parent
    model, sidecar = folder / "model.xml", folder / "model.xml.bootstrap.json"
    sha = hashlib.sha256(model.read_bytes()).hexdigest()
    for parameters, needle in [('{"flexor": {}, "extensor": {}, "soleus": {"c1": -0.5}}', "MTU 'soleus' not in the model"),
                               ('{"flexor": {"c1": -0.5}}', "no values for MTU 'extensor' of the model")]:
        sidecar.write_text('{"level": 0.9, "method": "hand-written", "replicates": [{"parameters": {"flexor": {}, '
                           f'"extensor": {{}}}}}}, {{"parameters": {parameters}}}], "model_sha256": "{sha}"}}')
        r = runner.invoke(cli, ["run", str(setup), "--model", str(model), "-o", str(folder / "o2")])
        error_line(r, 2, f"{sidecar}: <bootstrap>: not a readable bootstrap file (replicate 2: {needle}")
        assert not (folder / "o2").exists()


@pytest.mark.parametrize("content", [b"[" * 100000 + b"]" * 100000, b'{"replicates": ' + b"[" * 5000 + b"]" * 5000 + b"}",
                                     b'{"level": 0.9, "method": "\xff\xfe"}'])
def test_deeply_nested_or_non_utf8_bootstrap_file_is_exit_2(runner, setup, content):
    """A bootstrap file nested deeper than the JSON reader recurses (RecursionError) was an internal
    error; it is exit 2 naming the file, as a non-UTF-8 one is."""
    folder = setup.parent
    model, sidecar = folder / "model.xml", folder / "model.xml.bootstrap.json"
    sidecar.write_bytes(content)
    r = runner.invoke(cli, ["run", str(setup), "--model", str(model), "-o", str(folder / "o2")])
    error_line(r, 2, f"{sidecar}: <bootstrap>: not a readable bootstrap file")
    assert not (folder / "o2").exists()


def test_replicate_shape_factor_outside_the_runs_activation_range_is_exit_2(runner, setup):
    """A shape factor admissible for some activation model (0.1: piecewise) but not for the run's
    (exponential, -3 < A <= 0) passed the bootstrap file's check and was an internal error when
    the run applied it; now exit 2 naming the file before any work."""
    r, sidecar = _run_with_hand_written_sidecar(runner, setup, parameters='{"extensor": {"shape_factor": 0.1}}')
    error_line(r, 2, f"{sidecar}: <bootstrap>: not a readable bootstrap file (replicate 2: shape_factor of extensor "
               "= 0.1 is outside its admissible range (-3, 0] for exponential activation")
    assert not (setup.parent / "o2").exists()
    # the same value with the piecewise activation is applied
    setup.write_text(setup.read_text().replace("<activation>exponential</activation>",
                                               "<activation>piecewise</activation>"))
    model = setup.parent / "model.xml"
    model.write_text(model.read_text().replace("<shapeFactor>-1.0</shapeFactor>", "<shapeFactor>0.05</shapeFactor>")
                     .replace("<shapeFactor>-0.5</shapeFactor>", "<shapeFactor>0.08</shapeFactor>"))
    r, _ = _run_with_hand_written_sidecar(runner, setup, parameters='{"extensor": {"shape_factor": 0.1}}', out="o3")
    assert r.exit_code == 0, r.output
    # an MTU the run does not apply the replicates to is held to the union of the ranges only
    from nmsctl.errors import DataFileError
    from nmsctl.io.bootstrap import read_sidecar

    assert read_sidecar(model, "exponential", mtus=["flexor"])["replicates"][1]["parameters"]["extensor"]
    with pytest.raises(DataFileError, match="for exponential activation"):
        read_sidecar(model, "exponential", mtus=["flexor", "extensor"])


@pytest.mark.parametrize("prediction", ['"x"', '[1]', '{"source": "s", "dofs": null}', '{"source": "s", "dofs": [1, 2]}',
                                        '{"source": "s", "dofs": {"knee": {"quantiles": [false, true]}}}',
                                        '{"source": "s", "dofs": {"knee": {"quantiles": 0.5}}}',
                                        '{"dofs": {"knee": {"quantiles": [0.1, 0.2]}}}',
                                        '{"source": 3, "dofs": {}}',
                                        '{"source": "s", "dofs": {"knee": {"quantiles": [0.1, 0.2]}}}',
                                        '{"source": "s", "dofs": {"knee": {"quantiles": [0.1], "scale_floor": 0}}}',
                                        '{"source": "s", "dofs": {"knee": {"quantiles": [0.1], "scale_floor": "1"}}}',
                                        '{"source": "s", "dofs": {"knee": {"quantiles": [0.1], "scale_floor": NaN}}}',
                                        '{"source": "s", "dofs": {"knee": {"quantiles": [0.1], "scale_floor": 1e400}}}',
                                        '{"source": "s", "dofs": {"knee": {"quantiles": [0.1, Infinity], '
                                        '"scale_floor": 1}}}'])
def test_malformed_prediction_residuals_are_exit_2_naming_the_file(runner, setup, prediction):
    """A hand-written or truncated sidecar with a malformed "prediction" (not an object, "dofs"
    not an object, booleans for residuals, no "source" text): exit 2 naming the file, never a
    traceback."""
    r, sidecar = _run_with_hand_written_sidecar(runner, setup, extra=f', "prediction": {prediction}')
    error_line(r, 2, f"{sidecar}: <bootstrap>: not a readable bootstrap file")
    assert not (setup.parent / "o2").exists()


def test_sidecar_of_the_previous_format_says_so(runner, setup):
    """A bootstrap file written before the residuals' scale was |predicted| + floor (quantiles,
    no scale_floor) cannot give a prediction band on the new scale: exit 2 saying the file is of
    the earlier format and how to get a new one (it said only "no scale_floor > 0 (got None)")."""
    r, sidecar = _run_with_hand_written_sidecar(
        runner, setup, extra=', "prediction": {"source": "s", "dofs": {"knee": {"quantiles": [-0.1, 0.2]}}}')
    error_line(r, 2, f"{sidecar}: <bootstrap>:", "written by an earlier nmsctl",
               "residuals of knee are stored relative to the predicted moment's range over the trial, no scale_floor",
               "re-run nmsctl calibrate")
    assert not (setup.parent / "o2").exists()


@pytest.mark.parametrize("head", ['"level": "x", "method": "m"', '"level": 1.5, "method": "m"', '"level": 0, "method": "m"',
                                  '"level": null, "method": "m"', '"method": "m"', '"level": 0.9',
                                  '"level": 0.9, "method": 7'])
def test_malformed_band_level_is_exit_2_naming_the_file(runner, setup, head):
    """The sidecar's level must be a number strictly between 0 and 1 (it gives the quantiles of
    both bands) and its method a text (the run prints both): anything else is exit 2 naming the
    file, not an internal error after the run's work."""
    folder = setup.parent
    r, sidecar = _run_with_hand_written_sidecar(runner, setup, head=head)
    error_line(r, 2, f"{sidecar}: <bootstrap>: not a readable bootstrap file")
    assert not (folder / "o2").exists()


def test_hand_written_sidecar_without_prediction_still_gives_the_parameter_band(runner, setup):
    """Backward compatible: a sidecar written before the prediction band (no "prediction") gives
    the parameter band and no prediction arrays."""
    folder = setup.parent
    r, _ = _run_with_hand_written_sidecar(runner, setup, out="o1")
    assert r.exit_code == 0, r.output
    assert "prediction band" not in r.output
    assert not list((folder / "o1").rglob("joint_moments_prediction_*"))
    assert list((folder / "o1").rglob("joint_moments_lower.sto"))


def test_report_warns_when_the_run_did_not_use_the_calibrated_model(runner, setup, tmp_path):
    """README's flow with --model forgotten: the page showed the calibration beside results of the
    uncalibrated model without a word."""
    from nmsctl.report.data import RunData, calibration_mismatch, read_calibration

    folder = setup.parent
    cal = write_calibration(setup)
    assert runner.invoke(cli, ["calibrate", str(cal)]).exit_code == 0
    model = folder / "cal" / "calibrated_model.xml"
    calib = read_calibration(folder / "cal")
    sha = hashlib.sha256(model.read_bytes()).hexdigest()
    used = RunData("r", folder / "o", {}, {}, {f"input:{model}": sha, "input:/x/emg.sto": "00"})
    other = RunData("r", folder / "o", {}, {}, {"input:/x/model.xml": "11", "input:/x/emg.sto": "00"})
    assert calibration_mismatch(used, calib) is None
    assert "were not computed with the calibrated model" in calibration_mismatch(other, calib)
    assert calibration_mismatch(RunData("r", folder / "o", {}, {}, {}), calib) is None  # nothing to compare
    assert runner.invoke(cli, ["run", str(setup), "-o", str(folder / "plain")]).exit_code == 0
    r = runner.invoke(cli, ["report", str(setup), "--results", str(folder / "plain"), "--calibration",
                            str(folder / "cal"), "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    assert f"warning: the results in {folder / 'plain'} were not computed with the calibrated model" in r.output
    assert f"--model {model}" in r.output
    assert 'class="warn">the results in' in (tmp_path / "rep" / "plain.html").read_text()


def test_report_inside_a_run_holds_the_runs_lock(runner, setup):
    """The default report folder is inside the run's results: a run replacing them meanwhile used
    to make the report fail with an internal error (its staging folder was gone) or vanish."""
    from nmsctl.io import commit

    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    out = setup.parent / "out"
    seen = {}
    real_lock = commit._lock

    def spy(lock_path):
        fh = real_lock(lock_path)
        if lock_path.name == ".report.nmsctl-lock":  # the report's own lock: the run's is held now
            r = subprocess.run(nmsctl_cmd("run", setup), env=subprocess_env(), capture_output=True, text=True,
                               timeout=DEADLINE_S)
            seen["run"] = (r.returncode, r.stderr)
        return fh

    commit._lock = spy
    try:
        r = runner.invoke(cli, ["report", str(setup)])
    finally:
        commit._lock = real_lock
    assert r.exit_code == 0, r.output
    code, err = seen["run"]
    assert code == 2 and f"results directory {out.resolve()} is being written by nmsctl pid" in err, err
    assert (out / "report" / "out.html").is_file()
    assert not list(setup.parent.glob(".out.nmsctl-*"))  # the run's lock is released again


def test_results_directories_do_not_nest(runner, setup, tmp_path):
    """A calibration written inside a run's results was deleted, without a word, when the run was
    made again (a results directory is replaced as a whole); the report of a run may go inside it."""
    folder = setup.parent
    cal = write_calibration(setup)
    res = tmp_path / "res"
    assert runner.invoke(cli, ["run", str(setup), "-o", str(res)]).exit_code == 0
    before = snapshot(tmp_path)
    error_line(runner.invoke(cli, ["calibrate", str(cal), "-o", str(res / "calib")]), 2,
               f"{res / 'calib'} lies inside {res}, the results of an earlier `nmsctl run`")
    error_line(runner.invoke(cli, ["run", str(setup), "--check", "-o", str(res / "t1" / "again")]), 2, "lies inside")
    assert snapshot(tmp_path) == before
    assert runner.invoke(cli, ["report", str(setup), "--results", str(res)]).exit_code == 0  # res/report
    assert runner.invoke(cli, ["run", str(setup), "-o", str(res)]).exit_code == 0  # the report goes with it
    assert runner.invoke(cli, ["calibrate", str(cal), "-o", str(tmp_path / "calib")]).exit_code == 0
    shutil.copytree(tmp_path / "calib", res / "calib")  # nested by hand (or by an older nmsctl)
    before = snapshot(tmp_path)
    error_line(runner.invoke(cli, ["run", str(setup), "-o", str(res)]), 2,
               f"holds {res / 'calib'}, the results of an `nmsctl calibrate`")
    assert snapshot(tmp_path) == before and (folder / "cal").exists() is False


def test_slurm_results_inside_the_job_folder_are_refused(runner, setup, tmp_path):
    """Every task would have refused its results directory on the cluster, after queueing."""
    jobs = tmp_path / "jobs"
    r = runner.invoke(cli, ["slurm", str(setup), "-o", str(jobs), "--results-root", str(jobs / "res")])
    error_line(r, 2, f"results directory {jobs / 'res' / 'run'} lies inside the job folder {jobs}")
    assert not jobs.exists()


@pytest.mark.parametrize("dofs", ['{}', '{"knee": {"quantiles": []}}'])
def test_run_dof_without_pooled_residuals_has_no_prediction_band_and_the_run_completes(runner, setup, dofs):
    """A run DOF the calibration did not calibrate (or without pooled residuals) has a NaN
    prediction band; the .sto writer refuses NaN, so the run stopped with an internal error
    after all its work. With no DOF banded there is now no prediction band at all."""
    import h5py

    folder = setup.parent
    r, _ = _run_with_hand_written_sidecar(runner, setup, out="o1",
                                          extra=f', "prediction": {{"source": "s", "dofs": {dofs}}}')
    assert r.exit_code == 0, r.output
    assert list((folder / "o1").rglob("joint_moments_lower.sto"))
    assert not list((folder / "o1").rglob("joint_moments_prediction_*.sto"))
    with h5py.File(folder / "o1" / "results.h5") as h5:
        for g in h5.values():
            assert "joint_moments_prediction_lower" not in g
    metrics = json.loads((folder / "o1" / "metrics.json").read_text())
    assert all("prediction_band_coverage" not in m for t in metrics["trials"].values() for m in t["dofs"].values())


def test_prediction_band_sto_keeps_nan_columns_of_dofs_without_a_band(setup, tmp_path):
    """Several DOFs, some without pooled residuals (not calibrated): their prediction band
    columns are NaN, written as ``nan`` (what OpenSim reads), as the tendon stiffness's inf."""
    import h5py

    from nmsctl.io.results import write_run_results
    from nmsctl.pipeline import run_setup
    from nmsctl.setup.run_xml import read_run_setup

    results = run_setup(read_run_setup(setup))
    for res in results:
        jm = res.arrays["joint_moments"]
        res.arrays["joint_moments_prediction_lower"] = np.full_like(jm, np.nan)
        res.arrays["joint_moments_prediction_upper"] = np.full_like(jm, np.nan)
    out = tmp_path / "stage"
    out.mkdir()
    write_run_results(results, out, {}, tendon="stiff", activation="exponential")
    name = results[0].name
    lines = (out / name / "joint_moments_prediction_upper.sto").read_text().splitlines()
    assert lines[-1].split("\t")[1:] == ["nan"] * len(results[0].dof_names)
    with h5py.File(out / "results.h5") as h5:
        assert np.all(np.isnan(h5[name]["joint_moments_prediction_lower"][()]))


def test_prediction_band_of_a_window_run_is_the_whole_trials_on_those_frames(runner, setup):
    """End to end through ``nmsctl run``: the prediction band at a frame does not depend on which
    other frames are run (the residual scale is |predicted| + floor, frame by frame). The model's
    own state starts afresh at the window's first frame, so the first frames differ by that
    transient only (well below 1e-6 N·m after 10 frames)."""
    import h5py

    folder = setup.parent
    pred = ', "prediction": {"source": "s", "dofs": {"knee": {"quantiles": [-0.2, 0.0, 0.3], "scale_floor": 5.0}}}'
    params = '{"extensor": {"strength_coefficient": 1.3}}'
    r, _ = _run_with_hand_written_sidecar(runner, setup, parameters=params, extra=pred, out="whole")
    assert r.exit_code == 0, r.output
    setup.write_text(setup.read_text().replace('<timeRange start="0.1"', '<timeRange start="0.5"'))
    r, _ = _run_with_hand_written_sidecar(runner, setup, parameters=params, extra=pred, out="window")
    assert r.exit_code == 0, r.output

    def arrays(out):
        with h5py.File(next((folder / out).rglob("results.h5"))) as h:
            return {k: h["t1"][k][()] for k in ("time", "joint_moments", "joint_moments_prediction_lower",
                                                  "joint_moments_prediction_upper")}

    whole, win = arrays("whole"), arrays("window")
    idx = np.searchsorted(whole["time"], win["time"] - 1e-9)
    np.testing.assert_allclose(whole["time"][idx], win["time"])
    assert win["time"].size > 20
    for k in ("joint_moments_prediction_lower", "joint_moments_prediction_upper"):
        assert np.all(np.isfinite(win[k]))
        np.testing.assert_allclose(win[k][10:], whole[k][idx][10:], rtol=0, atol=1e-6)


def test_unraisable_exceptions_are_quiet_only_after_a_signal(monkeypatch):
    """The hook behind the one-line signal exit: before any signal an unraisable exception is
    reported by the previous hook; once SIGTERM was received it is not printed."""
    import sys

    from nmsctl import interrupts

    seen = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: seen.append(u))
    interrupts.reset()
    interrupts.install()
    try:
        assert sys.unraisablehook is interrupts._quiet_after_signal
        sys.unraisablehook("first")
        assert seen == ["first"]
        with pytest.raises(interrupts.Terminated):
            interrupts.handle(signal.SIGTERM)
        sys.unraisablehook("after the signal")
        assert seen == ["first"]
    finally:
        interrupts.reset()
        for name in ("SIGTERM", "SIGHUP"):
            signal.signal(getattr(signal, name), signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _add_spare_mtu(setup, *, with_spline: bool, shape_factor: str = "-0.5"):
    """A copy of the extensor named 'spare' in the model, in no DOF (with or without its own
    B-spline), driven by the extensor's channel in the run setup."""
    model = setup.parent / "model.xml"
    text = model.read_text()
    parts = text.split('<mtu name="extensor">')
    extensor, spline = parts[1].split("</mtu>")[0], parts[2].split("</mtu>")[0]
    text = text.replace("</mtuSet>", '<mtu name="spare">' + extensor.replace(
        "<shapeFactor>-0.5<", f"<shapeFactor>{shape_factor}<") + "</mtu>\n  </mtuSet>")
    if with_spline:
        text = text.replace("</bsplines>", f'  <mtu name="spare">{spline}</mtu>\n    </bsplines>')
    model.write_text(text)
    edit(setup, '<mtu name="extensor"><channel weight="1">ext</channel></mtu>',
         '<mtu name="extensor"><channel weight="1">ext</channel></mtu><mtu name="spare"><channel>ext</channel></mtu>')
    return model


def test_an_mtu_in_no_dof_without_a_spline_is_exit_2_before_the_run(runner, setup):
    """A model MTU that spans no DOF and has no B-spline passed the model reader; a run without
    <dofs> simulates every MTU, took its length as 0 and was an internal error. Exit 2 naming the
    model and the MTU; with <dofs> (MTUs spanning none of them are left out) it runs."""
    model = _add_spare_mtu(setup, with_spline=False)
    r = runner.invoke(cli, ["run", str(setup), "-o", str(setup.parent / "o")])
    error_line(r, 2, f"{model}:", "<mtu 'spare'>: has no B-spline in <kinematics>")
    assert not (setup.parent / "o").exists()
    edit(setup, "<resultsDirectory>", "<dofs>knee</dofs><resultsDirectory>")
    r = runner.invoke(cli, ["run", str(setup), "-o", str(setup.parent / "o")])
    assert r.exit_code == 0, r.output


def test_an_mtu_in_no_dof_is_checked_like_the_others_when_the_run_simulates_it(runner, setup):
    """A run without <dofs> simulates every MTU, also one spanning no DOF, but the setup checks
    (shape factor vs the activation model) looked only at MTUs in a DOF: an internal ValueError
    after loading; now exit 2 naming the model line and the MTU."""
    model = _add_spare_mtu(setup, with_spline=True, shape_factor="0.05")
    r = runner.invoke(cli, ["run", str(setup), "-o", str(setup.parent / "o")])
    error_line(r, 2, f"{model}:", "<mtu 'spare'>: shapeFactor = 0.05 is outside the range for exponential activation")
    assert not (setup.parent / "o").exists()


def test_replicate_values_must_be_the_files_calibrated_attributes(runner, setup):
    """A replicate giving no value for one of the calibrated attributes (the file's "attributes")
    of an MTU silently kept the model's value there, as a missing MTU did: a narrower band. With
    "attributes" in the file, every MTU of every replicate must give exactly those."""
    folder = setup.parent
    model, sidecar = folder / "model.xml", folder / "model.xml.bootstrap.json"
    sha = hashlib.sha256(model.read_bytes()).hexdigest()
    full = '{"flexor": {"c1": -0.5}, "extensor": {"c1": -0.6}}'
    for second, needle in [('{"flexor": {"c1": -0.5}, "extensor": {}}', "no value of c1 for MTU 'extensor'"),
                           ('{"flexor": {"c1": -0.5, "c2": -0.3}, "extensor": {"c1": -0.6}}',
                            "c2 of MTU 'flexor' is not one of the file's calibrated attributes (c1)")]:
        sidecar.write_text(f'{{"level": 0.9, "method": "hand-written", "attributes": ["c1"], "replicates": '
                           f'[{{"parameters": {full}}}, {{"parameters": {second}}}], "model_sha256": "{sha}"}}')
        r = runner.invoke(cli, ["run", str(setup), "--model", str(model), "-o", str(folder / "o2")])
        error_line(r, 2, f"{sidecar}: <bootstrap>: not a readable bootstrap file (replicate 2: {needle}")
        assert not (folder / "o2").exists()
    sidecar.write_text(f'{{"level": 0.9, "method": "hand-written", "attributes": ["c1"], "replicates": '
                       f'[{{"parameters": {full}}}, {{"parameters": {full}}}], "model_sha256": "{sha}"}}')
    r = runner.invoke(cli, ["run", str(setup), "--model", str(model), "-o", str(folder / "o2")])
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "terminated (SIGTERM)"),
                                             (signal.SIGINT, 130, "interrupted (SIGINT)")])
def test_a_signal_turned_into_another_exception_is_still_the_signal(sig, code, word):
    """A signal landing while a pybind11 extension (scipy, matplotlib) initialises has its exception
    replaced by 'ImportError: initialization failed' (seen under load in the cold-cache SIGTERM
    test): that was reported as an internal error, exit 1. Once a signal was received, an
    exception is the signal's: its one line and exit code."""
    import click

    from nmsctl import interrupts
    from nmsctl.cli.common import error_boundary

    @click.command()
    @error_boundary
    def work():
        try:
            interrupts.handle(sig)
        except BaseException:
            raise ImportError("initialization failed") from None

    interrupts.reset()
    try:
        r = CliRunner().invoke(work, [])
    finally:
        interrupts.reset()
    assert r.exit_code == code, r.output
    assert r.output.strip().splitlines() == [f"nmsctl: {word}; no partial results were written"], r.output
