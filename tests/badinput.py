"""Helpers for the bad-input corpus (tests/test_trust_*.py): edit the minimal set-up of
tests/minimal.py in a temporary folder and run the CLI on it."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from click.testing import CliRunner
from minimal import _sto, write_minimal

from nmsctl.cli.main import cli

#: numpy reprs that must never reach a user message
NUMPY_REPRS = ("np.float64(", "np.float32(", "np.int64(", "np.int32(", "np.bool_(", "array([")

T_EMG = np.arange(0, 1.0 + 1e-9, 0.001)
T_KIN = np.arange(0, 1.0 + 1e-9, 0.01)


def setup_in(folder: Path) -> Path:
    """The minimal set-up written into ``folder``; returns run.xml."""
    return write_minimal(folder)


def edit(path: Path, old: str, new: str) -> None:
    """Replace the first ``old`` by ``new`` in a text file (fails when ``old`` is absent)."""
    text = path.read_text()
    assert old in text, (path.name, old)
    path.write_text(text.replace(old, new, 1))


def write_emg(folder: Path, time=T_EMG, flexor=None, ext=None, name="emg.sto") -> Path:
    t = np.asarray(time, dtype=float)
    flexor = 0.2 + 0.2 * np.sin(2 * np.pi * t) ** 2 if flexor is None else flexor
    ext = 0.1 + 0.3 * np.cos(2 * np.pi * t) ** 2 if ext is None else ext
    _sto(folder / name, "emg", ["flexor", "ext"], t, np.column_stack([flexor, ext]))
    return folder / name


def write_ik(folder: Path, time=T_KIN, knee_deg=None, in_degrees=True, header=True) -> Path:
    t = np.asarray(time, dtype=float)
    knee = np.degrees(0.6 + 0.4 * np.sin(2 * np.pi * t)) if knee_deg is None else knee_deg
    _sto(folder / "ik.mot", "ik", ["knee"], t, np.asarray(knee, dtype=float)[:, None], in_degrees=in_degrees)
    if not header:
        edit(folder / "ik.mot", f"inDegrees={'yes' if in_degrees else 'no'}\n", "")
    return folder / "ik.mot"


def write_id(folder: Path, time=T_KIN) -> Path:
    t = np.asarray(time, dtype=float)
    _sto(folder / "id.sto", "id", ["knee_moment"], t, (10 * np.sin(2 * np.pi * t))[:, None])
    return folder / "id.sto"


def invoke(*args):
    """(exit code, output) of ``nmsctl ARGS`` through CliRunner."""
    r = CliRunner().invoke(cli, [str(a) for a in args])
    return r.exit_code, r.output


def error_text(code, out, *needles) -> str:
    """Assert a clean exit-2 error containing every needle; return the message.

    A first run on a machine announces the compilation of the kernels on its own line first.
    """
    assert code == 2, out
    out = "\n".join(line for line in out.splitlines() if not line.startswith("nmsctl: compiling")) + "\n"
    assert "Traceback" not in out and "internal error" not in out, out
    assert out.startswith("nmsctl: error: "), out
    for leak in NUMPY_REPRS:  # messages show plain numbers (issue 21)
        assert leak not in out, (leak, out)
    for n in needles:
        assert n in out, (n, out)
    return out


def warning_lines(out: str) -> list[str]:
    lines = [line for line in out.splitlines() if line.startswith("warning: ")]
    for line in lines:
        for leak in NUMPY_REPRS:
            assert leak not in line, (leak, line)
    return lines


def walk36_in(folder: Path, subs: dict | None = None, *, start: float = 10.0, end: float = 11.0) -> Path:
    """The shipped two-DOF example (setups/example_walk36.xml: walk36, gait2392 knee and ankle,
    example_data/walk36/, in the repository) as a setup in ``folder`` with absolute paths, results
    in ``folder/out`` and the window ``start``-``end`` s; ``subs`` edits its text. Returns the setup."""
    repo = Path(__file__).resolve().parents[1]
    text = (repo / "setups" / "example_walk36.xml").read_text().replace("../", f"{repo}/")
    text = text.replace(f"<resultsDirectory>{repo}/results/example_walk36</resultsDirectory>",
                        f"<resultsDirectory>{folder / 'out'}</resultsDirectory>")
    text = text.replace('<timeRange start="10" end="22"/>', f'<timeRange start="{start:g}" end="{end:g}"/>')
    for old, new in (subs or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    setup = folder / "walk36.xml"
    setup.write_text(text)
    return setup


def walk36_columns(folder: Path, name: str, keep) -> Path:
    """example_data/walk36/``name`` rewritten into ``folder`` with only the columns ``keep`` (and time)."""
    repo = Path(__file__).resolve().parents[1]
    lines = (repo / "example_data" / "walk36" / name).read_text().splitlines()
    end = lines.index("endheader")
    labels = lines[end + 1].split("\t")
    cols = [0] + [labels.index(k) for k in keep]
    out = [line.replace(f"nColumns={len(labels)}", f"nColumns={len(cols)}") for line in lines[:end + 1]]
    out += ["\t".join(line.split("\t")[c] for c in cols) for line in lines[end + 1:] if line.strip()]
    (folder / name).write_text("\n".join(out) + "\n")
    return folder / name
