"""Fixtures and helpers of the tests of what nmsctl writes (tests/outputs/): cases, snapshots,
real subprocesses. A pytest plugin of tests/conftest.py, so its fixtures serve every test."""
from __future__ import annotations

import hashlib
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from badinput import edit
from cases import write_calibration
from click.testing import CliRunner
from conftest import DEADLINE_S
from minimal import write_minimal

from nmsctl.cli.main import cli
from nmsctl.setup.model_xml import read_model

REPO = Path(__file__).resolve().parents[1]


def minimal_case(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    return write_minimal(folder)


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


UNSAFE_TRIAL_NAMES = [
    ("../../x", "path separator"), ("../x", "path separator"), ("x..y", "'..'"), ("a/b", "path separator"), ("a\\\\b", "path separator"),
    ("/tmp/abs", "path separator"), ("..", "'..'"), (".", "not allowed"), ("", "empty"),
    ("results.h5", "reserved"), ("metrics.json", "reserved"), ("CON", "reserved"), ("nul.txt", "reserved"),
    ("x" * 150, "characters long"), ("two words", "not allowed"), ("-leading", "not allowed"),
    (".hidden", "not allowed"), ("tab\tname", "not allowed"), ("caf\u00e9", "not allowed"),
    ("semi;colon", "not allowed"), ("star*", "not allowed"),
]


DECOMPOSE = """<?xml version="1.0" encoding="UTF-8"?>
<nmsctlDecompose version="1">
  <resultsDirectory>out</resultsDirectory>
  <grid name="{name}" muscle="{muscle}"><file>{emg}</file></grid>
</nmsctlDecompose>
"""


def _sto_data(path: Path) -> str:
    text = path.read_text()
    return text[text.index("endheader"):]  # the header holds the creation time (provenance)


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


def _cold_cache_files(cache: Path) -> list:
    return list(cache.rglob("*.nbi")) if cache.is_dir() else []


def _limit_file_size(kib):
    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (kib * 1024, kib * 1024))
    return apply


def _calibrated_pair(runner, setup):
    """A calibration of ``setup``'s model, calibrated, and a run setup of its calibrated model."""
    folder = setup.parent
    cal = write_calibration(setup)
    run_cal = folder / "run_cal.xml"
    run_cal.write_text(setup.read_text().replace("<model>model.xml</model>", "<model>cal/calibrated_model.xml</model>")
                       .replace("<resultsDirectory>out", "<resultsDirectory>out_cal"))
    assert runner.invoke(cli, ["calibrate", str(cal)]).exit_code == 0
    return folder, cal, run_cal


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


@pytest.fixture
def runner():
    return CliRunner()


@pytest.fixture
def setup(tmp_path):
    return minimal_case(tmp_path / "case")


@pytest.fixture(scope="module")
def emg_example():
    return REPO / "example_data" / "hdemg_example.h5"


@pytest.fixture
def slow_setup(tmp_path):
    """A setup whose run lasts long enough (~1-3 s) to be interrupted while it works."""
    setup = minimal_case(tmp_path / "case")
    text = setup.read_text()
    trial = text[text.index("<trial"):text.index("</trial>") + len("</trial>")]
    trials = "\n".join(trial.replace('name="t1"', f'name="t{i}"') for i in range(1, 13))
    setup.write_text(text.replace(trial, trials))
    return setup
