"""`nmsctl analyze units` under a file-size limit and on a full filesystem: one line, exit 3 (the
README's code for a full disk or `ulimit -f`), no partial output, the previous results kept.
muap_templates.h5 crashed the process (exit 139 after h5py tracebacks) before it was built in
memory like every other HDF5 file of the project."""
from __future__ import annotations

import hashlib
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from analyze_cases import decompose, write_recording
from conftest import REPO


def nmsctl(*args, limit_kib=None, cwd=None):
    """``python -m nmsctl ARGS`` in a subprocess, optionally under ``ulimit -f LIMIT_KIB``."""
    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_kib * 1024, limit_kib * 1024))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.run([sys.executable, "-m", "nmsctl", *map(str, args)], env=env, capture_output=True, text=True,
                          timeout=300, preexec_fn=apply if limit_kib else None, cwd=cwd)


def snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def leftovers(parent: Path) -> list:
    return [p.name for p in parent.iterdir() if p.name.startswith(".")]


@pytest.fixture(scope="module")
def dec(tmp_path_factory):
    root = tmp_path_factory.mktemp("disk")
    return decompose(write_recording(root / "rec.h5", duration_s=6.0), root / "dec")


def _one_line_exit_3(r, reason):
    assert r.returncode == 3, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and "HDF5" not in r.stderr and "Segmentation" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if not ln.startswith(("sim:", "warning:"))]
    assert len(lines) == 1 and lines[0].startswith(f"nmsctl: error: {reason}"), r.stderr


@pytest.mark.slow
def test_file_size_limit_while_writing_the_templates(dec, tmp_path):
    out = tmp_path / "out"
    r = nmsctl("analyze", "units", dec, "-o", out)
    assert r.returncode == 0, r.stderr
    size = {p.name: p.stat().st_size for p in out.iterdir()}
    assert size["unit_properties.csv"] < 50 * 1024 < size["muap_templates.h5"]  # the limit hits the HDF5 file
    before = snapshot(out)
    r = nmsctl("analyze", "units", dec, "-o", out, limit_kib=50)
    _one_line_exit_3(r, "file too large")
    assert snapshot(out) == before and not leftovers(tmp_path)
    r = nmsctl("analyze", "units", dec, "-o", tmp_path / "new", limit_kib=50)
    _one_line_exit_3(r, "file too large")
    assert not (tmp_path / "new").exists() and not leftovers(tmp_path)


def test_full_filesystem_while_writing_the_templates(dec, tmp_path):
    """A real full filesystem: a 120 KiB tmpfs (needs mount rights; skipped otherwise)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    m = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=120k", "tmpfs", str(mnt)], capture_output=True)
    if m.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {m.stderr.decode().strip()}")
    try:
        r = nmsctl("analyze", "units", dec, "-o", mnt / "out")
        _one_line_exit_3(r, "no space left on the device")
        assert not (mnt / "out").exists() and not leftovers(mnt)
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)
