"""Small real decompositions for the `nmsctl analyze` tests: a simulated recording with a force
channel, decomposed by `nmsctl decompose` (optionally over a time range)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from click.testing import CliRunner

from nmsctl.cli.main import cli
from nmsctl.io.emg import write_emg_hdf5
from nmsctl.simulate.hdemg import simulate_hdemg

FS = 2048.0
#: the simulated trapezoid: 0.5 s rest, 2 s ramp, plateau 2.5..5.5 s, ramp down, 0.5 s rest
DURATION_S = 8.0
PLATEAU_S = (2.5, 5.5)
FORCE_SCALE = 50.0  # force channel = 50 x the excitation (N)


def run(*args, code=0):
    r = CliRunner().invoke(cli, [str(a) for a in args])
    assert r.exit_code == code, r.output
    return r


def write_recording(path: Path, *, force: bool = True, seed: int = 4, duration_s: float = DURATION_S) -> Path:
    """Write an HDF5 EMG file of 10 simulated units (64 channels), force channel ``/aux/force``.

    The trapezoid has a 0.5 s rest, a 2 s ramp, a plateau and the same at the end.
    """
    sim = simulate_hdemg(duration_s=duration_s, fs=FS, n_units=10, snr_db=20, seed=seed, level=0.3, ramp_s=2.0)
    write_emg_hdf5(path, sim.emg, FS, grid=sim.grid, muscle="sim",
                   aux={"force": FORCE_SCALE * sim.excitation} if force else None)
    return path


def decompose(recording: Path, out: Path, time_range: str | None = None) -> Path:
    """`nmsctl decompose --emg recording -o out [--time-range A:B]` (a real run, a few seconds)."""
    args = ["-q", "decompose", "--emg", recording, "-o", out, "--no-openhdemg", "--muscle", "sim"]
    if time_range:
        args += ["--time-range", time_range]
    run(*args)
    return out


def discharges_by_unit(dec: Path) -> dict:
    """``{unit: (samples, times)}`` from the decomposition's discharges.csv (file time base)."""
    import pandas as pd

    d = pd.read_csv(dec / "discharges.csv", comment="#")
    return {int(u): (g["sample"].to_numpy(np.int64), g["time_s"].to_numpy(np.float64)) for u, g in d.groupby("unit")}
