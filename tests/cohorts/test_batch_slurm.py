"""nmsctl batch (local process pool) and nmsctl slurm (job arrays), the latter on a real
one-node SLURM cluster started on localhost by the test."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import DEADLINE_S, REPO

from nmsctl.cli.main import cli


def _setup_copy(src: str, dst: Path, subs=None) -> Path:
    """A copy of a shipped setup with its relative paths made absolute (it lives in tmp)."""
    text = (REPO / "setups" / src).read_text().replace('"../', f'"{REPO}/').replace(">../", f">{REPO}/")
    for old, new in (subs or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    dst.write_text(text)
    return dst


@pytest.fixture
def cohort(tmp_path):
    s = tmp_path / "setups"
    s.mkdir()
    good1 = _setup_copy("example_walk36.xml", s / "S01.xml")
    good2 = _setup_copy("example_walk36.xml", s / "S02.xml", {'<timeRange start="10" end="22"/>':
                                                              '<timeRange start="6" end="14"/>'})
    bad_range = _setup_copy("example_walk36.xml", s / "S03.xml", {'<timeRange start="10" end="22"/>':
                                                                   '<timeRange start="10" end="99"/>'})
    bad_xml = s / "S04.xml"
    bad_xml.write_text("<nmsctlRun version='1'><model>x.xml</model>\n<trial name='a'>\n</nmsctlRun>\n")
    return tmp_path, [good1, good2, bad_range, bad_xml]


@pytest.mark.slow
def test_batch_continues_past_failures_and_skips_up_to_date(cohort):
    tmp, setups = cohort
    out = tmp / "results"
    runner = CliRunner()
    r = runner.invoke(cli, ["batch", *map(str, setups), "-j", "2", "-o", str(out)])
    assert r.exit_code == 4, r.output
    summary = json.loads((out / "batch_summary.json").read_text())
    assert (summary["ok"], summary["failed"], summary["skipped"]) == (2, 2, 0)
    by = {Path(e["setup"]).stem: e for e in summary["setups"]}
    assert by["S01"]["status"] == by["S02"]["status"] == "ok"
    assert (out / "S01" / "metrics.json").is_file() and (out / "S02" / "results.h5").is_file()
    # the failed ones are named with their one-line reasons, and left nothing behind
    assert by["S03"]["status"] == "failed" and "timeRange" in by["S03"]["reason"] and "outside the data" in by["S03"]["reason"]
    assert by["S04"]["status"] == "failed" and "not well-formed XML" in by["S04"]["reason"]
    assert not (out / "S03").exists() and not (out / "S04").exists()
    assert not [p for p in out.iterdir() if ".nmsctl-stage-" in p.name]
    lines = r.output.splitlines()
    assert any(re.search(r"FAILED\s+.*S03\.xml: .*timeRange", ln) for ln in lines)
    assert any(re.search(r"ok\s+.*S01\.xml -> ", ln) for ln in lines)
    # second pass: the two good ones are up to date; changing a setup makes it run again
    r = runner.invoke(cli, ["batch", str(setups[0]), str(setups[1]), "-o", str(out)])
    assert r.exit_code == 0, r.output
    s2 = json.loads((out / "batch_summary.json").read_text())
    assert (s2["ok"], s2["skipped"]) == (0, 2)
    setups[1].write_text(setups[1].read_text().replace('end="14"', 'end="15"'))
    r = runner.invoke(cli, ["batch", str(setups[0]), str(setups[1]), "-o", str(out)])
    s3 = json.loads((out / "batch_summary.json").read_text())
    assert r.exit_code == 0 and (s3["ok"], s3["skipped"]) == (1, 1)
    assert [e["status"] for e in s3["setups"]] == ["skipped", "ok"]
    r = runner.invoke(cli, ["batch", str(setups[0]), "--force", "-o", str(out)])
    assert r.exit_code == 0 and json.loads((out / "batch_summary.json").read_text())["ok"] == 1


def test_slurm_script_and_list(cohort):
    tmp, setups = cohort
    jobs = tmp / "jobs"
    r = CliRunner().invoke(cli, ["slurm", *map(str, setups[:2]), str(setups[0]).replace("S01", "S01"),
                                 "-o", str(jobs), "--results-root", str(tmp / "res")])
    assert r.exit_code == 2 and "same results directory" in r.output  # a setup twice
    r = CliRunner().invoke(cli, ["slurm", *map(str, setups[:2]), "-o", str(jobs), "--results-root", str(tmp / "res"),
                                 "--cpus", "2", "--mem", "3G", "--time", "00:20:00", "--max-parallel", "1"])
    assert r.exit_code == 0, r.output
    script = (jobs / "nmsctl_array.sbatch").read_text()
    for want in ("#SBATCH --array=1-2%1", "#SBATCH --cpus-per-task=2", "#SBATCH --mem=3G", "#SBATCH --time=00:20:00",
                 f"#SBATCH --output={jobs}/logs/%A_%a.out", "set -euo pipefail", 'NUMBA_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"'):
        assert want in script, want
    assert subprocess.run(["bash", "-n", str(jobs / "nmsctl_array.sbatch")]).returncode == 0
    rows = [ln.split("\t") for ln in (jobs / "setups.tsv").read_text().splitlines()]
    assert rows == [["run", str(setups[0]), str(tmp / "res" / "S01")], ["run", str(setups[1]), str(tmp / "res" / "S02")]]
    r = CliRunner().invoke(cli, ["slurm", str(setups[0]), "-o", str(jobs), "--mem", "3 GB", "--time", "1h"])
    assert r.exit_code == 2 and "--mem" in r.output and "--time" in r.output
    r = CliRunner().invoke(cli, ["slurm", str(setups[3]), "-o", str(jobs)])
    assert r.exit_code == 2 and "not well-formed XML" in r.output


@pytest.mark.slow
def test_slurm_array_on_a_real_one_node_cluster(cohort):
    """3-task array completes; a calibration killed at its 1-minute time limit leaves nothing."""
    from slurm_cluster import local_cluster, sbin, unavailable

    why = unavailable()
    if why:
        pytest.skip(why)
    tmp, setups = cohort
    good = setups[:2] + [_setup_copy("example_walk36.xml", tmp / "setups" / "S05.xml", {
        '<timeRange start="10" end="22"/>': '<timeRange start="12" end="20"/>'})]
    res = tmp / "res"
    cal = _setup_copy("calibrate_example_walk36.xml", tmp / "setups" / "C01.xml", {
        # an annealing budget that no machine finishes within the 1-minute limit (epsilon 0: no early stop)
        '<leastSquares starts="2" seed="1" maxEvaluations="4000" polishEvaluations="0"/>':
        '<simulatedAnnealing><epsilon>0</epsilon><maxNoEval>100000000</maxNoEval></simulatedAnnealing>'})
    cal.write_text(re.sub(r"<calibratedModel>[^<]*</calibratedModel>",
                          "<calibratedModel>C01_calibrated.xml</calibratedModel>", cal.read_text()))
    with local_cluster(tmp / "cluster") as env:
        def submit(args, jobs):
            p = subprocess.run([sys.executable, "-m", "nmsctl", "slurm", *args, "-o", str(jobs), "--results-root", str(res),
                                "--submit"], env=env, capture_output=True, text=True, cwd=tmp)
            assert p.returncode == 0, p.stderr
            return p.stdout.strip().splitlines()[-1]

        t0 = time.monotonic()
        killed = submit([str(cal), "--time", "1"], tmp / "jobs_cal")
        array = submit([*map(str, good), "--time", "5", "--max-parallel", "2"], tmp / "jobs")

        def state(job):
            out = subprocess.run([sbin("scontrol"), "-o", "show", "job", job], env=env, capture_output=True, text=True).stdout
            return re.findall(r"JobState=(\S+)", out)

        while time.monotonic() - t0 < DEADLINE_S:  # a failure deadline, generous for a loaded machine
            st = state(array) + state(killed)
            if st and all(s in ("COMPLETED", "FAILED", "TIMEOUT", "CANCELLED") for s in st):
                break
            time.sleep(2)
        assert state(array) == ["COMPLETED"] * 3, (state(array), _logs(tmp / "jobs"))
        assert state(killed) == ["TIMEOUT"], (state(killed), _logs(tmp / "jobs_cal"))
    for s in good:
        m = json.loads((res / s.stem / "metrics.json").read_text())
        assert set(m["trials"]["walk36"]["dofs"]) == {"knee_angle_r", "ankle_angle_r"}
        assert m["provenance"]["setup"] == str(s)
    logs = _logs(tmp / "jobs")
    assert logs.count("nmsctl task ") == 3
    # the task killed at its time limit: SIGTERM handled, nothing partial anywhere
    err = _logs(tmp / "jobs_cal")
    assert "terminated (SIGTERM)" in err, err
    assert not (res / "C01").exists() and not list(tmp.rglob("C01_calibrated.xml"))
    assert not [p.name for p in res.iterdir() if p.name.startswith(".")], list(res.iterdir())


def _logs(folder: Path) -> str:
    return "\n".join(f"== {p.name}\n{p.read_text()}" for p in sorted((folder / "logs").glob("*")))
