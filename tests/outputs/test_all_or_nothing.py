"""All-or-nothing results: stale files, failures while writing, locks, leftovers of killed runs, bit-identical reruns."""
from __future__ import annotations

import os

import pytest
from results_helpers import (
    _sto_data,
    error_line,
    no_leftovers,
    set_trial_name,
    snapshot,
)

from nmsctl.cli.main import cli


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


def test_reruns_are_bit_identical(runner, setup):
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    out = setup.parent / "out"
    first = {p.name: _sto_data(p) for p in (out / "t1").glob("*.sto")}
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    assert {p.name: _sto_data(p) for p in (out / "t1").glob("*.sto")} == first

