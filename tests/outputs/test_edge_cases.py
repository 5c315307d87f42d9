"""Edge cases of outputs found by adversarial reviews: symlinks, batch summaries, simulate outputs, slurm options, bootstrap sidecars, prediction bands, nested results."""
from __future__ import annotations

import hashlib
import json
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from badinput import edit
from cases import write_calibration
from click.testing import CliRunner
from conftest import DEADLINE_S
from results_helpers import (
    _add_spare_mtu,
    _calibrated_pair,
    _calibrated_with_bootstrap,
    _run_with_hand_written_sidecar,
    error_line,
    nmsctl_cmd,
    no_leftovers,
    set_trial_name,
    snapshot,
    subprocess_env,
)

from nmsctl.cli.main import cli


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


@pytest.mark.slow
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

