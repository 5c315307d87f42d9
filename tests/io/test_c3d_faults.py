"""C3D files damaged or odd in ways a lab meets: every one a clear exit-2 problem, never a crash.

ezc3d (C++) reads the parameter section by following each record's offset to the next; on a cut
or corrupted section it can crash the process (segmentation fault) or never return. The damaged
files are therefore read in a child process here, so that a crash fails the test instead of
killing pytest.
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from c3d_files import write_c3d

_CHILD = textwrap.dedent("""
    import json, sys
    from nmsctl.errors import DataFileError
    from nmsctl.io.c3d import read_c3d_analogs, read_c3d_events
    out = open(sys.argv[2], "w")
    for path in open(sys.argv[1]).read().split():
        out.write(path + " ")
        out.flush()
        try:
            read_c3d_analogs(path)
            read_c3d_events(path)
            out.write("ok\\n")
        except DataFileError as e:
            out.write("error " + json.dumps(str(e)) + "\\n")
        out.flush()
""")


def _read_in_child(tmp_path, files, timeout=120):
    """``{file: "ok" | "error <message>"}``; fails naming the file on which the child crashed or hung."""
    listing = tmp_path / "files.txt"
    listing.write_text("\n".join(str(f) for f in files))
    log = tmp_path / "log.txt"
    try:
        r = subprocess.run([sys.executable, "-c", _CHILD, str(listing), str(log)], capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        r = None
    lines = log.read_text().splitlines() if log.exists() else []
    done = dict(line.split(" ", 1) for line in lines if " " in line.strip())
    if r is None or r.returncode != 0:
        last = lines[-1].split(" ")[0] if lines else "?"
        pytest.fail(f"the reader {'hung' if r is None else f'died (exit {r.returncode})'} on {last}, after "
                    f"{len(done)} of {len(files)} files; stderr: {'' if r is None else r.stderr[-500:]}")
    return done


@pytest.fixture
def base(tmp_path, rng):
    return write_c3d(tmp_path / "base.c3d", rng.integers(-100, 100, size=(2, 100)), ["a", "b"],
                     events=[("Right", "Foot Strike", 0.2)])


def test_parameter_section_cut_anywhere_is_an_error_not_a_crash(tmp_path, base):
    data = base.read_bytes()
    files = []
    for cut in range(512, 1024, 3):  # the parameter section of this file is its second block
        f = tmp_path / f"cut{cut}.c3d"
        f.write_bytes(data[:cut])
        files.append(f)
    done = _read_in_child(tmp_path, files)
    for f in files:
        assert done[str(f)].startswith("error "), (f.name, done[str(f)])
        msg = json.loads(done[str(f)][6:])
        assert str(f) in msg and "Traceback" not in msg


def test_parameter_bytes_corrupted_are_an_error_or_read(tmp_path, base):
    """Every byte of the parameter section set to 0x00, 0x7F, 0x80 and 0xFF in turn."""
    data = base.read_bytes()
    files = []
    for pos in range(512, 1024):
        for value in (0x00, 0x7F, 0x80, 0xFF):
            if data[pos] == value:
                continue
            b = bytearray(data)
            b[pos] = value
            f = tmp_path / f"b{pos}_{value}.c3d"
            f.write_bytes(bytes(b))
            files.append(f)
    done = _read_in_child(tmp_path, files, timeout=300)
    assert len(done) == len(files)


ODD = {
    # ezc3d crashes on these (segmentation fault) when it reads the analog data
    "scale-missing": (dict(omit=["ANALOG:SCALE"]), "<ANALOG:SCALE>: has 0 values for 2 analog channels"),
    "offset-missing": (dict(omit=["ANALOG:OFFSET"]), "<ANALOG:OFFSET>: has 0 values for 2 analog channels"),
    # ezc3d matches parameter names exactly: "OFFsET" is another parameter
    "offset-lower-case": (dict(omit=["ANALOG:OFFSET"], extra={"ANALOG:OFFsET": ("int", np.array([0, 0]))}),
                          "<ANALOG:OFFSET>: has 0 values for 2 analog channels"),
    "used-negative": (dict(extra={"ANALOG:USED": ("int", -3)}), "<ANALOG:USED>: is -3, not a number of channels"),
    # the frames are laid out by POINT:USED: a count that disagrees is not a "truncated" file
    "points-disagree": (dict(extra={"POINT:USED": ("int", 3)}), "<POINT:USED>: 3 points, but the header says 0"),
    "event-times-text": (dict(events=[("Right", "Foot Strike", 0.2)], extra={"EVENT:TIMES": ("char", ["a", "b"])}),
                         "<EVENT:TIMES>: is not numeric"),
}


def test_odd_parameters_name_the_parameter(tmp_path, rng):
    files, needles = [], {}
    for case, (kw, needle) in ODD.items():
        f = write_c3d(tmp_path / f"{case}.c3d", rng.integers(-100, 100, size=(2, 100)), ["a", "b"], **kw)
        files.append(f)
        needles[str(f)] = needle
    done = _read_in_child(tmp_path, files)
    for f in files:
        assert done[str(f)].startswith("error "), (f.name, done[str(f)])
        msg = json.loads(done[str(f)][6:])
        assert needles[str(f)] in msg and str(f) in msg, msg


def test_a_description_of_255_characters_is_refused(tmp_path, base):
    """ezc3d reads a description's length as a signed byte: 255 (-1) crashes it."""
    data = bytearray(base.read_bytes())
    times = data.index(b"TIMES")  # the last record: name, link (2), type, 2 dims, 2 x 4 bytes, description
    pos = times + 5 + 2 + 2 + 2 + 8
    assert data[pos] == 0
    data[pos] = 255
    f = tmp_path / "desc.c3d"
    f.write_bytes(bytes(data))
    done = _read_in_child(tmp_path, [f])
    assert "a description of 255 characters (at most 127)" in done[str(f)], done
