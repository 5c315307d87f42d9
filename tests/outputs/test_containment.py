"""Names that become paths, and inputs that are never written: trial, grid and muscle names, results directories, calibrated models."""
from __future__ import annotations

import json

import pytest
from cases import write_calibration
from results_helpers import (
    DECOMPOSE,
    UNSAFE_TRIAL_NAMES,
    error_line,
    set_trial_name,
    snapshot,
)

from nmsctl.cli.main import cli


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


@pytest.mark.parametrize("muscle", ["../../x", "/abs/x", "a/b", "..", "results.h5", ""])
def test_decompose_muscle_option_cannot_become_a_path(runner, tmp_path, emg_example, muscle):
    out = tmp_path / "dec" / "out"
    r = runner.invoke(cli, ["decompose", "--emg", str(emg_example), "--muscle", muscle, "-o", str(out)])
    error_line(r, 2, "--muscle")
    assert not (tmp_path / "dec").exists() and not list(tmp_path.rglob("*openhdemg.json"))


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

