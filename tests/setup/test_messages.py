"""Issue 21, item 14: messages that name the real file and line, the real time spans and setup
element names, with plain numbers.

- import-osim's parameter errors cited the deleted temporary file of the read-back check
  (``.m.xml.nmsctl-check-32281.xml:122``) instead of the .osim line;
- a shifted EMG, .anc or joint-angle file gave "covers 100-6 s" (the overlap of two files that
  do not overlap);
- a raw EMG record too short for its filters leaked ``np.float64(...)`` and the API argument
  ``normalise_to`` into the message.
Every exit-2 message of the fault suite is also checked for numpy reprs (tests/badinput.py
``error_text``).
"""
from __future__ import annotations

import numpy as np
import pytest
from badinput import edit, error_text, invoke, setup_in, write_emg, write_id, write_ik
from cases import MINI_OSIM as _MINI_OSIM
from click.testing import CliRunner

from nmsctl.cli.main import cli

LEAKS = ("np.float64(", "np.int64(", "np.float32(", "array(", "normalise_to", "nmsctl-check")


def _no_leak(out):
    for leak in LEAKS:
        assert leak not in out, (leak, out)


# ---- import-osim: the .osim line, not a temporary file ------------------------------------

@pytest.mark.parametrize("edit_osim, extra, needles", [
    (lambda s: s.replace("{force}", "1e+308"), [],
     ["mini.osim:37: <DeGrooteFregly2016Muscle name='m2'/max_isometric_force>: max_isometric_force = 1e+308 is "
      "outside its admissible range (0, 100000] N"]),
    (lambda s: s.replace("{force}", "500").replace("<optimal_fiber_length>0.08<", "<optimal_fiber_length>-0.08<"), [],
     ["mini.osim:29: <DeGrooteFregly2016Muscle name='m1'/optimal_fiber_length>: optimal_fiber_length = -0.08 is "
      "outside its admissible range (0, 1] m"]),
    (lambda s: s.replace("{force}", "1e+308").replace("<optimal_fiber_length>0.08<", "<optimal_fiber_length>-0.08<"),
     ["--c1", "0.5"],
     ["3 problems found", "<--c1>: --c1 = 0.5 is outside its admissible range (-1, 0)", "mini.osim:29:", "mini.osim:37:"]),
], ids=["max-force-1e308", "negative-fibre-length", "all-at-once-with-an-option"])
def test_import_osim_parameter_errors_name_the_osim_line(tmp_path, edit_osim, extra, needles):
    p = tmp_path / "mini.osim"
    p.write_text(edit_osim(_MINI_OSIM))
    r = CliRunner().invoke(cli, ["import-osim", str(p), "--dofs", "knee_q", "--no-kinematics", *extra,
                                 "-o", str(tmp_path / "m.xml")])
    out = error_text(r.exit_code, r.output, *needles)
    _no_leak(out)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["mini.osim"]


# ---- time spans of files that do not overlap ---------------------------------------------

def _shift_emg(d, offset):
    write_emg(d, np.arange(0, 1.0 + 1e-9, 0.001) + offset)


def _shift_ik(d, offset):
    write_ik(d, np.arange(0, 1.0 + 1e-9, 0.01) + offset)
    write_id(d, np.arange(0, 1.0 + 1e-9, 0.01) + offset)


def _anc_raw(d, offset):
    """Raw EMG in a Motion Analysis .anc file (ADC counts, 2000 Hz), starting at ``offset`` s."""
    rng = np.random.default_rng(3)
    head = ("File_Type:\tAnalog R/C ASCII\tGeneration#:\t2\n"
            "Trial_Name:\ttrial\tTrial#:\t3\tDuration(Sec.):\t1.000000\t#Channels:\t2\n"
            "BitDepth:\t16\tPreciseRate:\t2000.000000\n\n\n"
            "Name\tSOL\tTA\t\nRate\t2000\t2000\t\nRange\t2500\t2500\t\n")
    rows = [f"{offset + i / 2000:.6f}\t{int(a)}\t{int(b)}\t" for i, (a, b) in
            enumerate(rng.normal(0, 300, size=(2001, 2)))]
    (d / "emg.anc").write_text(head + "\n".join(rows) + "\n")
    edit(d / "run.xml", '<excitations file="emg.sto" type="envelope">', '<excitations file="emg.anc" type="raw">')
    edit(d / "run.xml", '<channel weight="1">ext</channel>', "<channel>SOL</channel>")
    edit(d / "run.xml", '<mtu name="extensor">', '<mtu name="flexor"><channel>TA</channel></mtu><mtu name="extensor">')


