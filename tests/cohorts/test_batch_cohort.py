"""nmsctl batch / slurm on a cohort, as a demanding user runs them: a calibration and the run of
its calibrated model in one fresh batch, nested results directories, an interrupted batch, a
dependency cycle. Small real setups (walk36, 2 s each; a 4-evaluation calibration, 3 s)."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cases import CAL_MODEL
from cases import quick_calibration_setup as _calibration
from cases import walk36_run_setup as _run
from click.testing import CliRunner
from conftest import DEADLINE_S, REPO, interactive_sigint

from nmsctl.cli.main import cli


def rewrite_result(path: Path, text: str) -> None:
    """Replace a result file and its entry in the commit's manifest, as if its run had written it
    (results of another nmsctl version or code): only the provenance check can tell then."""
    import hashlib

    path.write_text(text)
    marker = path.parent / ".nmsctl-results"
    m = json.loads(marker.read_text())
    m["files"][path.name] = {"size": path.stat().st_size, "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    marker.write_text(json.dumps(m))


@pytest.mark.slow
def test_batch_runs_the_calibrated_model_made_in_the_same_fresh_batch(tmp_path):
    """The README: a run of the calibrated model of a calibration in the same batch runs after
    it. On a fresh cohort the calibrated model does not exist yet when the batch starts: the run
    must wait for it, not fail with 'model file not found'."""
    cal = _calibration(tmp_path / "cal.xml", tmp_path / "res" / "cal")
    run = _run(tmp_path / "run.xml", tmp_path / "res" / "run", model=str(tmp_path / "res" / "cal" / CAL_MODEL))
    r = CliRunner().invoke(cli, ["batch", str(run), str(cal), "--summary", str(tmp_path / "s.json")])
    summary = json.loads((tmp_path / "s.json").read_text())
    by = {Path(e["setup"]).stem: e for e in summary["setups"]}
    assert r.exit_code == 0, (r.output, by)
    assert by["cal"]["status"] == by["run"]["status"] == "ok"
    prov = json.loads((tmp_path / "res" / "run" / "metrics.json").read_text())["provenance"]
    assert f"input:{tmp_path / 'res' / 'cal' / CAL_MODEL}" in prov
    # the same batch again: both up to date
    r = CliRunner().invoke(cli, ["batch", str(run), str(cal), "--summary", str(tmp_path / "s.json")])
    assert r.exit_code == 0 and json.loads((tmp_path / "s.json").read_text())["skipped"] == 2
    # the calibrated model deleted: calibration.json alone made the calibration look up to date,
    # and the run of its model failed with 'model file not found'
    (tmp_path / "res" / "cal" / CAL_MODEL).unlink()
    r = CliRunner().invoke(cli, ["batch", str(run), str(cal), "--summary", str(tmp_path / "s.json")])
    by = {Path(e["setup"]).stem: e for e in json.loads((tmp_path / "s.json").read_text())["setups"]}
    assert r.exit_code == 0 and by["cal"]["status"] == "ok", (r.output, by)
    assert (tmp_path / "res" / "cal" / CAL_MODEL).is_file()


def test_batch_run_of_a_missing_model_that_no_setup_makes_still_fails(tmp_path):
    run = _run(tmp_path / "run.xml", tmp_path / "res" / "run", model=str(tmp_path / "nowhere" / CAL_MODEL))
    r = CliRunner().invoke(cli, ["batch", str(run), "--summary", str(tmp_path / "s.json")])
    entry = json.loads((tmp_path / "s.json").read_text())["setups"][0]
    assert r.exit_code == 4 and entry["status"] == "failed" and "not found" in entry["reason"]


def test_slurm_names_the_calibration_a_fresh_run_waits_for(tmp_path):
    cal = _calibration(tmp_path / "cal.xml", tmp_path / "res" / "cal")
    run = _run(tmp_path / "run.xml", tmp_path / "res" / "run", model=str(tmp_path / "res" / "cal" / CAL_MODEL))
    r = CliRunner().invoke(cli, ["slurm", str(cal), str(run), "-o", str(tmp_path / "jobs")])
    assert r.exit_code == 2 and "cannot be read until" in r.output and "--dependency=afterok" in r.output, r.output
    assert not (tmp_path / "jobs").exists()


def child_started(parent_pid: int, setup: Path) -> bool:
    """True once a ``python -m nmsctl ... run SETUP`` child of ``parent_pid`` has been exec'd
    (before exec a forked child still shows its parent's command line)."""
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            argv = (d / "cmdline").read_bytes().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        if ppid == parent_pid and b"run" in argv and str(setup).encode() in argv:
            return True
    return False


def _interrupt_batch(tmp_path, signum):
    """A real `nmsctl batch` of three setups, one at a time, signalled as soon as the second setup's
    process exists (readiness, whatever the machine's load: it may still be importing nmsctl)."""
    setups = [_run(tmp_path / f"S{i}.xml", tmp_path / "unused" / f"S{i}") for i in (1, 2, 3)]
    out = tmp_path / "out"
    out.mkdir()
    # an earlier summary that the interrupted batch must replace, not leave standing as if current
    (out / "batch_summary.json").write_text(json.dumps({"n_setups": 3, "ok": 3, "setups": []}))
    env = dict(os.environ, PYTHONPATH=str(REPO))
    with interactive_sigint():
        p = subprocess.Popen([sys.executable, "-m", "nmsctl", "batch", *map(str, setups), "-j", "1", "-o", str(out)],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        for line in p.stderr:  # plain progress lines (not a terminal): S1's "ok" comes before S2 starts
            lines.append(line)
            if "S1.xml -> " in line:
                break
        t0 = time.monotonic()
        while not child_started(p.pid, setups[1]):
            assert p.poll() is None and time.monotonic() - t0 < DEADLINE_S, "".join(lines)
            time.sleep(0.001)  # polling for the condition; no outcome depends on this interval
        p.send_signal(signum)
        _, err = p.communicate(timeout=DEADLINE_S)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, "".join(lines) + err, out


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs /proc to see the batch's children")
@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_batch_interrupted_still_writes_a_complete_summary(tmp_path, signum, code):
    """S1 done, S2 stopped the moment its process exists (under load it used to die of the
    SIGTERM the batch forwards before its handler was installed: -15 in the summary where the
    README promises 143), S3 not run; the summary is complete; the batch exits 143 or 130."""
    rc, err, out = _interrupt_batch(tmp_path, signum)
    assert rc == code, err
    summary = json.loads((out / "batch_summary.json").read_text())
    by = {Path(e["setup"]).stem: e for e in summary["setups"]}
    assert summary["n_setups"] == 3 and len(by) == 3
    assert by["S1"]["status"] == "ok" and (out / "S1" / "results.h5").is_file()
    # the batch stops its children with SIGTERM, whichever signal stopped it
    assert by["S2"]["status"] == "interrupted" and by["S2"]["exit_code"] == 143, by
    assert "terminated (SIGTERM); no partial results were written" in by["S2"]["reason"], by
    assert by["S3"]["status"] == "interrupted" and "not run" in by["S3"]["reason"], by
    assert (summary["ok"], summary["interrupted"]) == (1, 2)
    assert not (out / "S2").exists() and not (out / "S3").exists()
    assert f"interrupted ({signal.Signals(signum).name})" in err and "summary" in err


def test_batch_and_slurm_refuse_results_directories_one_inside_another(tmp_path):
    """Run at the same time, the outer run's commit replaced the inner one's results (an internal
    error, or an 'ok' whose results were gone); now exit 2 before anything runs."""
    outer = _run(tmp_path / "outer.xml", tmp_path / "res" / "x")
    inner = _run(tmp_path / "inner.xml", tmp_path / "res" / "x" / "y")
    for args in (["batch", str(outer), str(inner), "-j", "2", "--summary", str(tmp_path / "s.json")],
                 ["slurm", str(outer), str(inner), "-o", str(tmp_path / "jobs")]):
        r = CliRunner().invoke(cli, args)
        assert r.exit_code == 2 and "one inside the other" in r.output, r.output
        assert len([ln for ln in r.output.splitlines() if "one inside the other" in ln]) == 1
    assert not (tmp_path / "res").exists() and not (tmp_path / "s.json").exists()


@pytest.mark.slow
def test_batch_reruns_results_made_by_another_nmsctl_version(tmp_path):
    setup = _run(tmp_path / "S01.xml", tmp_path / "res" / "S01")
    r = CliRunner().invoke(cli, ["batch", str(setup), "--summary", str(tmp_path / "s.json")])
    assert r.exit_code == 0, r.output
    mj = tmp_path / "res" / "S01" / "metrics.json"
    metrics = json.loads(mj.read_text())
    metrics["provenance"]["nmsctl_version"] = "0.0.1"
    rewrite_result(mj, json.dumps(metrics))
    r = CliRunner().invoke(cli, ["batch", str(setup), "--summary", str(tmp_path / "s.json")])
    summary = json.loads((tmp_path / "s.json").read_text())
    assert r.exit_code == 0 and (summary["ok"], summary["skipped"]) == (1, 0), summary
    assert "made by nmsctl 0.0.1" in r.output, r.output


def test_batch_o_refuses_a_run_that_would_read_the_calibration_it_redirects(tmp_path):
    """An earlier `nmsctl calibrate cal.xml` left its calibrated model where cal.xml says; with
    -o the batch's calibration goes to out/cal, and the run (naming the model where cal.xml
    says) would have used the old model, reported 'ok' (or skipped as up to date)."""
    cal = _calibration(tmp_path / "cal.xml", tmp_path / "res" / "cal")
    r = CliRunner().invoke(cli, ["calibrate", str(cal)])
    assert r.exit_code == 0, r.output
    run = _run(tmp_path / "run.xml", tmp_path / "res" / "run", model=str(tmp_path / "res" / "cal" / CAL_MODEL))
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["batch", str(cal), str(run), "-o", str(out)])
    assert r.exit_code == 2 and "would use its earlier results" in r.output, r.output
    assert str(out / "cal" / CAL_MODEL) in r.output and not out.exists()
    r = CliRunner().invoke(cli, ["slurm", str(cal), str(run), "-o", str(tmp_path / "jobs"),
                                 "--results-root", str(out)])
    assert r.exit_code == 2 and "--results-root writes" in r.output, r.output
    # alone, the run of the existing calibrated model is what the user asked for
    r = CliRunner().invoke(cli, ["batch", str(run), "-o", str(out)])
    assert r.exit_code == 0, r.output


def test_batch_refuses_a_dependency_cycle(tmp_path):
    """Two calibrations each starting from the other's calibrated model: no order works (they
    ran at the same time, each reading the other's results while they were replaced)."""
    a = _calibration(tmp_path / "a.xml", tmp_path / "res" / "a")
    b = _calibration(tmp_path / "b.xml", tmp_path / "res" / "b")
    for me, other in ((a, "b"), (b, "a")):
        me.write_text(me.read_text().replace(f"<model>{REPO}/models/gait2392_knee_ankle_r.xml</model>",
                                             f"<model>{tmp_path / 'res' / other / CAL_MODEL}</model>"))
    r = CliRunner().invoke(cli, ["batch", str(a), str(b), "--summary", str(tmp_path / "s.json")])
    assert r.exit_code == 2 and "break the cycle" in r.output, r.output
    assert not (tmp_path / "res").exists() and not (tmp_path / "s.json").exists()


def _weird_folder(tmp_path) -> Path:
    """A folder whose name has a space, quotes, a $ and a SLURM filename pattern (%j)."""
    d = tmp_path / "a b $HOME 'q\" 50%j"
    d.mkdir()
    return d


def test_slurm_log_paths_keep_a_percent_of_the_job_folder(tmp_path):
    """'%j' in the job folder's name became the job id in '#SBATCH --output': the logs folder did
    not exist and every task failed without a log. The '%' is doubled (SLURM's literal '%')."""
    d = _weird_folder(tmp_path)
    setup = _run(d / "S 1.xml", d / "res" / "S 1")
    r = CliRunner().invoke(cli, ["slurm", str(setup), "-o", str(d / "jobs")])
    assert r.exit_code == 0, r.output
    script = (d / "jobs" / "nmsctl_array.sbatch").read_text()
    out_line = next(ln for ln in script.splitlines() if ln.startswith("#SBATCH --output="))
    assert "50%%j/jobs/logs" in out_line and "50%j/" not in out_line, out_line
    assert subprocess.run(["bash", "-n", str(d / "jobs" / "nmsctl_array.sbatch")]).returncode == 0


@pytest.mark.slow
def test_slurm_array_in_a_folder_with_spaces_quotes_dollar_and_percent(tmp_path):
    """On a real one-node SLURM: the task runs, its logs land in the job folder's logs/, and a
    relative --results-root resolves against the folder `nmsctl slurm` ran in. (The setup's own
    name follows the rules of results directory names under --results-root: no space.)"""
    from slurm_cluster import local_cluster, sbin, unavailable

    why = unavailable()
    if why:
        pytest.skip(why)
    d = _weird_folder(tmp_path)
    setup = _run(d / "S-1.xml", d / "unused")
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    with local_cluster(tmp_path / "cluster") as env:
        env = dict(env, PYTHONPATH=str(REPO))
        p = subprocess.run([sys.executable, "-m", "nmsctl", "slurm", str(setup), "-o", str(d / "jobs"),
                            "--results-root", "res", "--submit"], env=env, capture_output=True, text=True, cwd=cwd)
        assert p.returncode == 0, p.stderr
        job = p.stdout.strip().splitlines()[-1]
        t0, states = time.monotonic(), []
        while time.monotonic() - t0 < DEADLINE_S:
            out = subprocess.run([sbin("scontrol"), "-o", "show", "job", job], env=env, capture_output=True,
                                 text=True).stdout
            states = re.findall(r"JobState=(\S+)", out)
            if states and all(s in ("COMPLETED", "FAILED", "TIMEOUT", "CANCELLED") for s in states):
                break
            time.sleep(1)
    assert states == ["COMPLETED"], states
    assert "nmsctl task 1" in (d / "jobs" / "logs" / f"{job}_1.err").read_text()
    assert (cwd / "res" / "S-1" / "metrics.json").is_file()


def test_a_child_killed_by_sigkill_is_named_so(tmp_path):
    """A child killed by SIGKILL (the OOM killer) was reported as 'exit code -9', or by whatever
    warning it had printed last."""
    from nmsctl.batch import plan_jobs, run_job

    job = plan_jobs([_run(tmp_path / "S01.xml", tmp_path / "res" / "S01")])[0]

    def kill_at_once(proc, done=None):
        if proc is not None:
            proc.send_signal(signal.SIGKILL)

    run_job(job, register=kill_at_once)
    assert job.status == "failed" and job.exit_code == -signal.SIGKILL
    assert job.reason.startswith("killed by SIGKILL"), job.reason
    assert not (tmp_path / "res" / "S01").exists()


def test_batch_o_names_a_symlinked_setup_by_its_own_name(tmp_path):
    """README: -o DIR puts each setup's results in DIR/<setup file name>; a symlinked setup got
    its target's name (two links to one template collided)."""
    base = _run(tmp_path / "template.xml", tmp_path / "unused")
    for n in ("S01", "S02"):
        (tmp_path / f"{n}.xml").symlink_to(base)
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["slurm", str(tmp_path / "S01.xml"), str(tmp_path / "S02.xml"), "-o", str(tmp_path / "jobs"),
                                 "--results-root", str(out)])
    assert r.exit_code == 0, r.output
    assert [ln.split("\t")[2] for ln in (tmp_path / "jobs" / "setups.tsv").read_text().splitlines()] == [
        str(out / "S01"), str(out / "S02")]
    r = CliRunner().invoke(cli, ["batch", str(tmp_path / "S01.xml"), "-o", str(out)])
    assert r.exit_code == 0 and (out / "S01" / "metrics.json").is_file(), r.output


