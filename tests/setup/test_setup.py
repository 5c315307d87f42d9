"""Setup and model XML: valid files load; every kind of mistake is reported with file:line."""
from __future__ import annotations

import math

import pytest
from minimal import write_minimal

from nmsctl.errors import SetupError
from nmsctl.setup.model_xml import model_to_xml, read_model
from nmsctl.setup.run_xml import read_run_setup


@pytest.fixture
def setup_dir(tmp_path):
    write_minimal(tmp_path)
    return tmp_path


def edit(path, old, new, count=1):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, count))


def line_of(path, needle):
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if needle in line:
            return i
    raise AssertionError(needle)


def test_valid_setup_loads(setup_dir):
    s = read_run_setup(setup_dir / "run.xml")
    assert s.tendon == "elastic" and s.activation == "exponential"
    assert s.model.mtu_names == ["flexor", "extensor"]
    assert s.results_dir == setup_dir / "out"
    m = s.model.mtu("flexor")
    assert m.pennation_angle == pytest.approx(math.radians(10))
    assert m.em_delay == 0.01 and m.max_contraction_velocity == 10.0
    assert s.trials[0].time_range == (0.1, 0.9)
    assert s.trials[0].excitations.mapping == {"extensor": [("ext", 1.0)]}
    assert s.model.spline_groups[0].coefficients.shape == (2, 5)


def test_results_dir_override(setup_dir, tmp_path):
    s = read_run_setup(setup_dir / "run.xml", results_dir=tmp_path / "elsewhere")
    assert s.results_dir == tmp_path / "elsewhere"


def test_misspelt_element_suggests_the_right_one(setup_dir):
    run = setup_dir / "run.xml"
    edit(run, "<tendon>elastic</tendon>", "<tendn>elastic</tendn>")
    with pytest.raises(SetupError) as e:
        read_run_setup(run)
    msg = str(e.value)
    assert f"run.xml:{line_of(run, '<tendn>')}" in msg and "did you mean 'tendon'" in msg


def test_bad_enumeration_value(setup_dir):
    run = setup_dir / "run.xml"
    edit(run, "<tendon>elastic</tendon>", "<tendon>elastc</tendon>")
    with pytest.raises(SetupError, match=r"run.xml:4: <tendon>: value 'elastc' is not allowed; did you mean 'elastic'"):
        read_run_setup(run)


def test_bad_number_in_model(setup_dir):
    model = setup_dir / "model.xml"
    edit(model, "<c1>-0.5</c1>", "<c1>-0.5x</c1>")
    with pytest.raises(SetupError) as e:
        read_run_setup(setup_dir / "run.xml")
    assert f"model.xml:{line_of(model, '-0.5x')}: <c1>: content '-0.5x' is not a number" in str(e.value)


def test_all_problems_reported_at_once(setup_dir):
    model = setup_dir / "model.xml"
    edit(model, "<c1>-0.5</c1>", "<c1>0.5</c1>")
    edit(model, "<c2>-0.3</c2>", "<c2>-1.5</c2>")
    edit(model, "<mtus>flexor extensor</mtus>", "<mtus>flexor extensr</mtus>")
    with pytest.raises(SetupError) as e:
        read_model(model)
    msg = str(e.value)
    assert msg.startswith("3 problems found:")
    assert "c1 = 0.5 is outside its admissible range (-1, 0)" in msg
    assert "c2 = -1.5 is outside" in msg
    assert "MTU 'extensr' is not in the MTU set; did you mean 'extensor'?" in msg


def test_missing_files_are_named_with_the_line(setup_dir):
    run = setup_dir / "run.xml"
    (setup_dir / "ik.mot").unlink()
    with pytest.raises(SetupError) as e:
        read_run_setup(run)
    assert f"run.xml:{line_of(run, 'ik.mot')}: <jointAngles>: joint-angle file 'ik.mot' not found" in str(e.value)


def test_missing_model_file(setup_dir):
    run = setup_dir / "run.xml"
    edit(run, "<model>model.xml</model>", "<model>nope.xml</model>")
    with pytest.raises(SetupError, match=r"run.xml:3: <model>: model file 'nope.xml' not found"):
        read_run_setup(run)


def test_shape_factor_range_depends_on_activation_model(setup_dir):
    run = setup_dir / "run.xml"
    edit(run, "<activation>exponential</activation>", "<activation>piecewise</activation>")
    with pytest.raises(SetupError) as e:
        read_run_setup(run)
    assert "shapeFactor = -1 is outside the range for piecewise activation" in str(e.value)
    assert "model.xml:" in str(e.value)


def test_dof_missing_from_kinematics(setup_dir):
    model = setup_dir / "model.xml"
    edit(model, '<grid dof="knee"', '<grid dof="hip"')
    with pytest.raises(SetupError) as e:
        read_model(model)
    assert "spans DOF 'knee' but its spline grid has only hip" in str(e.value)