@pytest.mark.parametrize("mutate, needles", [
    (lambda d: _shift_emg(d, 100.0),
     ["run.xml:13: <timeRange>: start=0.1, end=0.9 s is outside the data of trial 't1': emg.sto covers 100-101 s and "
      "ik.mot 0-1 s, which do not overlap: put the files' time columns on one clock"]),
    (lambda d: _shift_ik(d, 100.0),
     ["<timeRange>: start=0.1, end=0.9 s is outside the data of trial 't1': emg.sto covers 0-1 s and ik.mot "
      "100-101 s, which do not overlap"]),
    (lambda d: _anc_raw(d, 100.0),
     ["<timeRange>: start=0.1, end=0.9 s is outside the data of trial 't1': emg.anc covers 100-101 s and ik.mot 0-1 s"]),
    (lambda d: _shift_emg(d, 0.5),
     ["<timeRange>: start=0.1, end=0.9 s is outside the data of trial 't1': emg.sto covers 0.5-1.5 s and ik.mot 0-1 s; "
      "choose a window within 0.5-1 s"]),
    (lambda d: (_shift_emg(d, 100.0), edit(d / "run.xml", '<timeRange start="0.1" end="0.9"/>', "")),
     ["emg.sto: <time>: trial 't1': fewer than 4 kinematic frames lie inside both the excitations and the kinematics "
      "(emg.sto covers 100-101 s and ik.mot 0-1 s, which do not overlap"]),
], ids=["emg-shifted", "ik-shifted", "anc-shifted", "emg-half-overlap", "emg-shifted-no-time-range"])
def test_time_windows_name_each_files_real_span(tmp_path, mutate, needles):
    run_xml = setup_in(tmp_path)
    mutate(tmp_path)
    for args in ([], ["--check"]):
        out = error_text(*invoke("run", run_xml, *args), *needles)
        assert "100-6" not in out and "–" not in out.split("covers")[1].split("s")[0]
        _no_leak(out)


# ---- raw EMG too short for its filters -------------------------------------------------------

@pytest.mark.parametrize("n", [12, 16, 30, 40])
def test_raw_emg_too_short_for_its_envelope_is_one_plain_message(tmp_path, n):
    run_xml = setup_in(tmp_path)
    rng = np.random.default_rng(0)
    t = np.arange(n) / 1000.0
    write_emg(tmp_path, t, rng.normal(size=n), rng.normal(size=n))
    edit(run_xml, 'type="envelope"', 'type="raw" bandLow="20" bandHigh="400"')
    write_ik(tmp_path, t, np.full(n, 30.0))
    write_id(tmp_path, t)
    edit(run_xml, '<timeRange start="0.1" end="0.9"/>', "")
    out = error_text(*invoke("run", run_xml, "--check"),
                     f"emg.sto: column 'time': raw EMG record of {n} samples spans {(n - 1) / 1000:.3g} s, too short "
                     "for an envelope low-passed at 6 Hz (lowPass of <excitations>, run.xml line 8), which needs at "
                     "least 0.167 s; give a longer record")
    _no_leak(out)


def test_plain_renders_numpy_values_as_a_user_reads_them():
    from nmsctl.check import plain

    assert plain(np.float64(0.5)) == "0.5" and plain(np.int64(3)) == "3"
    assert plain(np.array([1.0, 2.5])) == "[1.0, 2.5]" and plain(b"x") == "'x'" and plain("abc") == "'abc'"
    assert plain(float("nan")) == "nan"
