"""Input-reader faults found by a systematic hunt over the readers (setups, models, tables, HDF5).

Each case used to end in an internal error, a silently wrong value or a message without the file;
every input problem must be exit 2 with file:line and element, and nothing may be written.
"""
from __future__ import annotations

import numpy as np
import pytest
from badinput import edit, error_text, invoke, setup_in
from click.testing import CliRunner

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


LONG = "b" * 300  # longer than the 255 bytes a file name may have on common file systems


@pytest.mark.parametrize("old, new, needle", [
    ("<model>model.xml<", f"<model>{LONG}.xml<", "run.xml:3: <model>: model file 'bbbbbbbbbbbbbbbbbbbb..."),
    ('file="emg.sto"', f'file="{LONG}.sto"', "run.xml:8: <excitations>: excitation file 'bbbbbbbbbbbbbbbbbbbb..."),
    ('file="id.sto"', f'file="{LONG}/x.sto"', "run.xml:12: <jointMoments>: joint-moment file 'bbbbbbbbbbbbbbbbbbbb..."),
    ("<resultsDirectory>out<", f"<resultsDirectory>{LONG}<", "<resultsDirectory> "),
], ids=["model", "excitations", "moments-folder", "results-directory"])
def test_too_long_file_name_in_a_setup_is_exit_2(tmp_path, old, new, needle):
    run_xml = setup_in(tmp_path)
    edit(run_xml, old, new)
    out = error_text(*invoke("run", run_xml, "--check"), needle, "is 304 bytes long" if "304" in new else "bytes long",
                     "shorten it")
    assert LONG not in out  # the name is shortened in the message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["emg.sto", "id.sto", "ik.mot", "model.xml", "run.xml"]


def test_too_long_path_on_the_command_line_is_exit_2(tmp_path):
    run_xml = setup_in(tmp_path)
    error_text(*invoke("run", tmp_path / f"{LONG}.xml"), "bytes long", "shorten it")
    error_text(*invoke("run", run_xml, "-o", tmp_path / LONG), "bytes long", "shorten it")
    assert not any(p.name.startswith("bbb") for p in tmp_path.iterdir())


@pytest.mark.parametrize("content, needle", [
    (b"0.5\n1.5 # caf\xe9\n", "ev.txt:2: <--events>: byte b'\\xe9' at offset 13 is not valid UTF-8"),
    ("0.5\n1.5\n".encode("utf-16-le"), "ev.txt:1: <--events>: holds NUL bytes: UTF-16 without a byte-order mark"),
], ids=["latin1-comment", "utf16-without-byte-order-mark"])
def test_report_events_file_that_is_not_utf8_is_exit_2(tmp_path, content, needle):
    """An events file with a Latin-1 comment or saved as UTF-16 was an internal UnicodeDecodeError."""
    run_xml = setup_in(tmp_path)
    (tmp_path / "ev.txt").write_bytes(content)
    error_text(*invoke("report", run_xml, "--events", tmp_path / "ev.txt", "-o", tmp_path / "rep"), needle, "save it as")
    assert not (tmp_path / "rep").exists()


def test_report_events_file_with_a_byte_order_mark_reads(tmp_path):
    """A UTF-8 byte-order mark (Windows editors) is not part of the first time."""
    from nmsctl.cli.report import _read_events

    (tmp_path / "ev.txt").write_bytes(b"\xef\xbb\xbf0.5\r\n1.5\r\n")
    assert _read_events(tmp_path / "ev.txt") == [0.5, 1.5]
    # UTF-16 and UTF-32 with their byte-order mark are read, as .sto and CSV files are
    for codec in ("utf-16", "utf-32"):
        (tmp_path / "ev.txt").write_bytes("0.5\n1.5\n".encode(codec))
        assert _read_events(tmp_path / "ev.txt") == [0.5, 1.5]


def _hdemg(path, n_ch=4, **attrs):
    import h5py
    import numpy as np

    from nmsctl.io.emg import write_emg_hdf5

    write_emg_hdf5(path, np.random.default_rng(0).normal(size=(4096, n_ch)), 2048.0)
    with h5py.File(path, "a") as f:
        for k, v in attrs.items():
            f["emg"].attrs[k] = v
    return path