def test_batch_says_a_setup_is_given_twice_and_a_pattern_matched_nothing(tmp_path):
    s = _run(tmp_path / "S01.xml", tmp_path / "res" / "S01")
    r = CliRunner().invoke(cli, ["batch", str(s), str(s), "-o", str(tmp_path / "out")])
    assert r.exit_code == 2 and "is given twice" in r.output, r.output
    r = CliRunner().invoke(cli, ["batch", str(tmp_path / "X*.xml"), "--summary", str(tmp_path / "s.json")])
    reason = json.loads((tmp_path / "s.json").read_text())["setups"][0]["reason"]
    assert r.exit_code == 4 and "shell pattern that matched no file" in reason, reason


@pytest.mark.slow
def test_batch_reruns_results_made_by_other_code_of_the_same_version(tmp_path):
    """The version stays the same between development commits: results whose sources hash differs (or
    that have none, from before the hash was recorded) are made again; the same code skips them."""
    from nmsctl.provenance import sources_sha256

    setup = _run(tmp_path / "S01.xml", tmp_path / "res" / "S01")
    args = ["batch", str(setup), "--summary", str(tmp_path / "s.json")]
    assert CliRunner().invoke(cli, args).exit_code == 0
    mj = tmp_path / "res" / "S01" / "metrics.json"
    metrics = json.loads(mj.read_text())
    assert metrics["provenance"]["nmsctl_sources_sha256"] == sources_sha256()
    r = CliRunner().invoke(cli, args)
    summary = json.loads((tmp_path / "s.json").read_text())
    assert r.exit_code == 0 and (summary["ok"], summary["skipped"]) == (0, 1), summary
    for edit in ("0" * 64, None):
        metrics = json.loads(mj.read_text())
        if edit is None:
            del metrics["provenance"]["nmsctl_sources_sha256"]
        else:
            metrics["provenance"]["nmsctl_sources_sha256"] = edit
        rewrite_result(mj, json.dumps(metrics))
        r = CliRunner().invoke(cli, args)
        summary = json.loads((tmp_path / "s.json").read_text())
        assert r.exit_code == 0 and (summary["ok"], summary["skipped"]) == (1, 0), (edit, summary)
        assert "made by other nmsctl sources" in r.output, r.output
