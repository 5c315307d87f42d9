"""The forward model's vector kernels really compile to vector code (a compiler decision that small
edits can undo silently: a reduction, a short-circuit, a conditional store or a bool returned in a
tuple each stopped it while they were written)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from conftest import REPO

_SCRIPT = r"""
import json, re
import numpy as np
import nmsctl.mtu.dynamics as D
from nmsctl.mtu.dynamics import MTUParameters, solve_elastic
m = 40  # more than LANE_MIN_MTUS per thread: the vector equilibrium kernel runs
p = MTUParameters.from_arrays(optimal_fibre_length=[0.1] * m, pennation_at_optimal=[0.1] * m,
                              tendon_slack_length=[0.3] * m, max_isometric_force=[1000.0] * m)
t = np.arange(50) / 100.0
solve_elastic(t, np.full((50, m), 0.3), np.full((50, m), 0.41), p)
out = {}
for name in ("_equilibrium_kernel_vec", "_store_kernel_vec"):
    ir = "".join(getattr(D, name).inspect_llvm().values())
    out[name] = len(re.findall(r"<\d+ x double>", ir))
print(json.dumps(out))
"""


@pytest.mark.slow
def test_vector_kernels_compile_to_vector_code(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-c", _SCRIPT], env=env, capture_output=True, text=True,
                          timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    counts = json.loads(proc.stdout.strip().splitlines()[-1])
    # hundreds of vector operations each when vectorised (376-423 here); a scalar loop has none
    for name, count in counts.items():
        assert count >= 100, (name, count)
