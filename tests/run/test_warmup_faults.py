"""`nmsctl warmup` when its cache cannot be written, and when it is stopped by a signal.

A cache directory that cannot be written made numba fall back to caching inside the installed
package (which nmsctl promises never to do: stale kernels, files pip does not know), while
warmup said "kernels compiled and cached". SIGTERM stopped warmup but left its compiling
children running. Real subprocesses; the signal test waits for warmup's own line that its
parts have started (a pipe it writes), never for a time.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import nmsctl

PACKAGE = Path(nmsctl.__file__).parent


def _package_cache_files():
    return {p for p in PACKAGE.rglob("*") if p.suffix in (".nbi", ".nbc")}


def test_a_cache_directory_that_cannot_be_written_is_exit_3(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(blocker / "cache"))
    before = _package_cache_files()
    r = subprocess.run([sys.executable, "-m", "nmsctl", "warmup", "-j", "1"], env=env, cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 3, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("nmsctl: error: "), r.stderr
    assert str(blocker / "cache") in lines[0] and "NUMBA_CACHE_DIR" in lines[0], lines
    assert "Traceback" not in r.stderr
    assert _package_cache_files() == before  # nothing cached inside the installed package
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_an_unwritable_per_user_cache_folder_is_exit_3_too(tmp_path):
    """With NUMBA_CACHE_DIR unset, the per-user folder is the one warmup must fill."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    env = dict(os.environ, XDG_CACHE_HOME=str(blocker), TMPDIR=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)
    r = subprocess.run([sys.executable, "-m", "nmsctl", "warmup", "-j", "1"], env=env, cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 3, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("nmsctl: error: ") and str(blocker) in lines[0], r.stderr


def _children(pid):
    """Process ids whose parent is ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads child processes from /proc")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_the_compiling_children_too(tmp_path, signum):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    p = subprocess.Popen([sys.executable, "-m", "nmsctl", "warmup", "-j", "2"], env=env, cwd=tmp_path,
                         stderr=subprocess.PIPE, text=True)
    try:
        first = p.stderr.readline()  # warmup says when its parts have started
        assert first.startswith("warmup: compiling"), first
        kids = _children(p.pid)
        assert len(kids) == 2, (first, kids)
        p.send_signal(signum)
        err = p.stderr.read()
        p.wait(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 128 + signum, err
    assert "Traceback" not in err, err
    # the children were stopped and reaped by warmup before it exited
    assert not [k for k in kids if Path(f"/proc/{k}").exists()], kids
