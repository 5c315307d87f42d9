"""nmsctl report on hand-edited, foreign or damaged JSON inputs (calibration.json, metrics.json):
exit 2 naming the file (and the member), never an internal error, and no page written."""
from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from minimal import write_minimal

from nmsctl.cli.main import cli


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """The minimal model's run (one trial 't1', DOF 'knee')."""
    folder = tmp_path_factory.mktemp("case")
    setup = write_minimal(folder)
    r = CliRunner().invoke(cli, ["-q", "run", str(setup), "-o", str(folder / "out")])
    assert r.exit_code == 0, r.output
    return folder / "out"


def _report(run_dir, tmp_path, *extra):
    return CliRunner().invoke(cli, ["report", str(run_dir), *extra, "-o", str(tmp_path / "rep")])


def _error(r, tmp_path, *needles):
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output and "internal error" not in r.output, r.output
    line = [ln for ln in r.output.splitlines() if ln.startswith("nmsctl: error:")]
    assert line, r.output
    for n in needles:
        assert n in r.output, r.output
    assert not (tmp_path / "rep").exists()


BIG = "1" + "0" * 400  # a JSON integer no float holds


@pytest.mark.parametrize("content, needles", [
    (b'{"optimizer": "\xff\xfe"}', ["not UTF-8 text"]),
    (b"[" * 100000 + b"]" * 100000, ["nested too deeply"]),
    (b'{"steps": ' + b"[" * 5000 + b"]" * 5000 + b"}", ["nested too deeply"]),
    (b'{"steps": [{"name": "s\\ud800", "parameters": [{"parameter": "c1"}]}]}', ["not a character"]),
    ((f'{{"steps": [{{"history": [{{"evaluations": {BIG}, "objective": 1}}]}}]}}').encode(),
     ["<steps[0].history[0].evaluations>: is the number 1000", "too large"]),
    (('{"validation": {"parameter_stability": {"unstable": ["a"], "parameters": [{"parameter": "a", "stable": false, '
      f'"jackknife_std_error": {BIG}}}]}}}}}}').encode(), ["jackknife_std_error>", "too large"]),
    (('{"seconds": 1%s}' % ("0" * 5000)).encode(), ["not readable JSON", "digits"]),
    (b'{"bootstrap": {"over": "cycles", "cycles": {"t1": {"frames_in_cycles": "<b>x</b>"}}}}',
     ["<bootstrap.cycles.t1.frames_in_cycles>: is the text '<b>x</b>', expected an integer"]),
])
def test_damaged_calibration_json_is_exit_2_naming_the_file(run_dir, tmp_path, content, needles):
    """Non-UTF-8 bytes, nesting deeper than the JSON reader recurses, a lone-surrogate escape
    (valid JSON, but no character: the page could not be written) and integers beyond a float
    were internal errors (UnicodeDecodeError, RecursionError, UnicodeEncodeError, OverflowError)."""
    cal = tmp_path / "calibration.json"
    cal.write_bytes(content)
    r = _report(run_dir, tmp_path, "--calibration", str(cal))
    _error(r, tmp_path, str(cal), *needles)


def test_calibrated_model_name_too_long_for_the_file_system_is_a_warning(run_dir, tmp_path):
    """calibration.json's calibrated_model too long a name (ENAMETOOLONG) was an internal OSError;
    it is the model-not-found warning."""
    cal = tmp_path / "calibration.json"
    cal.write_text(json.dumps({"calibrated_model": "m" * 5000 + ".xml", "steps": []}))
    r = _report(run_dir, tmp_path, "--calibration", str(cal))
    assert r.exit_code == 0, r.output
    assert "is not found, so whether the results" in r.output


