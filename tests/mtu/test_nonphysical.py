"""Kind 7 of issue 8: non-physical MTU states are counted per MTU and reported once per trial.

Decision (see nmsctl/mtu/nonphysical.py): forces are not clamped for any curve set -- CEINMS 0.9
itself writes negative muscle forces (down to -255 N with the uncalibrated subject on its own test data, checked below) -- and
the frames with negative force, fibre length outside the curves' domain, negative MTU stiffness
or a failed equilibrium are counted, written to metrics.json and summarised in one warning line
per kind.
"""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from badinput import T_EMG, edit, invoke, setup_in, warning_lines, write_emg
from conftest import REPO, shared_path

from nmsctl.io.sto import read_table
from nmsctl.mtu.curves import CurveSet
from nmsctl.mtu.nonphysical import (
    KINDS,
    count_nonphysical,
    fibre_length_domain,
    nonphysical_warnings,
)
from nmsctl.pipeline import load_setup, run_trial
from nmsctl.setup.run_xml import read_run_setup

CEINMS = CurveSet.named("ceinms")


def _arrays(n=10, m=3):
    return {"force": np.full((n, m), 100.0), "norm_fibre_length": np.ones((n, m)),
            "mtu_stiffness": np.full((n, m), 1e4), "converged": np.ones((n, m), dtype=bool)}


@pytest.mark.parametrize("field, rows, col, value, kind", [
    ("force", [0, 3, 4], 1, -5.0, "negative_force"),
    ("force", [9], 0, -0.002, "negative_force"),
    ("norm_fibre_length", [1, 2], 2, 0.33, "fibre_length_outside_domain"),
    ("norm_fibre_length", [5], 0, 0.005, "fibre_length_outside_domain"),
    ("norm_fibre_length", [0, 1, 2, 3], 1, 1.7, "fibre_length_outside_domain"),
    ("mtu_stiffness", [2, 7], 0, -3.0, "negative_mtu_stiffness"),
    ("converged", [4, 5, 6], 2, False, "failed_equilibrium"),
    ("force", [8], 2, np.nan, "non_finite"),
    ("norm_fibre_length", [3], 1, np.inf, "non_finite"),
], ids=["neg-force-3", "neg-force-2mN", "l0-0.33", "l0-0.005", "l0-1.7", "neg-stiffness", "failed", "nan-force",
        "inf-length"])
def test_each_kind_is_counted_exactly(field, rows, col, value, kind):
    a = _arrays()
    a[field][rows, col] = value
    counts = count_nonphysical(a, ["a", "b", "c"], CEINMS)
    assert set(counts) == set(KINDS)
    expected = {kind: {"abc"[col]: len(rows)}}
    if kind == "non_finite" and field == "norm_fibre_length":
        expected["fibre_length_outside_domain"] = {"b": 1}  # inf is also beyond the domain
    assert {k: v for k, v in counts.items() if v} == expected


@pytest.mark.parametrize("value", [-1e-4, 0.0, 0.4035, 1.0, 1.61875])
def test_rounding_and_the_domain_edges_are_not_counted(value):
    a = _arrays()
    a["force"][0, 0] = value  # above -1 mN
    a["norm_fibre_length"][0, 1] = value if value > 0.4 else 1.0
    assert not any(count_nonphysical(a, ["a", "b", "c"], CEINMS).values())


@pytest.mark.parametrize("curves, domain", [
    (CEINMS, (0.4035, 1.61875)),
    (CurveSet.named("deGrooteFregly2016"), (0.2, 1.8)),
    (CurveSet.named("thelen2003"), (0.4, 1.6)),
    (CEINMS.with_overrides(active_force_length=([0.3, 0.5, 1.0, 1.5, 1.7], [0, 0.5, 1, 0.5, 0])), (0.3, 1.7)),
    (CEINMS.with_overrides(active_force_length=([0.5, 1.0, 1.5], [0.2, 1, 0.2])), (0.5, 1.5)),
], ids=["ceinms", "degroote", "thelen", "point-list", "point-list-no-zero"])
def test_fibre_length_domain_per_curve_set(curves, domain):
    assert fibre_length_domain(curves) == pytest.approx(domain)


def test_warning_line_names_the_worst_mtus():
    counts = {"negative_force": {"a": 3, "b": 9, "c": 1, "d": 9}, "fibre_length_outside_domain": {},
              "negative_mtu_stiffness": {"c": 2}, "failed_equilibrium": {"a": 1}, "non_finite": {}}
    lines = nonphysical_warnings("walk", counts, 50, CEINMS)
    assert lines == ["walk: negative MTU force on 22 MTU-frames in 4 MTUs (worst: b 9/50, d 9/50, a 3/50, +1 more)",
                     "walk: negative MTU stiffness on 2 MTU-frames in 1 MTUs (worst: c 2/50)"]


def _run_minimal(tmp_path, *edits, before=None):
    run_xml = setup_in(tmp_path)
    if before is not None:
        before(tmp_path)
    for path, old, new in edits:
        edit(tmp_path / path, old, new)
    code, out = invoke("run", run_xml)
    assert code == 0, out
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())["trials"]["t1"]
    with h5py.File(tmp_path / "out" / "results.h5") as h5:
        arrays = {k: h5["t1"][k][()] for k in ("force", "norm_fibre_length", "mtu_stiffness", "converged")}
    return out, metrics, arrays


