"""Signals forwarded by ``nmsctl batch`` to its children: a child signalled at any moment, even
before its Python has installed nmsctl's handlers, stops cleanly with the exit code the README
promises (143 for SIGTERM, 130 for SIGINT) and its own one-line message; the batch summary says
so (tests/cohorts/test_batch_cohort.py, a real batch signalled as soon as its second child exists)."""
from __future__ import annotations

import signal

import pytest
from cases import walk36_run_setup as _run
from conftest import interactive_sigint

from nmsctl.batch import plan_jobs, run_job


@pytest.mark.parametrize("signum, code, word", [(signal.SIGTERM, 143, "terminated (SIGTERM)"),
                                                (signal.SIGINT, 130, "interrupted (SIGINT)")])
def test_child_signalled_before_its_handlers_are_installed_exits_cleanly(tmp_path, signum, code, word):
    """The batch forwards a SIGTERM while the child is still starting (its Python importing
    nmsctl): the child used to die of the signal's default action (exit -15, summary -15 where
    the README promises 143). Now it starts with the signals held and handles them once ready."""
    job = plan_jobs([_run(tmp_path / "S01.xml", tmp_path / "res" / "S01")])[0]

    def signal_at_once(proc, done=None):  # the moment the child exists, long before its handlers
        if proc is not None:
            proc.send_signal(signum)

    with interactive_sigint():
        run_job(job, register=signal_at_once)
    assert job.exit_code == code, (job.exit_code, job.log)
    assert job.log.strip().splitlines()[-1] == f"nmsctl: {word}; no partial results were written", job.log
    assert not (tmp_path / "res").exists()


def test_a_child_signalled_after_its_commit_is_ok(tmp_path):
    """A child that got the batch's SIGTERM during or just after its commit exits 143 but says its
    results are complete: the setup is ok (not 'stopped'), the reason says what happened."""
    from nmsctl.batch import Job, classify

    out = tmp_path / "out"
    err = f"nmsctl: SIGTERM received after the results were written; they are complete ({out})\n"
    job = classify(Job(setup=tmp_path / "S1.xml", results_dir=out), 143, err)
    assert (job.status, job.exit_code) == ("ok", 143)
    assert job.reason == f"SIGTERM received after the results were written; they are complete ({out})"
    job = classify(Job(setup=tmp_path / "S1.xml", results_dir=out), 143,
                   "nmsctl: terminated (SIGTERM); no partial results were written\n")
    assert job.status == "failed" and "no partial results" in job.reason
