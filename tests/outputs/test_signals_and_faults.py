"""Signals and faults on real subprocesses: SIGINT/SIGTERM/SIGHUP mid-work, SIGKILL, concurrent runs, file-size limits, a full disk."""
from __future__ import annotations

import os
import signal
import subprocess

import pytest
from cases import write_calibration
from click.testing import CliRunner
from conftest import DEADLINE_S
from results_helpers import (
    REPO,
    _cold_cache_files,
    _limit_file_size,
    _previous_results,
    _signalled_mid_work,
    error_line,
    has_stage,
    minimal_case,
    nmsctl_cmd,
    no_leftovers,
    snapshot,
    start_and_freeze_mid_work,
    subprocess_env,
    wait_for,
)

from nmsctl.cli.main import cli


@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGINT, 130, "SIGINT"),
                                             (signal.SIGHUP, 129, "SIGHUP")])
@pytest.mark.slow
def test_signal_during_run_keeps_previous_results(slow_setup, sig, code, word):
    before = _previous_results(slow_setup)
    parent = slow_setup.parent
    err = _signalled_mid_work(nmsctl_cmd("run", slow_setup), parent, sig, code)
    last = err.strip().splitlines()[-1]
    assert last == f"nmsctl: {'interrupted' if word == 'SIGINT' else 'terminated'} ({word}); no partial results were written"
    assert "Traceback" not in err
    assert snapshot(parent / "out") == before
    assert no_leftovers(parent)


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
@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.parametrize("kib", [1, 300])
@pytest.mark.slow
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


@pytest.mark.slow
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

