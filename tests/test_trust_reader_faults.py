"""Input-reader faults found by a systematic hunt over the readers (setups, models, tables, HDF5).

Each case used to end in an internal error, a silently wrong value or a message without the file;
every input problem must be exit 2 with file:line and element, and nothing may be written.
"""
from __future__ import annotations

from badinput import edit, error_text, invoke, setup_in
from nmsctl.setup.model_xml import read_model


def test_comment_inside_a_number_does_not_cut_it(tmp_path):
    """``<maxIsometricForce>10<!-- -->00</...>`` is 1000 N (XML comments are not content), not 10 N."""
    setup_in(tmp_path)
    edit(tmp_path / "model.xml", "<maxIsometricForce>1000<", "<maxIsometricForce>10<!-- was 1500 -->00<")
    edit(tmp_path / "model.xml", "<mtus>flexor extensor</mtus>", "<mtus>flexor <!-- x --> extensor</mtus>")
    edit(tmp_path / "model.xml", "<c2>-0.4</c2>", "<c2><?editor note?>-0.4</c2>")
    model = read_model(tmp_path / "model.xml")
    flexor = next(m for m in model.mtus if m.name == "flexor")
    assert flexor.max_isometric_force == 1000.0
    assert flexor.c2 == -0.4
    assert list(model.dofs[0].mtus) == ["flexor", "extensor"]


def test_comment_inside_a_setup_value_does_not_cut_it(tmp_path):
    run_xml = setup_in(tmp_path)
    edit(run_xml, "<resultsDirectory>out<", "<resultsDirectory>o<!-- renamed -->ut<")
    code, out = invoke("run", run_xml)
    assert code == 0, out
    assert (tmp_path / "out" / "results.h5").is_file()
    assert not (tmp_path / "o").exists()