def test_coefficient_count_checked(setup_dir):
    model = setup_dir / "model.xml"
    edit(model, 'nodes="3"', 'nodes="4"')
    with pytest.raises(SetupError, match=r"5 coefficients, but the grid 4 nodes needs 6 = 6"):
        read_model(model)


def test_unknown_dof_in_dofs_list(setup_dir):
    run = setup_dir / "run.xml"
    edit(run, "<activation>exponential</activation>", "<activation>exponential</activation><dofs>kne</dofs>")
    with pytest.raises(SetupError, match=r"DOF 'kne' is not in the model; did you mean 'knee'"):
        read_run_setup(run)


def test_mapping_to_unknown_mtu(setup_dir):
    run = setup_dir / "run.xml"
    edit(run, '<mtu name="extensor">', '<mtu name="extensr">')
    with pytest.raises(SetupError, match=r"MTU 'extensr' is not in the model; did you mean 'extensor'"):
        read_run_setup(run)


def test_not_well_formed(setup_dir):
    run = setup_dir / "run.xml"
    edit(run, "</tendon>", "</tendonx>")
    with pytest.raises(SetupError, match=r"run.xml:4: not well-formed XML"):
        read_run_setup(run)


@pytest.mark.parametrize("ends", ["\r", "\r\n", "mixed"])
def test_line_numbers_with_any_line_ends(setup_dir, ends):
    """Setups saved with classic-Mac CR-only (or mixed) line ends: libxml2 counts only LF, so every
    message said line 1; the XML end-of-line rule makes CR and CR LF line ends, and the lines are
    counted as such (values unchanged: a CR in text is read as LF by any XML parser anyway)."""
    run = setup_dir / "run.xml"
    lines = run.read_text().splitlines()
    if ends == "mixed":
        text = "\r\n".join(lines[:2]) + "\r\n" + "\r".join(lines[2:]) + "\r"
    else:
        text = ends.join(lines) + ends
    run.write_bytes(text.replace("<tendon>elastic</tendon>", "<tendon>elastc</tendon>").encode())
    with pytest.raises(SetupError, match=r"run.xml:4: <tendon>: value 'elastc' is not allowed"):
        read_run_setup(run)
    run.write_bytes(text.replace("</tendon>", "</tendonx>").encode())
    with pytest.raises(SetupError, match=r"run.xml:4: not well-formed XML"):
        read_run_setup(run)
    run.write_bytes(text.replace("<tendon>elastic</tendon>", "<tendon>elastic\xe9</tendon>").encode("latin-1"))
    with pytest.raises(SetupError, match=r"run.xml:4: byte b'\\xe9'"):
        read_run_setup(run)
    run.write_bytes(text.encode())
    assert read_run_setup(run).tendon == "elastic"


