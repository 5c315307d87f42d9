"""Helpers for the bad-input corpus (tests/test_trust_*.py): edit the minimal set-up of
tests/minimal.py in a temporary folder and run the CLI on it."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from click.testing import CliRunner

from minimal import _sto, write_minimal
from nmsctl.cli.main import cli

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
    for n in needles:
        assert n in out, (n, out)
    return out


def warning_lines(out: str) -> list[str]:
    return [line for line in out.splitlines() if line.startswith("warning: ")]
