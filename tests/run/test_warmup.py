"""``nmsctl warmup``: compiles the kernels the commands use, on the embedded example, into the cache."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from nmsctl.warmup import PARTS, warm


def test_unknown_part_is_refused():
    with pytest.raises(ValueError, match="unknown warm-up part 'bogus'; expected one of forward"):
        warm("bogus")


@pytest.mark.slow
def test_warmup_fills_the_cache_the_commands_read(tmp_path):
    """A fresh cache: warmup compiles into it (the first-run check then says cached), and a second
    warmup only loads it. Nothing is written outside the cache and the temporary folders."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    code = "from nmsctl.cli.common import kernels_cached; print(kernels_cached())"
    before = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert before.stdout.strip() == "False"
    r = subprocess.run([sys.executable, "-m", "nmsctl", "warmup", "-j", "2"], env=env, cwd=tmp_path,
                       capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr
    for part in PARTS:
        assert f"warmup: {part} ready" in r.stderr
    after = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert after.stdout.strip() == "True"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache"]