def test_entities_are_not_resolved(setup_dir, tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET")
    run = setup_dir / "run.xml"
    text = run.read_text().replace('<?xml version="1.0" encoding="UTF-8"?>',
                                   f'<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY x SYSTEM "file://{secret}">]>')
    run.write_text(text.replace("<description>", "<description>&x;") if "<description>" in text
                   else text.replace("<model>model.xml</model>", "<model>model.xml</model><description>&x;</description>"))
    try:
        s = read_run_setup(run)
    except SetupError as e:
        assert "SECRET" not in str(e)
    else:
        assert "SECRET" not in str(s)


def test_wrong_root(setup_dir):
    with pytest.raises(SetupError, match="this is a model file"):
        read_run_setup(setup_dir / "model.xml")


def test_model_round_trip(setup_dir, tmp_path):
    model = read_model(setup_dir / "model.xml")
    out = tmp_path / "copy.xml"
    out.write_bytes(model_to_xml(model, {"note": "round trip"}))
    again = read_model(out)
    assert again.mtus[0].pennation_angle == pytest.approx(model.mtus[0].pennation_angle, rel=1e-15)
    for a, b in zip(model.mtus, again.mtus):
        assert a.name == b.name and a.c1 == b.c1 and a.tendon_slack_length == b.tendon_slack_length
    assert (again.spline_groups[0].coefficients == model.spline_groups[0].coefficients).all()
    assert again.provenance["note"] == "round trip"


@pytest.mark.requires_data
def test_reads_ceinms_subjects():
    from conftest import shared_path

    m = read_model(shared_path("gait-ceinms-testdata", "config", "subject_calibrated.xml"))
    assert len(m.mtus) == 34 and m.dof_names == ["R_hip_aa", "R_hip_fe", "R_knee_fe", "R_ankle_fe"]
    assert m.mtu("addlong_r").pennation_angle == pytest.approx(math.radians(6))
    assert set(m.curves) == {"activeForceLength", "passiveForceLength", "forceVelocity", "tendonForceStrain"}
    rt = read_model(shared_path("gait-ceinms-rt", "subject_calibrated.xml"))
    assert len(rt.mtus) == 92 and rt.dof_names == ["ankle_angle_r", "knee_angle_r", "hip_flexion_r"]


@pytest.mark.requires_data
def test_ceinms_testdata_setup_loads(repo):
    from conftest import shared_path

    shared_path("gait-ceinms-testdata")
    s = read_run_setup(repo / "setups" / "ceinms_testdata_calibrated.xml")
    assert len(s.trials) == 5
    assert s.trials[0].excitations.mapping["gmin1_r"] == [("gmed_r", 0.5), ("gmax_r", 0.5)]


@pytest.mark.requires_data
def test_ceinms_subject_round_trip(tmp_path):
    """Calibrated CEINMS subjects are written back as CEINMS subjects; nothing is lost."""
    from conftest import shared_path

    from nmsctl.setup.model_xml import write_model_like_source

    m = read_model(shared_path("gait-ceinms-testdata", "config", "subject_calibrated.xml"))
    write_model_like_source(m, tmp_path / "out.xml", {"note": "round trip"})
    assert b"<subject>" in (tmp_path / "out.xml").read_bytes()
    again = read_model(tmp_path / "out.xml")
    assert again.source_format == "ceinms" and again.dof_names == m.dof_names
    for a, b in zip(m.mtus, again.mtus):
        assert a.name == b.name
        numbers = lambda mtu: {k: v for k, v in vars(mtu).items() if k not in ("line", "name")}  # noqa: E731
        assert numbers(a) == pytest.approx(numbers(b), rel=1e-12)
    for name, (x, y) in m.curves.items():
        assert (again.curves[name][0] == x).all() and (again.curves[name][1] == y).all()


def test_setup_readers_do_not_import_the_numerics_packages():
    """Setup readers share parameter definitions with the numerics through nmsctl.specs only."""
    import ast
    from pathlib import Path

    import nmsctl.setup

    # (model_xml builds the selected MTU curve set to validate its parameters: nmsctl.mtu is allowed)
    numerics = ("nmsctl.calibration", "nmsctl.decomposition", "nmsctl.simulate", "nmsctl.analysis", "nmsctl.closedloop")
    found = []
    for f in sorted(Path(nmsctl.setup.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text(), str(f))):  # function-level imports too
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            found += [f"{f.name}:{node.lineno}: {n}" for n in names if n.startswith(numerics)]
    assert found == []


def test_shared_specs_are_the_numerics_own():
    from nmsctl import specs
    from nmsctl.calibration import parameters
    from nmsctl.decomposition import DEFAULTS, Decomposer

    assert DEFAULTS is specs.DECOMPOSER_DEFAULTS and Decomposer().get_params() == specs.DECOMPOSER_DEFAULTS
    assert parameters.ParameterSpec is specs.ParameterSpec and parameters.CALIBRATABLE is specs.CALIBRATABLE
    assert parameters.ADMISSIBLE is specs.ADMISSIBLE


def test_shape_factor_range_message_shows_the_closed_upper_end(setup_dir):
    """Exponential activation takes A = 0 (-3 < A <= 0): the message printed the range as (-3, 0)."""
    model = setup_dir / "model.xml"
    text = model.read_text()
    assert "<shapeFactor>-1.0</shapeFactor>" in text
    model.write_text(text.replace("<shapeFactor>-1.0</shapeFactor>", "<shapeFactor>0.05</shapeFactor>", 1))
    with pytest.raises(SetupError) as e:
        read_run_setup(setup_dir / "run.xml")
    assert "shapeFactor = 0.05 is outside the range for exponential activation (-3, 0]" in str(e.value)


@pytest.mark.parametrize("codec", ["utf-16-le", "utf-16-be"])
def test_utf16_without_byte_order_mark_is_not_rewritten(tmp_path, codec):
    """UTF-16 without a byte-order mark (libxml2 tells it from the first bytes) is not
    ASCII-compatible: the CR/LF normalisation of the raw bytes turned every 0x0D byte into 0x0A,
    so U+010D read as U+010A, U+4E0D as U+4E0A, and each CR LF counted as two lines."""
    from nmsctl.safexml import parse_xml
    text = '<?xml version="1.0" encoding="UTF-16"?>\r\n<a>\r\n<b>Kova\u010d \u4e0d</b>\r\n<c>2</c>\r\n</a>\r\n'
    path = tmp_path / "x.xml"
    path.write_bytes(text.encode(codec))
    root = parse_xml(path).getroot()
    assert [(e.tag, e.text, e.sourceline) for e in root] == [("b", "Kova\u010d \u4e0d", 3), ("c", "2", 4)]
