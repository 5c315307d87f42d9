"""`nmsctl analyze units` reports every time on the file's time base (as discharges.csv, cst.sto
and --plateau do), also for a decomposition of a time range of the file."""
from __future__ import annotations

import h5py
import numpy as np
import pandas as pd
import pytest
from analyze_cases import FS, decompose, discharges_by_unit, run, write_recording


@pytest.fixture(scope="module")
def cropped(tmp_path_factory):
    """A recording decomposed over 0.5..7.5 s of its 8 s (`decompose --time-range 0.5:7.5`)."""
    root = tmp_path_factory.mktemp("timebase")
    rec = write_recording(root / "rec.h5")
    return rec, decompose(rec, root / "dec", time_range="0.5:7.5")


def test_first_and_last_discharge_times_are_file_times(cropped, tmp_path):
    rec, dec = cropped
    with h5py.File(dec / "decomposition.h5") as f:
        assert int(f["sim"].attrs["start_sample"]) == int(0.5 * FS)  # the record does not start the file
    run("analyze", "units", dec, "-o", tmp_path / "u")
    props = pd.read_csv(tmp_path / "u" / "unit_properties.csv", comment="#")
    truth = discharges_by_unit(dec)  # written by the decomposition's own writer
    assert len(props) == len(truth) >= 5
    for _, row in props.iterrows():
        samples, times = truth[int(row.unit)]
        assert row.first_s == pytest.approx(times.min(), abs=1e-9)
        assert row.last_s == pytest.approx(times.max(), abs=1e-9)
        # the recruitment threshold is the file's force at that file sample
        with h5py.File(rec) as f:
            force = f["aux/force"][()]
        assert row.rt_abs == pytest.approx(force[samples.min()], rel=1e-9)
    # the default plateau (force >= 90 % of its maximum) in file time: the simulated one is 2.5..5.5 s
    assert abs(props.plateau_start_s.iloc[0] - 2.5) < 0.3 and abs(props.plateau_end_s.iloc[0] - 5.5) < 0.3


def test_plateau_option_and_plateau_rates_use_file_times(cropped, tmp_path):
    rec, dec = cropped
    run("analyze", "units", dec, "--plateau", "3:5", "-o", tmp_path / "u")
    props = pd.read_csv(tmp_path / "u" / "unit_properties.csv", comment="#")
    assert (props.plateau_start_s == 3.0).all() and (props.plateau_end_s == 5.0).all()
    for _, row in props.iterrows():
        _, t = discharges_by_unit(dec)[int(row.unit)]
        t = np.sort(t)
        inside = (t[:-1] >= 3.0) & (t[1:] <= 5.0)  # intervals with both discharges in the plateau
        if inside.sum() >= 1:
            assert row.rate_plateau_hz == pytest.approx(np.mean(1.0 / np.diff(t)[inside]), rel=1e-6)