def _h5_cases():
    import h5py
    import numpy as np

    s = h5py.string_dtype()
    return [
        ("layout-empty", {"grid_layout": np.zeros((0, 0), dtype=np.int64)}, "attribute grid_layout",
         "grid_layout is empty"),
        ("layout-text", {"grid_layout": np.array([["a", "b"], ["c", "d"]], dtype=s)}, "attribute grid_layout",
         "grid_layout must hold whole channel indices"),
        ("layout-fractional", {"grid_layout": np.array([[0.5, 1], [2, 3]])}, "attribute grid_layout",
         "grid_layout must hold whole channel indices"),
        ("ied-text", {"grid_layout": np.array([[0, 1], [2, 3]]), "ied_mm": "8 mm"}, "attribute ied_mm",
         "ied_mm '8 mm' is not a number"),
        ("ied-empty", {"grid_layout": np.array([[0, 1], [2, 3]]), "ied_mm": np.zeros(0)}, "attribute ied_mm",
         "ied_mm must be one number, got 0 values"),
        ("fs-complex", {"fs": 2048 + 1j}, "attribute fs", "sampling rate (2048+1j) is not a real number"),
    ]


@pytest.mark.parametrize("case", range(6), ids=["layout-empty", "layout-text", "layout-fractional", "ied-text",
                                                 "ied-empty", "fs-complex"])
