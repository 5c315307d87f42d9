"""The command line through click's CliRunner: outputs, provenance, errors, atomicity."""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from minimal import write_minimal

from nmsctl import __version__
from nmsctl.cli.main import cli
from nmsctl.io.sto import read_table


@pytest.fixture
def runner():
    return CliRunner()


@pytest.fixture
def setup(tmp_path):
    return write_minimal(tmp_path)


def one_line_error(result, *needles):
    assert result.exit_code == 2, result.output
    out = result.output.strip()
    assert "Traceback" not in out
    assert out.startswith("nmsctl: error: ")
    for n in needles:
        assert n in out, out
    return out


def test_version(runner):
    r = runner.invoke(cli, ["--version"])
    assert r.exit_code == 0 and __version__ in r.output


def test_run_writes_every_output_with_provenance(runner, setup):
    r = runner.invoke(cli, ["run", str(setup)])
    assert r.exit_code == 0, r.output
    out = setup.parent / "out"
    names = {p.name for p in (out / "t1").iterdir()}
    for stem in ("activations", "norm_fibre_lengths", "fibre_velocities", "pennation_angles", "tendon_strains",
                 "muscle_forces", "mtu_lengths", "moment_arms_knee", "mtu_stiffness", "joint_moments",
                 "joint_stiffness", "tendon_stiffness", "coactivation_index"):
        assert f"{stem}.sto" in names
    moments = read_table(out / "t1" / "joint_moments.sto")
    assert moments.labels == ["knee"] and moments.time[0] == pytest.approx(0.1) and moments.time[-1] == pytest.approx(0.9)
    assert "nmsctl_version" in moments.metadata and "setup_sha256" in moments.metadata
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["trials"]["t1"]["dofs"]["knee"]) >= {"r2", "rmse", "nrmse"}
    assert metrics["provenance"]["nmsctl_version"] == __version__
    with h5py.File(out / "results.h5") as h5:
        assert h5.attrs["nmsctl_version"] == __version__
        assert any(k.startswith("input:") and k.endswith("emg.sto") for k in h5.attrs)
        assert h5["t1/force"].attrs["unit"] == "N"
        assert list(h5["t1"].attrs["mtu_names"]) == ["flexor", "extensor"]
        np.testing.assert_allclose(h5["t1/joint_moments"][:, 0], moments.data[:, 0], rtol=0, atol=0)
    assert not list(out.parent.glob(".*.nmsctl-stage-*")) and not list(out.parent.glob(".*.nmsctl-old-*"))