def test_silent_muscle_shortening_with_damping_gives_negative_force(tmp_path):
    """No excitation + fibre damping: a shortening fibre pushes (F = F0 d v < 0), as in CEINMS."""
    out, metrics, arrays = _run_minimal(tmp_path, before=lambda d: write_emg(d, flexor=np.zeros_like(T_EMG)))
    expected = int((arrays["force"][:, 0] < -1e-3).sum())
    assert expected > 0
    assert metrics["nonphysical"]["negative_force"] == {"flexor": expected}
    lines = [w for w in warning_lines(out) if "negative MTU force" in w]
    worst = int(np.argmin(arrays["force"][:, 0]))
    with h5py.File(tmp_path / "out" / "results.h5") as h5:
        t = h5["t1"]["time"][()]
    assert lines == [f"warning: t1: negative MTU force on {expected} MTU-frames in 1 MTUs (worst: flexor "
                     f"{expected}/{arrays['force'].shape[0]}); most negative {arrays['force'][worst, 0]:.4g} N "
                     f"(flexor at {t[worst]:g} s)"]
    assert lines[0][len("warning: "):] in metrics["warnings"]


def test_short_tendon_puts_fibres_beyond_the_domain(tmp_path):
    out, metrics, arrays = _run_minimal(tmp_path, ("model.xml", "<tendonSlackLength>0.2<", "<tendonSlackLength>0.05<"))
    x = arrays["norm_fibre_length"][:, 0]
    expected = int(((x < 0.4035) | (x > 1.61875)).sum())
    assert expected > 0
    assert metrics["nonphysical"]["fibre_length_outside_domain"] == {"flexor": expected}
    assert sum(1 for w in warning_lines(out) if "outside the curves' domain [0.4035, 1.61875]" in w) == 1
    # the stiff-tendon fallback frames have an infinite tendon stiffness: written, not a crash
    assert "\tinf" in (tmp_path / "out" / "t1" / "tendon_stiffness.sto").read_text()


def test_every_kind_once_per_trial_and_equal_to_the_arrays(tmp_path):
    out, metrics, arrays = _run_minimal(tmp_path, ("model.xml", "<tendonSlackLength>0.22<", "<tendonSlackLength>0.12<"),
                                        ("model.xml", "<tendonSlackLength>0.2<", "<tendonSlackLength>0.05<"))
    assert metrics["nonphysical"] == count_nonphysical(arrays, ["flexor", "extensor"], CEINMS)
    kinds_warned = [k for k, text in KINDS.items() if any(text in w for w in warning_lines(out))]
    assert len(kinds_warned) == len(set(kinds_warned))
    for kind, per_mtu in metrics["nonphysical"].items():
        if kind != "failed_equilibrium":
            assert (kind in kinds_warned) == bool(per_mtu)


def test_failed_equilibria_are_counted_per_mtu(tmp_path):
    run_xml = setup_in(tmp_path)
    edit(tmp_path / "model.xml", "<tendonSlackLength>0.2<", "<tendonSlackLength>0.05<")
    s = read_run_setup(run_xml)
    model, inputs = load_setup(s)
    res = run_trial(s, s.trials[0], model, inputs[0])
    failed = int((~res.arrays["converged"]).sum())
    assert res.n_failed_equilibria == failed
    assert failed > 0 and res.nonphysical["failed_equilibrium"] == {"flexor": failed}
    assert [w for w in res.warnings if "tendon equilibrium had no root" in w] == [
        f"t1: tendon equilibrium had no root on {failed} MTU-frames ({100 * failed / res.arrays['force'].size:.2f} %; "
        f"worst: flexor {failed}/{res.time.size}; first at "
        f"{res.time[int(np.argmax(~res.arrays['converged'][:, 0]))]:g} s in flexor); the stiff-tendon solution was used there"]


def test_example_walk_flags_semimembranosus(tmp_path):
    """The shipped example: semimem_r runs at l/l0 beyond the domain (issue 8), now counted."""
    setup = REPO / "setups" / "example_walk.xml"
    code, out = invoke("run", setup, "-o", tmp_path / "walk")
    assert code == 0, out
    m = json.loads((tmp_path / "walk" / "metrics.json").read_text())["trials"]["walk"]["nonphysical"]
    with h5py.File(tmp_path / "walk" / "results.h5") as h5:
        names = [str(n) for n in h5["walk"].attrs["mtu_names"]]
        x = h5["walk"]["norm_fibre_length"][()]
    outside = ((x < 0.4035) | (x > 1.61875)).sum(axis=0)
    assert m["fibre_length_outside_domain"] == {n: int(c) for n, c in zip(names, outside) if c}
    assert m["fibre_length_outside_domain"].get("semimem_r", 0) > 0


@pytest.mark.requires_data
@pytest.mark.parametrize("trial", ["Running1", "SideStep1", "CrossOvers1"])
def test_counts_match_ceinms09_own_outputs(trial):
    """Against CEINMS 0.9's own NormFiberLengths.sto (stiff tendon: fibre lengths agree exactly):
    the frames outside [0.4035, 1.61875] per MTU are the same; and CEINMS' MuscleForces.sto has
    negative forces too (it does not clamp), so neither do we."""
    ref = shared_path("ceinms09-reference", "out_uncal", trial)
    s = read_run_setup(REPO / "setups" / "ceinms_testdata_uncalibrated.xml")
    s.trials = [t for t in s.trials if t.name == trial]
    model, inputs = load_setup(s)
    res = run_trial(s, s.trials[0], model, inputs[0])
    lengths = read_table(ref / "NormFiberLengths.sto")
    forces = read_table(ref / "MuscleForces.sto")
    rows = np.isin(np.round(lengths.time, 6), np.round(res.time, 6))
    assert rows.sum() == res.time.size
    x = lengths.data[rows]
    outside = ((x < 0.4035) | (x > 1.61875)).sum(axis=0)
    theirs = {n: int(c) for n, c in zip(lengths.labels, outside) if c and n in res.mtu_names}
    assert res.nonphysical["fibre_length_outside_domain"] == theirs
    assert forces.data.min() < -100 and res.nonphysical["negative_force"]
