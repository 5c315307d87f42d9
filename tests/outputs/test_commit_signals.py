"""A signal during or just after the two renames of a results commit (nmsctl.io.commit).

The renames are held by a test-only wrapper (tests/slow_commit.py) as on a slow file system,
and the signal is sent once the wrapper says the first (or the second) rename is done:
whichever thread takes it, the commit completes, the command says its results are complete,
and exits 128 + the signal. A process killed (SIGKILL) between the renames leaves the previous
results aside: `report` says where, and the next command writing them restores them."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import DEADLINE_S, REPO
from minimal import write_minimal

from nmsctl.provenance import file_sha256

WRAPPER = REPO / "tests" / "slow_commit.py"


def _env():
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(REPO / "tests")]))


def _nmsctl(*args, cwd):
    return subprocess.run([sys.executable, "-m", "nmsctl", *map(str, args)], env=_env(), cwd=cwd,
                          capture_output=True, text=True, timeout=DEADLINE_S)


def _held(when, args, cwd, sig):
    """Run nmsctl ARGS through the wrapper; send ``sig`` once rename ``when`` is done.

    Returns (exit code, standard error).
    """
    ready, go = cwd / "READY", cwd / "GO"
    p = subprocess.Popen([sys.executable, str(WRAPPER), when, str(ready), str(go), *map(str, args)], env=_env(),
                         cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err = ""
    try:
        t0 = time.monotonic()
        while not ready.exists():  # readiness: the wrapper holds the commit between its renames
            assert p.poll() is None, p.communicate()[1]
            assert time.monotonic() - t0 < DEADLINE_S
            time.sleep(0.005)
        os.kill(p.pid, sig)
        if sig != signal.SIGKILL:
            go.write_text("")
        err = p.communicate(timeout=DEADLINE_S)[1]
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    return p.returncode, err


def _leftovers(folder: Path) -> list[str]:
    return [q.name for q in folder.iterdir() if ".nmsctl-" in q.name]


@pytest.fixture
def earlier_run(tmp_path):
    """A setup with results of an earlier run in out/, then edited (so new results are told apart)."""
    setup = write_minimal(tmp_path)
    r = _nmsctl("-q", "run", setup, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    setup.write_text(setup.read_text().replace("<nmsctlRun version=\"1\">",
                                               "<nmsctlRun version=\"1\">\n  <description>again</description>"))
    return setup


@pytest.mark.parametrize("when", ["old", "new"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_or_just_after_the_swap_commits_and_says_so(earlier_run, when, sig):
    """Between the renames the SIGINT used to be raised (in the main thread, although only the
    main thread blocked it): 130, 'no partial results were written', out/ gone and the previous
    results in .out.nmsctl-old-*. Just after the swap it said the same of committed results."""
    folder = earlier_run.parent
    code, err = _held(when, ["run", earlier_run], folder, sig)
    name = signal.Signals(sig).name
    assert code == 128 + sig, err
    assert err.strip().splitlines()[-1] == (f"nmsctl: {name} received after the results were written; they are "
                                            f"complete ({folder / 'out'})"), err
    metrics = json.loads((folder / "out" / "metrics.json").read_text())
    assert metrics["provenance"]["setup_sha256"] == file_sha256(earlier_run)  # the new results
    assert (folder / "out" / "results.h5").is_file()
    assert _leftovers(folder) == []


@pytest.mark.slow
def test_calibrate_signal_during_the_swap_commits_and_says_so(tmp_path):
    from cases import write_calibration

    setup = write_minimal(tmp_path)
    cal = write_calibration(setup)
    r = _nmsctl("-q", "calibrate", cal, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    cal.write_text(cal.read_text().replace('maxEvaluations="40"', 'maxEvaluations="41"'))
    code, err = _held("old", ["calibrate", cal], tmp_path, signal.SIGTERM)
    assert code == 143, err
    assert err.strip().splitlines()[-1] == ("nmsctl: SIGTERM received after the results were written; they "
                                            f"are complete ({tmp_path / 'cal'})"), err
    prov = json.loads((tmp_path / "cal" / "calibration.json").read_text())["provenance"]
    assert prov["setup_sha256"] == file_sha256(cal)
    assert (tmp_path / "cal" / "calibrated_model.xml").is_file() and _leftovers(tmp_path) == []


@pytest.mark.slow
def test_killed_between_the_renames_report_says_where_and_next_run_restores(earlier_run):
    """SIGKILL between the renames (nothing can hold it): out/ is missing and the previous
    results sit in .out.nmsctl-old-*; `report` said only 'not found'."""
    folder = earlier_run.parent
    code, _ = _held("old", ["run", earlier_run], folder, signal.SIGKILL)
    assert code == -signal.SIGKILL
    assert not (folder / "out").exists()
    (old,) = [q for q in folder.iterdir() if ".out.nmsctl-old-" in q.name]
    r = _nmsctl("report", earlier_run, "-o", folder / "rep", cwd=folder)
    assert r.returncode == 2, r.stderr
    assert str(old) in r.stderr and "interrupted" in r.stderr and "restores" in r.stderr, r.stderr
    r = _nmsctl("-q", "run", earlier_run, cwd=folder)
    assert r.returncode == 0, r.stderr
    assert (folder / "out" / "metrics.json").is_file() and _leftovers(folder) == []