def test_output_override(runner, setup, tmp_path):
    r = runner.invoke(cli, ["run", str(setup), "-o", str(tmp_path / "batch" / "job1")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "batch" / "job1" / "results.h5").is_file()
    assert not (setup.parent / "out").exists()


def test_same_inputs_identical_outputs(runner, setup, tmp_path):
    for d in ("a", "b"):
        assert runner.invoke(cli, ["run", str(setup), "-o", str(tmp_path / d)]).exit_code == 0
    with h5py.File(tmp_path / "a" / "results.h5") as a, h5py.File(tmp_path / "b" / "results.h5") as b:
        for key in a["t1"]:
            assert np.array_equal(a["t1"][key][()], b["t1"][key][()], equal_nan=True), key


def test_misspelt_element(runner, setup):
    setup.write_text(setup.read_text().replace("<tendon>elastic</tendon>", "<tendom>elastic</tendom>"))
    one_line_error(runner.invoke(cli, ["run", str(setup)]), "run.xml:4", "<tendom>", "did you mean 'tendon'")


def test_missing_file(runner, setup):
    (setup.parent / "emg.sto").unlink()
    one_line_error(runner.invoke(cli, ["run", str(setup)]), "run.xml:8", "excitation file 'emg.sto' not found")


def test_bad_number(runner, setup):
    model = setup.parent / "model.xml"
    model.write_text(model.read_text().replace("<maxIsometricForce>1000<", "<maxIsometricForce>1e3N<"))
    one_line_error(runner.invoke(cli, ["run", str(setup)]), "model.xml:", "<maxIsometricForce>", "'1e3N' is not a number")


def test_time_range_outside_data(runner, setup):
    setup.write_text(setup.read_text().replace('end="0.9"', 'end="3.0"'))
    one_line_error(runner.invoke(cli, ["run", str(setup)]), "run.xml:13", "<timeRange>", "outside the data", "emg.sto covers 0-1 s and ik.mot 0-1 s")


def test_channel_missing_from_file(runner, setup):
    setup.write_text(setup.read_text().replace(">ext</channel>", ">extx</channel>"))
    one_line_error(runner.invoke(cli, ["run", str(setup)]), "emg.sto", "extx")


def test_nan_in_data(runner, setup):
    emg = setup.parent / "emg.sto"
    lines = emg.read_text().splitlines()
    cells = lines[20].split("\t")
    cells[2] = "nan"
    lines[20] = "\t".join(cells)
    emg.write_text("\n".join(lines) + "\n")
    one_line_error(runner.invoke(cli, ["run", str(setup)]), "emg.sto:21", "ext")


def test_interrupted_run_leaves_no_partial_output(runner, setup, monkeypatch):
    import nmsctl.io.results as results

    calls = {"n": 0}
    real = results.write_sto

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(results, "write_sto", flaky)
    r = runner.invoke(cli, ["run", str(setup)])
    assert r.exit_code == 130 and "no partial results" in r.output
    out = setup.parent / "out"
    assert not out.exists() or not [p for p in out.rglob("*") if p.is_file()]


def test_check_only(runner, setup):
    r = runner.invoke(cli, ["run", str(setup), "--check"])
    assert r.exit_code == 0 and "OK" in r.output
    assert not (setup.parent / "out").exists()


def test_templates_are_valid_xml_against_the_schemas(runner):
    from lxml import etree

    from nmsctl.setup.xml import _schema

    for flag, schema in (("--print-template", "nmsctl_run.xsd"), ("--print-model-template", "nmsctl_model.xsd")):
        r = runner.invoke(cli, ["run", flag])
        assert r.exit_code == 0
        doc = etree.fromstring(r.output.encode())
        assert _schema(schema)[0].validate(doc), _schema(schema)[0].error_log


def test_report_after_run(runner, setup, tmp_path):
    assert runner.invoke(cli, ["run", str(setup)]).exit_code == 0
    r = runner.invoke(cli, ["report", str(setup), "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "rep" / "out.html").stat().st_size > 10_000  # one self-contained page per setup
    rows = (tmp_path / "rep" / "metrics.csv").read_text().splitlines()
    assert rows[0] == "run,trial,dof,r2,rmse_nm,nrmse,pearson_r,n_frames" and rows[1].startswith("out,t1,knee,")


def test_cohort_report(runner, setup, tmp_path):
    setups = []
    for d in ("s1", "s2"):
        text = setup.read_text().replace("<resultsDirectory>out</resultsDirectory>",
                                         f"<resultsDirectory>{tmp_path / d}</resultsDirectory>")
        (setup.parent / f"{d}.xml").write_text(text)
        setups.append(str(setup.parent / f"{d}.xml"))
        # each setup's own results (the report refuses results another setup made)
        assert runner.invoke(cli, ["run", setups[-1]]).exit_code == 0
    r = runner.invoke(cli, ["report", *setups, "-o", str(tmp_path / "cohort")])
    assert r.exit_code == 0, r.output
    stats = (tmp_path / "cohort" / "cohort_metrics.csv").read_text().splitlines()
    assert stats[0].startswith("dof,n,r2_mean,r2_sd,") and stats[1].startswith("knee,2,")
    assert (tmp_path / "cohort" / "cohort.html").is_file()


def test_report_before_run_says_what_to_do(runner, setup):
    one_line_error(runner.invoke(cli, ["report", str(setup)]), "results.h5", "run `nmsctl run`")


def test_quiet_prints_nothing_on_success(runner, setup):
    r = runner.invoke(cli, ["-q", "run", str(setup)])
    assert r.exit_code == 0 and r.output == ""


def test_help_loads_no_numerical_library():
    """``nmsctl --help`` is instant: the libraries are imported by the commands that use them.
    Checked by the modules loaded (in a fresh interpreter), not by a time."""
    import subprocess
    import sys

    code = ("import sys\nfrom click.testing import CliRunner\nfrom nmsctl.cli.main import cli\n"
            "r = CliRunner().invoke(cli, ['--help'])\nassert r.exit_code == 0, r.output\n"
            "print(' '.join(m for m in ('numpy', 'scipy', 'numba', 'pandas', 'h5py', 'lxml') if m in sys.modules))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"nmsctl --help imported {r.stdout.strip()}"