@pytest.mark.parametrize("edit, needles", [
    (lambda m: [1, 2], ["(top level)>: is an array, expected an object"]),
    (lambda m: m["trials"]["t1"]["dofs"]["knee"].update(n_frames=None), ["<trials.t1.dofs.knee.n_frames>: is null"]),
    (lambda m: m["trials"]["t1"]["dofs"]["knee"].update(r2=None), ["<trials.t1.dofs.knee.r2>: is null"]),
    (lambda m: m["trials"]["t1"]["dofs"]["knee"].pop("rmse"), ["<trials.t1.dofs.knee.rmse>: is missing"]),
    (lambda m: m["trials"]["t1"].update(warnings=[{"a": 1}]), ["<trials.t1.warnings[0]>: is an object"]),
    (lambda m: m["trials"].update(t1=[]), ["<trials.t1>: is an array, expected an object"]),
    (lambda m: m.update(provenance=[["a", "b", "c"]]), ["<provenance>: is an array"]),
    (lambda m: m["provenance"].update({"input:/x": ["a"]}), ["<provenance.input:/x>: is an array, expected a text"]),
])
def test_malformed_metrics_json_is_exit_2_naming_the_member(run_dir, tmp_path, edit, needles):
    """metrics.json was read without any check: a hand-edited one was an internal error
    (AttributeError, TypeError: int(None), a null R² formatted, an unhashable warning)."""
    copy = tmp_path / "out"
    shutil.copytree(run_dir, copy)
    m = json.loads((copy / "metrics.json").read_text())
    new = edit(m)
    (copy / "metrics.json").write_text(json.dumps(new if isinstance(new, list) else m))  # edited in place
    r = _report(copy, tmp_path)
    _error(r, tmp_path, str(copy / "metrics.json"), *needles)


@pytest.mark.parametrize("content", [b"\xff\xfe{}", b"[" * 100000 + b"]" * 100000])
def test_damaged_metrics_json_is_exit_2(run_dir, tmp_path, content):
    copy = tmp_path / "out"
    shutil.copytree(run_dir, copy)
    (copy / "metrics.json").write_bytes(content)
    r = _report(copy, tmp_path)
    _error(r, tmp_path, str(copy / "metrics.json"))


def _replace(g, key, data):
    del g[key]
    g[key] = data


@pytest.mark.parametrize("edit, needles", [
    (lambda g: _replace(g, "joint_moments", g["joint_moments"][()][:, 0]), ["'/t1/joint_moments'", "shape (81,)"]),
    (lambda g: _replace(g, "joint_moments", np.array(["x"] * 3, dtype=h5py.string_dtype())), ["'/t1/joint_moments'"]),
    (lambda g: _replace(g, "time", g["time"][()][:10]), ["'/t1/joint_moments'", "(10, 1)"]),
    (lambda g: _replace(g, "time", np.full(g["time"].shape, np.nan)), ["'/t1/time'", "finite and increasing"]),
    (lambda g: _replace(g, "time", 1.0), ["'/t1/time'"]),
    (lambda g: (_replace(g, "time", np.zeros(0)), _replace(g, "joint_moments", np.zeros((0, 1)))), ["'/t1/time'"]),
    (lambda g: g.attrs.__setitem__("dof_names", np.array(["knee", "b"], dtype=h5py.string_dtype())),
     ["'/t1/joint_moments'", "(81, 2)"]),
    (lambda g: _replace(g, "force", g["force"][()][:, :1]), ["'/t1/force'", "(81, 2)"]),
    (lambda g: _replace(g, "recorded_moments", g["recorded_moments"][()][:5]), ["'/t1/recorded_moments'"]),
    (lambda g: _replace(g, "activation", g["activation"][()][:, :, None]), ["'/t1/activation'"]),
    (lambda g: _replace(g, "moment_arms", g["moment_arms"][()][:, :, 0]), ["'/t1/moment_arms'", "(81, 2, 1)"]),
])
def test_results_h5_of_inconsistent_shapes_is_exit_2_naming_the_dataset(run_dir, tmp_path, edit, needles):
    """results.h5 was checked for its groups and names only: a dataset of the wrong shape or type
    (a DOF's moments 1-D, fewer times than frames, a name list longer than the columns, NaN times)
    was an internal IndexError/ValueError in the figures."""
    copy = tmp_path / "out"
    shutil.copytree(run_dir, copy)
    with h5py.File(copy / "results.h5", "a") as h5:
        edit(h5["t1"])
    r = _report(copy, tmp_path)
    _error(r, tmp_path, str(copy / "results.h5"), *needles)