def test_hdemg_attribute_of_wrong_type_or_shape_is_a_data_file_error(tmp_path, case):
    """An empty or text grid_layout and a text or empty ied_mm were internal ValueError/IndexError;
    a fractional grid_layout was truncated and a complex fs lost its imaginary part silently."""
    from nmsctl.errors import DataFileError
    from nmsctl.io.emg import read_emg

    _, attrs, element, needle = _h5_cases()[case]
    path = _hdemg(tmp_path / "rec.h5", **attrs)
    with pytest.raises(DataFileError) as e:
        read_emg(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: '/emg' {element}: "), msg
    assert needle in msg, msg


@pytest.mark.parametrize("how", ["dangling-soft-link", "missing-external-file", "complex", "text-aux"])
def test_hdemg_dataset_that_cannot_be_used_is_a_data_file_error(tmp_path, how):
    """/emg as a dangling link was an internal KeyError, complex /emg was accepted, a text aux
    dataset was an internal ValueError (other unusable aux datasets are skipped)."""
    import h5py
    import numpy as np

    from nmsctl.errors import DataFileError
    from nmsctl.io.emg import read_emg

    path = _hdemg(tmp_path / "rec.h5")
    with h5py.File(path, "a") as f:
        if how == "text-aux":
            f.create_dataset("aux/label", data=np.array(["a"] * 4096, dtype=h5py.string_dtype()))
        else:
            data = f["emg"][()]
            del f["emg"]
            if how == "complex":
                f.create_dataset("emg", data=data.astype(complex)).attrs["fs"] = 2048.0
            else:
                f["emg"] = h5py.SoftLink("/nothing") if how == "dangling-soft-link" else \
                    h5py.ExternalLink(str(tmp_path / "gone.h5"), "/emg")
    if how == "text-aux":
        assert "label" not in read_emg(path).aux
        return
    with pytest.raises(DataFileError) as e:
        read_emg(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: '/emg': "), msg
    assert ("complex" in msg) if how == "complex" else ("a link that cannot be opened" in msg), msg


def _decomposition_file(path, **edits):
    """A small decomposition.h5 in `nmsctl decompose`'s layout (grids a and b, 4 units each), with
    ``edits`` applied to grid a: attribute names set attributes, dataset names replace datasets
    (None deletes)."""
    import h5py
    import numpy as np

    fs, n = 2048.0, 20480
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "nmsctl decomposition 1"
        for name in "ab":
            units = [np.sort(rng.choice(n, 80, replace=False)) for _ in range(4)]
            g = f.create_group(name)
            g.attrs.update({"muscle": f"muscle_{name}", "fs": fs, "n_samples": n, "start_sample": 0,
                            "source_file": ""})
            g["discharge_unit"] = np.concatenate([np.full(len(u), k) for k, u in enumerate(units)])
            g["discharge_sample"] = np.concatenate(units)
            g["n_discharges"] = np.array([len(u) for u in units])
        g = f["a"]
        for key, value in edits.items():
            if key in g:
                del g[key]
                if value is not None:
                    g[key] = value
            elif value is None:
                del g.attrs[key]
            else:
                g.attrs[key] = value
    return path


def _decomposition_cases():
    import numpy as np

    return {
        "fs-text": ({"fs": "fast"}, "'/a' attribute fs: fs 'fast' is not a number"),
        "fs-nan": ({"fs": np.nan}, "'/a' attribute fs: fs = nan must be a positive number of Hz"),
        "fs-zero": ({"fs": 0.0}, "'/a' attribute fs: fs = 0 must be a positive number of Hz"),
        "fs-two-values": ({"fs": np.array([1.0, 2.0])}, "'/a' attribute fs: fs must be one number, got 2 values"),
        "fs-missing": ({"fs": None}, "'/a' attribute fs: missing"),
        "n-samples-text": ({"n_samples": "x"}, "'/a' attribute n_samples: n_samples 'x' is not a number"),
        "n-samples-negative": ({"n_samples": -5}, "'/a' attribute n_samples: n_samples = -5 must be a whole number >= 1"),
        "n-samples-fractional": ({"n_samples": 10.5}, "n_samples = 10.5 must be a whole number >= 1"),
        "n-samples-days": ({"n_samples": 10 ** 12},
                           "'/a' attribute n_samples: n_samples = 1000000000000 at fs = 2048 Hz is 1.36e+05 h of recording"),
        "start-sample-negative": ({"start_sample": -100}, "start_sample = -100 must be a whole number >= 0"),
        "parameters-not-json": ({"parameters": "{not json"}, "'/a' attribute parameters: not a JSON object"),
        "parameters-list": ({"parameters": "[1, 2]"}, "'/a' attribute parameters: not a JSON object"),
        "ied-text": ({"ied_mm": "x"}, "'/a' attribute ied_mm: ied_mm 'x' is not a number"),
        "unit-negative": ({"discharge_unit": np.full(320, -1)}, "'/a/discharge_unit': unit index -1"),
        "unit-fractional": ({"discharge_unit": np.linspace(0, 3, 320)}, "'/a/discharge_unit': must hold whole numbers"),
        "unit-huge": ({"discharge_unit": np.full(320, 10 ** 12), "n_discharges": None},
                      "'/a/discharge_unit': unit index 1000000000000 but only 320 discharges"),
        "unit-short": ({"discharge_unit": np.zeros(10, int)},
                       "'/a/discharge_unit': 10 values but /a/discharge_sample has 320"),
        "sample-text": ({"discharge_sample": np.array(["a"] * 320, dtype=object).astype("S1")},
                        "'/a/discharge_sample': must hold whole numbers"),
        "sample-nan": ({"discharge_sample": np.full(320, np.nan)}, "'/a/discharge_sample': must hold whole numbers"),
        "sample-2d": ({"discharge_sample": np.zeros((320, 2), int)}, "'/a/discharge_sample': must be 1-D"),
        "sample-beyond-record": ({"discharge_sample": np.arange(320) * 10 ** 6},
                                 "'/a/discharge_sample': 319 discharges outside the record (samples 0..20479, "),
        "sample-negative": ({"discharge_sample": -np.arange(320)}, "319 discharges outside the record"),
        "counts-disagree": ({"n_discharges": np.array([1, 2])},
                            "'/a/n_discharges': unit index 3 in /a/discharge_unit but n_discharges has 2 units"),
        "counts-scalar": ({"n_discharges": 5}, "'/a/n_discharges': must be 1-D"),
    }


@pytest.mark.parametrize("case", list(range(24)), ids=lambda i: list(_decomposition_cases())[i])
def test_decomposition_file_with_bad_values_is_exit_2(tmp_path, case):
    """decomposition.h5 values of the wrong type, shape or range were internal errors
    (ValueError, TypeError, IndexError, JSONDecodeError) or silently used (discharges outside the
    record, negative or fractional unit indices, a unit index of 10^12 allocating 10^12 units)."""
    edits, needle = list(_decomposition_cases().values())[case]
    (tmp_path / "dec").mkdir()
    _decomposition_file(tmp_path / "dec" / "decomposition.h5", **edits)
    out = error_text(*invoke("analyze", "synergies", tmp_path / "dec", "-o", tmp_path / "syn"),
                     str(tmp_path / "dec" / "decomposition.h5"), needle)
    assert not (tmp_path / "syn").exists(), out


def test_decomposition_file_reports_every_problem_at_once(tmp_path):
    import numpy as np

    (tmp_path / "dec").mkdir()
    _decomposition_file(tmp_path / "dec" / "decomposition.h5", fs="fast", start_sample=-1,
                        discharge_unit=np.full(320, -1))
    out = error_text(*invoke("analyze", "synergies", tmp_path / "dec", "-o", tmp_path / "syn"), "3 problems found:",
                     "attribute fs", "attribute start_sample", "/a/discharge_unit")
    assert not (tmp_path / "syn").exists(), out


def test_decomposition_file_as_written_reads(tmp_path):
    from nmsctl.io.analysis_io import read_decomposition_dir

    sets = read_decomposition_dir(_decomposition_file(tmp_path / "decomposition.h5"))
    assert [s.name for s in sets] == ["a", "b"] and all(len(s.discharges) == 4 for s in sets)
    assert all(len(d) == 80 for s in sets for d in s.discharges)


@pytest.mark.parametrize("old, new, needle", [
    ("<mtus>flexor extensor</mtus>", "<mtus>flexor extensor flexor</mtus>",
     "model.xml:30: <dof name='knee'>: MTU 'flexor' listed twice; list each MTU once"),
    ("<damping>0.1</damping>", "<damping>0.1</damping><damping>0.5</damping>",
     "model.xml:5: <damping>: given twice in <defaults> (first at line 5); keep one"),
    ("<damping>0.1</damping>", '<damping>0.1</damping><curve name="tendonForceStrain"><x>0 0.1 0.2</x><y>0 0.5 1</y>'
     '</curve><curve name="tendonForceStrain"><x>0 0.1 0.2</x><y>0 0.6 1</y></curve>',
     "model.xml:5: <curve name='tendonForceStrain'>: given twice in <defaults> (first at line 5); keep one"),
], ids=["mtu-twice-in-a-dof", "default-twice", "curve-twice"])
def test_model_element_given_twice_is_exit_2(tmp_path, old, new, needle):
    """An MTU listed twice in a DOF's <mtus> (its moment counted twice), a default or a curve given
    twice in <defaults> (one silently won) were accepted."""
    run_xml = setup_in(tmp_path)
    edit(tmp_path / "model.xml", old, new)
    error_text(*invoke("run", run_xml, "--check"), needle)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("labels, needle", [
    ("time,ch1,ch1", "rec.csv:1: column 3 'ch1': duplicate column label (same as column 2); rename one of them"),
    ("time,time,ch2", "rec.csv:1: column 2 'time': a second time column (the first is column 1); keep one time column"),
    ("time,,ch2", "rec.csv:1: column 2: empty column label; name the column or remove the extra separator"),
], ids=["duplicate-channel", "two-time-columns", "empty-label"])
def test_csv_emg_header_with_duplicate_or_empty_labels_is_an_error(tmp_path, labels, needle):
    """A CSV EMG header with a channel named twice, a second time column (read as an EMG channel)
    or an empty label was accepted."""
    import numpy as np

    from nmsctl.errors import DataFileError
    from nmsctl.io.emg import read_emg

    t = np.arange(0, 2, 1 / 2048)
    path = tmp_path / "rec.csv"
    path.write_text(labels + "\n" + "\n".join(f"{x!r},{np.sin(x)!r},{np.cos(x)!r}" for x in t) + "\n")
    with pytest.raises(DataFileError) as e:
        read_emg(path)
    assert needle in str(e.value), str(e.value)


@pytest.mark.parametrize("extra, needle", [
    ("<channels>1-99999999999999999999</channels>",
     "d.xml:3: <channels>: '1-99999999999999999999': channel numbers go up to 4096"),
    ("<channels>1-2000000000</channels>", "d.xml:3: <channels>: '1-2000000000': channel numbers go up to 4096"),
    ("<channels>1 2 2 3</channels>", "d.xml:3: <channels>: channel 2 listed twice; list each channel once"),
    ("<badChannels>5 1-8</badChannels>", "d.xml:3: <badChannels>: channel 5 listed twice"),
    ('<layout rows="100000" columns="100000" ied="8"/>',
     "d.xml:3: <layout>: rows x columns = 10000000000 electrodes; a grid has at most 4096"),
], ids=["channel-number-overflow", "channel-range-of-2e9", "channel-twice", "bad-channel-twice", "huge-layout"])
def test_decomposition_channel_lists_and_layouts_are_bounded(tmp_path, extra, needle):
    """A channel range to 1e20 was an internal OverflowError, one to 2e9 built a list of 2e9
    channels (memory, minutes), a 1e5 x 1e5 layout a MemoryError; a channel listed twice was used
    twice (the same signal twice in the decomposition)."""
    from nmsctl.errors import SetupError
    from nmsctl.setup.decompose_xml import read_decompose_setup

    (tmp_path / "rec.h5").write_bytes(b"")
    p = tmp_path / "d.xml"
    p.write_text('<?xml version="1.0"?>\n<nmsctlDecompose version="1">\n  <grid name="ta"><file format="hdf5">'
                 f"rec.h5</file>{extra}</grid>\n</nmsctlDecompose>\n")
    with pytest.raises(SetupError) as e:
        read_decompose_setup(p)
    assert needle in str(e.value), str(e.value)


@pytest.mark.parametrize("kwargs, needle", [
    ({"node_spacing": 1e-11}, "gives 200000000001 B-spline nodes over the range of 'knee_q' (-114.592..0 degrees); at most 1000"),
    ({"ranges": {"knee_q": (0.0, 1e300)}}, "range of 'knee_q': max 5.7e+301 degrees is beyond 360 degrees"),
    ({"ranges": {"knee_q": (-1e10, 0.0)}}, "range of 'knee_q': min -5.7e+11 degrees is beyond 360 degrees"),
], ids=["node-spacing-6e-10-deg", "range-to-1e300", "range-from-minus-1e10"])
def test_import_osim_grids_are_bounded(tmp_path, kwargs, needle):
    """--node-spacing 1e-9 was a MemoryError (2.6e11 nodes), --range ...=0:1e300 an internal
    'Maximum allowed size exceeded'."""
    from cases import MINI_OSIM as _MINI_OSIM
    from cases import FakePaths

    from nmsctl.errors import NmsctlError
    from nmsctl.importers import import_osim

    p = tmp_path / "mini.osim"
    p.write_text(_MINI_OSIM.format(force="500"))
    with pytest.raises(NmsctlError) as e:
        import_osim(p, ["knee_q"], paths=FakePaths(["knee_q", "hip_q"]), **kwargs)
    assert needle in str(e.value), str(e.value)


@pytest.mark.parametrize("seed", ["-1", "99999999999999999999999"])
def test_seed_outside_what_the_results_can_store_is_a_usage_error(tmp_path, seed):
    """--seed 1e23 simulated the whole recording, then failed writing it (internal TypeError: an
    HDF5 attribute cannot hold it); --seed -1 failed in numpy with a message naming no option."""
    code, out = invoke("simulate", "hdemg", "--duration", 5, "--ramp", 0.5, "--units", 3, "--seed", seed,
                       "-o", tmp_path / "x.h5")
    assert code == 2, out
    assert "Invalid value for '--seed'" in out and "Traceback" not in out, out
    assert list(tmp_path.iterdir()) == []


MAPPING = """<?xml version="1.0" encoding="UTF-8"?>
<emgGenerator>
  <mapping>
    <emg id="extensor" operation="weightedSum">
      <input weight="{w1}">ext</input>
    </emg>
    <emg id="flexor" operation="weightedSum">{tokens}</emg>
    {extra}
  </mapping>
</emgGenerator>
"""


def _mapping_setup(tmp_path, w1="1", tokens="flexor*0.5", extra=""):
    run_xml = setup_in(tmp_path)
    (tmp_path / "map.xml").write_text(MAPPING.format(w1=w1, tokens=tokens, extra=extra))
    edit(run_xml, '<mtu name="extensor"><channel weight="1">ext</channel></mtu>', '<mapping file="map.xml"/>')
    return run_xml


def test_excitation_mapping_file_reads(tmp_path):
    code, out = invoke("run", _mapping_setup(tmp_path), "--check")
    assert code == 0, out


def test_excitation_mapping_file_problems_are_exit_2_all_at_once(tmp_path):
    """A weight 'abc' or a token 'ch*x' in a CEINMS excitation generator was an internal
    ValueError; NaN or negative weights, an <emg> without id and an MTU mapped twice were used."""
    run_xml = _mapping_setup(tmp_path, w1="abc", tokens="flexor*x flexor*NaN flexor*-2",
                             extra='<emg operation="assign">ext</emg><emg id="extensor" operation="assign">ext</emg>')
    out = error_text(*invoke("run", run_xml, "--check"), "7 problems found:",
                     "map.xml:5: <input>: weight 'abc' is not a number",
                     "map.xml:7: <emg id='flexor'>: channel 'flexor' listed 3 times; list each channel once",
                     "map.xml:7: <emg>: in 'flexor*x', the weight 'x' is not a number",
                     "map.xml:7: <emg>: in 'flexor*NaN', the weight is 'NaN'; give a finite number",
                     "map.xml:7: <emg>: in 'flexor*-2', the weight = -2 is outside [0, inf)",
                     "map.xml:8: <emg>: attribute 'id' is required (the MTU); add id=\"...\"",
                     "map.xml:8: <emg id='extensor'>: MTU 'extensor' is mapped twice (also line 4); keep one")
    assert not (tmp_path / "out").exists(), out


@pytest.mark.parametrize("exc", [RuntimeError("no compiled object yet for <Library '_evaluate_range'>"),
                                 OSError("bad file descriptor")], ids=["runtime-error", "os-error"])
def test_error_caused_by_a_termination_signal_is_reported_as_the_signal(exc):
    """SIGTERM landing inside numba's compiler left it half-done: the command then failed with
    'internal error: RuntimeError: no compiled object yet ...' and exit 1 (seen under load in
    test_signal_during_kernel_compilation_ends_with_one_line); once a signal was received, an
    error is its consequence: the one line about the signal, exit 128 + signal."""
    import signal

    import click

    from nmsctl import interrupts
    from nmsctl.cli.common import error_boundary

    @click.command()
    @error_boundary
    def cmd():
        interrupts.reset()
        interrupts._received.append(int(signal.SIGTERM))
        raise exc

    try:
        r = CliRunner().invoke(cmd, [])
    finally:
        interrupts.reset()
    assert r.exit_code == 143, r.output
    assert r.output.strip() == "nmsctl: terminated (SIGTERM); no partial results were written", r.output


@pytest.mark.parametrize("file, root, version, needle", [
    ("run.xml", "nmsctlRun", "2", "run.xml:2: <nmsctlRun version>: format version 2 is newer than this nmsctl reads (1)"),
    ("run.xml", "nmsctlRun", "x", "run.xml:2: <nmsctlRun version>: 'x' is not a format version"),
    ("model.xml", "nmsctlModel", "99", "model.xml:2: <nmsctlModel version>: format version 99 is newer"),
    ("model.xml", "nmsctlModel", "-1", "<nmsctlModel version>: '-1' is not a format version"),
    ("model.xml", "nmsctlModel", "nan", "<nmsctlModel version>: 'nan' is not a format version"),
    ("run.xml", "nmsctlRun", "inf", "<nmsctlRun version>: 'inf' is not a format version"),
    ("run.xml", "nmsctlRun", "1e400", "<nmsctlRun version>: '1e400' is not a format version"),
    ("run.xml", "nmsctlRun", "", "<nmsctlRun version>: '' is not a format version"),
])
def test_a_setup_or_model_of_another_format_version_is_exit_2(tmp_path, file, root, version, needle):
    """The root's version was never read: a file written for a newer nmsctl (whose elements may
    mean something else) or a typo were read as version 1 without a word."""
    run_xml = setup_in(tmp_path)
    text = (tmp_path / file).read_text()
    old = next(line for line in text.splitlines() if line.startswith(f"<{root}"))
    assert 'version="1"' in old
    edit(tmp_path / file, old, old.replace('version="1"', f'version="{version}"'))
    error_text(*invoke("run", run_xml, "--check"), needle)


@pytest.mark.parametrize("version", ['version="1.0"', 'version=" 1 "', ""])
def test_format_version_1_or_none_reads(tmp_path, version):
    run_xml = setup_in(tmp_path)
    edit(run_xml, 'version="1"', version)
    edit(tmp_path / "model.xml", 'version="1"', version)
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out


def test_report_events_outside_the_trial_are_said(tmp_path):
    """--events in milliseconds (or of another recording) fell outside every trial: the page said
    'ignored', the terminal nothing; now a warning with the counts and the times' span."""
    run_xml = setup_in(tmp_path)
    code, out = invoke("run", run_xml)
    assert code == 0, out
    (tmp_path / "ev.txt").write_text("100\n400\n700\n")
    code, out = invoke("report", run_xml, "--events", tmp_path / "ev.txt", "-o", tmp_path / "rep")
    assert code == 0, out
    assert "warning: --events: 0 of the 3 cycle start times fall inside trial t1 of run out" in out
    assert "the times run 100-700" in out and "in seconds" in out
    (tmp_path / "ev.txt").write_text("0.1\n0.4\n0.7\n")
    code, out = invoke("report", run_xml, "--events", tmp_path / "ev.txt", "-o", tmp_path / "rep2")
    assert code == 0 and "--events:" not in out, out


@pytest.mark.parametrize("old, new, needle", [
    ("<model>model.xml<", "<model>models<", "run.xml:3: <model>: model file 'models' is a folder, not a file"),
    ('file="emg.sto"', 'file="models"', "run.xml:8: <excitations>: excitation file 'models' is a folder, not a file"),
    ('file="id.sto"', 'file="/dev/null"', "<jointMoments>: joint-moment file '/dev/null' is not a regular file"),
], ids=["model-folder", "excitations-folder", "moments-device"])
def test_a_folder_or_device_named_as_a_file_is_said_so(tmp_path, old, new, needle):
    """A folder or /dev/null named as an input file was reported 'not found', which it is not."""
    run_xml = setup_in(tmp_path)
    (tmp_path / "models").mkdir()
    edit(run_xml, old, new)
    error_text(*invoke("run", run_xml, "--check"), needle)


@pytest.mark.parametrize("encode", [lambda t: t.encode("utf-16"), lambda t: t.encode("utf-16-be").join([b"\xfe\xff", b""]),
                                    lambda t: t.replace("\n", "\r").encode()],
                         ids=["utf16-le", "utf16-be", "cr-line-ends"])
def test_sto_saved_as_utf16_or_with_cr_line_ends_reads(tmp_path, encode):
    """A .sto saved as UTF-16 or with classic-Mac CR line ends was 'unrecognised table'; the same
    table now, line numbers as in the file."""
    from nmsctl.io.sto import read_table

    text = "emg\nversion=1\nnRows=3\nnColumns=2\ninDegrees=no\nendheader\ntime\ta\n0\t1\n0.1\t2\n0.2\t3\n"
    (tmp_path / "plain.sto").write_text(text)
    (tmp_path / "x.sto").write_bytes(encode(text))
    a, b = read_table(tmp_path / "plain.sto"), read_table(tmp_path / "x.sto")
    assert a.labels == b.labels and (a.data == b.data).all() and (a.time == b.time).all()
    (tmp_path / "bad.sto").write_bytes(encode(text.replace("0.1\t2", "0.1\tzz")))
    from nmsctl.errors import DataFileError

    with pytest.raises(DataFileError, match=r"bad.sto:9"):
        read_table(tmp_path / "bad.sto")


def test_help_of_an_unbounded_float_option_has_no_none():
    """--node-spacing's help read '[default: 5.0; x<=None]'."""
    code, out = invoke("import-osim", "--help")
    assert code == 0 and "None" not in out and "[default: 5.0; finite]" in out, out


def test_a_channel_listed_twice_for_one_mtu_is_exit_2(tmp_path):
    """<mtu name="extensor"><channel>ext</channel><channel>ext</channel></mtu> counted the channel
    twice without a word."""
    run_xml = setup_in(tmp_path)
    edit(run_xml, '<channel weight="1">ext</channel>', '<channel weight="1">ext</channel><channel>ext</channel>')
    error_text(*invoke("run", run_xml, "--check"), "<channel>: channel 'ext' is listed twice for MTU 'extensor'",
               "list it once")


def test_simulate_muscle_name_is_checked_before_it_is_stored(tmp_path):
    """--muscle ../x was stored in the file (later used to name folders and files)."""
    error_text(*invoke("simulate", "hdemg", "--muscle", "../x", "--duration", "2", "-o", tmp_path / "s.h5"),
               "<--muscle>: muscle name '../x' contains a path separator")
    assert list(tmp_path.iterdir()) == []


def test_memory_exhausted_is_one_line_and_exit_3():
    """A MemoryError (a recording or grid too large for this machine) was an 'internal error'."""
    import click

    from nmsctl.cli.common import error_boundary

    @click.command()
    @error_boundary
    def big():
        raise MemoryError()

    r = CliRunner().invoke(big, [])
    assert r.exit_code == 3, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("nmsctl: error: not enough memory for this work")
    assert "no partial results were written" in lines[0] and "internal error" not in r.output


@pytest.mark.parametrize("content, needle", [
    (b"time,a,b\n0,1,2\n", "x.csv:2: column 'time': only one row of samples"),
    (b"time,a,b\n0,1,2\n0.001,2,3 # caf\xe9\n", "x.csv:3: byte b'\\xe9' at offset 30 is not valid UTF-8"),
], ids=["one-row", "latin1"])
def test_csv_emg_messages_say_what_is_wrong(tmp_path, content, needle):
    """A one-row CSV said 'time must increase'; a non-UTF-8 one 'not a text file' with no line."""
    from nmsctl.errors import DataFileError
    from nmsctl.io.emg import read_emg

    (tmp_path / "x.csv").write_bytes(content)
    with pytest.raises(DataFileError) as e:
        read_emg(tmp_path / "x.csv")
    assert needle in str(e.value), str(e.value)


@pytest.mark.parametrize("codec", ["utf-32", "utf-32-be-bom", "utf-16"])
def test_sto_and_csv_emg_with_a_utf16_or_utf32_byte_order_mark_read(tmp_path, codec):
    """A UTF-32 .sto was misread as UTF-16 ('unrecognised table') and a UTF-16 CSV EMG refused,
    while a UTF-16 .sto was read: every text reader now takes a UTF-16/32 byte-order mark."""
    from nmsctl.io.emg import read_emg
    from nmsctl.io.sto import read_table

    def enc(text):
        return b"\x00\x00\xfe\xff" + text.encode("utf-32-be") if codec == "utf-32-be-bom" else text.encode(codec)

    sto = "emg\nversion=1\nnRows=3\nnColumns=2\ninDegrees=no\nendheader\ntime\ta\n0\t1\n0.1\t2\n0.2\t3\n"
    (tmp_path / "plain.sto").write_text(sto)
    (tmp_path / "x.sto").write_bytes(enc(sto))
    a, b = read_table(tmp_path / "plain.sto"), read_table(tmp_path / "x.sto")
    assert a.labels == b.labels and (a.data == b.data).all()
    t = np.arange(2048) / 2048.0
    csv = "time,c1,c2\n" + "".join(f"{float(x)!r},{float(np.sin(40 * x))!r},{float(np.cos(40 * x))!r}\n" for x in t)
    (tmp_path / "plain.csv").write_text(csv)
    (tmp_path / "x.csv").write_bytes(enc(csv))
    a, b = read_emg(tmp_path / "plain.csv"), read_emg(tmp_path / "x.csv")
    assert a.fs == b.fs and np.array_equal(a.emg, b.emg)


def test_decomposition_file_with_a_damaged_rate_cannot_describe_a_huge_record(tmp_path):
    """The 24 h bound is n_samples / fs: a damaged fs of 1e9 Hz let n_samples = 10^12 through (an
    array of 10^12 samples in the analyses). A rate above MAX_EMG_RATE_HZ, which `nmsctl decompose`
    refuses too, is exit 2 naming fs."""
    from nmsctl.check import MAX_EMG_RATE_HZ, check_emg_record
    from nmsctl.errors import InputError

    (tmp_path / "dec").mkdir()
    _decomposition_file(tmp_path / "dec" / "decomposition.h5", fs=1e9, n_samples=10 ** 12)
    error_text(*invoke("analyze", "synergies", tmp_path / "dec", "-o", tmp_path / "syn"),
               str(tmp_path / "dec" / "decomposition.h5"), "'/a' attribute fs: fs = 1e+09 Hz is above")
    assert not (tmp_path / "syn").exists()
    with pytest.raises(InputError, match="above"):
        check_emg_record(10 ** 10, 64, 2 * MAX_EMG_RATE_HZ)
    check_emg_record(10 ** 6, 64, MAX_EMG_RATE_HZ)