def _decomposition(path, edit=None):
    """A small decomposition.h5 as nmsctl decompose writes it (one grid, two units)."""
    with h5py.File(path, "w") as h5:
        g = h5.create_group("g1")
        data = {"discharge_unit": np.array([0, 0, 1, 1]), "discharge_sample": np.array([100, 300, 150, 400]),
                "sil": np.array([0.9, 0.95]), "pnr": np.array([30.0, 32.0]), "mean_rate_hz": np.array([8.0, 9.0]),
                "n_discharges": np.array([2, 2]), "muap_templates": np.ones((2, 4, 10)), "channels_used": np.arange(4)}
        attrs = {"fs": 2048.0, "n_samples": 2048, "start_sample": 0, "muscle": "flexor",
                 "grid_layout": np.arange(4).reshape(2, 2)}
        if edit:
            edit(data, attrs)
        for k, v in data.items():
            g[k] = v
        for k, v in attrs.items():
            g.attrs[k] = v
    return path


def test_a_small_decomposition_is_reported(run_dir, tmp_path):
    dec = _decomposition(tmp_path / "decomposition.h5")
    r = _report(run_dir, tmp_path, "--decomposition", str(dec))
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize("edit, needle", [
    # checked as analyze checks the file (nmsctl.io.analysis_io.read_unit_set)
    (lambda d, a: a.update(fs=0.0), "'/g1' attribute fs"),
    (lambda d, a: a.update(fs=float("nan")), "'/g1' attribute fs"),
    (lambda d, a: a.update(n_samples=-5), "'/g1' attribute n_samples"),
    (lambda d, a: a.update(start_sample=-3), "'/g1' attribute start_sample"),
    (lambda d, a: d.update(discharge_sample=np.array([100.5, 300, 150, 400])), "'/g1/discharge_sample'"),
    (lambda d, a: d.update(discharge_unit=np.array([0, 0, 1])), "'/g1/discharge_unit'"),
    (lambda d, a: d.update(discharge_unit=np.array([0, 0, 1, 7])), "'/g1/n_discharges'"),
    # what the page reads besides
    # three units by the counts, two SILs: the shared reader names the SIL list
    (lambda d, a: d.update(discharge_unit=np.array([0, 0, 1, 2]), n_discharges=np.array([2, 1, 1])),
     "'/g1/sil': shape (2,), expected (3,)"),
    (lambda d, a: d.update(sil=np.ones((2, 2))), "'/g1/sil'"),
    (lambda d, a: d.update(pnr=np.array([30.0])), "'/g1/pnr'"),
    (lambda d, a: d.update(muap_templates=np.ones(3)), "'/g1/muap_templates'"),
])
def test_decomposition_h5_of_inconsistent_shapes_is_exit_2_naming_the_dataset(run_dir, tmp_path, edit, needle):
    """decomposition.h5 was checked for its groups only: a zero or NaN sampling rate, a negative
    length, fractional discharge samples, units beyond the SIL list or a 1-D template array were
    internal errors (ZeroDivisionError, ValueError, IndexError) in the figures."""
    dec = _decomposition(tmp_path / "decomposition.h5", edit)
    r = _report(run_dir, tmp_path, "--decomposition", str(dec))
    _error(r, tmp_path, str(dec), needle)


@pytest.mark.parametrize("content", [b"[1, 2]", b'{"provenance": [1]}', b"\xff\xfe{}", b"[" * 100000 + b"]" * 100000,
                                     b'{"provenance": {"setup_sha256": ["x"]}}'])
def test_batch_takes_a_damaged_metrics_json_as_not_up_to_date(tmp_path, content):
    """nmsctl batch's up-to-date check read metrics.json's provenance with only JSON syntax errors
    caught: an array, a non-object provenance, non-UTF-8 bytes or deep nesting stopped the whole
    batch with an internal error. Such a results directory is not up to date: the setup runs again."""
    from nmsctl.batch import Job, up_to_date

    setup = write_minimal(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.h5").write_bytes(b"")
    (out / "metrics.json").write_bytes(content)
    assert up_to_date(Job(setup=setup, results_dir=out)) is False
