"""Issue 21: every warning that counts also gives the worst value and where it is (MTU, time).

"negative MTU force on 1324 MTU-frames" gave no size (they were -0.003 to -0.17 N). The runs below
have known non-physical states and clipped inputs; the test walks the text of every warning they
print, requires a magnitude and a time in each one that counts something, and checks the
magnitudes of the non-physical states against an independent computation on results.h5.
"""
from __future__ import annotations

import json
import re

import h5py
import numpy as np
import pytest
from badinput import T_EMG, edit, invoke, setup_in, warning_lines, write_emg

from nmsctl.mtu.curves import CurveSet

NUMBER = r"-?\d+(?:\.\d+)?(?:e[+-]?\d+)?"
#: a count of frames, samples or MTU-frames ("17 MTU-frames", "51 of 1001 samples", "23 frames")
COUNTS = re.compile(r"\b\d+ (?:of \d+ )?(?:MTU-frames|frames|samples)\b")
#: a time ("at 0.52 s")
AT_TIME = re.compile(rf"\bat {NUMBER} s\b")


def _ext_with_spikes_and_dips():
    ext = np.where(np.arange(T_EMG.size) % 20 == 0, 1.2, 0.3)
    ext[100:130] = -0.05
    return ext


def _known_states(d):
    """Short extensor tendon (fibres beyond the domain, negative MTU stiffness), no flexor
    excitation with fibre damping (negative forces), a grid that starts above the trial's
    smallest angles (clamped frames), envelope samples above 1 and below -0.01, channel weights
    summing to 3."""
    edit(d / "model.xml", "<tendonSlackLength>0.22<", "<tendonSlackLength>0.15<")
    edit(d / "model.xml", 'min="-0.5" max="2.0"', 'min="0.3" max="2.8"')
    write_emg(d, flexor=np.zeros_like(T_EMG), ext=_ext_with_spikes_and_dips())
    edit(d / "run.xml", '<channel weight="1">ext</channel>', '<channel weight="3">ext</channel>')


def _failed_equilibria(d):
    edit(d / "model.xml", "<tendonSlackLength>0.2<", "<tendonSlackLength>0.05<")


def _closed_loop(d):
    edit(d / "run.xml", "  <trial name=", '  <mode type="hybrid"/>\n  <trial name=')


RUNS = {"known-states": _known_states, "failed-equilibria": _failed_equilibria, "closed-loop": _closed_loop}


def _run(tmp_path, mutate):
    run_xml = setup_in(tmp_path)
    mutate(tmp_path)
    code, out = invoke("run", run_xml)
    assert code == 0, out
    with h5py.File(tmp_path / "out" / "results.h5") as h5:
        g = h5["t1"]
        arrays = {k: g[k][()] for k in g}
        names = [str(n) for n in g.attrs["mtu_names"]]
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())["trials"]["t1"]
    return warning_lines(out), arrays, names, metrics


@pytest.mark.parametrize("mutate", list(RUNS.values()), ids=list(RUNS))
def test_every_counting_warning_gives_a_magnitude_and_a_time(tmp_path, mutate):
    lines, _, _, metrics = _run(tmp_path, mutate)
    counting = [w for w in lines if COUNTS.search(w)]
    assert counting or mutate is _closed_loop, lines
    if mutate is _closed_loop:  # counts nothing, but gives its largest error and where
        (table,) = [w for w in lines if "force tables differ" in w]
        assert re.search(rf"largest {NUMBER} N\*m: knee at {NUMBER} s", table), table
    for w in counting:
        assert AT_TIME.search(w), f"no time in: {w}"
        assert re.search(rf"\b(?:max|min|most negative|farthest|first|largest) [^;]*?{NUMBER}", w), f"no value in: {w}"
        assert w[len("warning: "):] in metrics["warnings"]
    for w in lines:  # no numpy repr in any warning
        assert "np." not in w and "array(" not in w, w


def _parse(lines, kind_text, value_word):
    (line,) = [w for w in lines if kind_text in w]
    m = re.search(rf"{value_word} (?:l/l0 = )?({NUMBER}) (?:N/m |N )?\((\w+) at ({NUMBER}) s\)", line)
    assert m, line
    return float(m.group(1)), m.group(2), float(m.group(3))


def test_non_physical_magnitudes_match_an_independent_computation(tmp_path):
    lines, a, names, _ = _run(tmp_path, _known_states)
    t = a["time"]

    def where(values, pick):
        i, j = np.unravel_index(pick(values), values.shape)
        return values[i, j], names[j], t[i]

    force = np.where(a["force"] < -1e-3, a["force"], np.inf)
    v, mtu, at = _parse(lines, "negative MTU force", "most negative")
    fv, fm, ft = where(force, np.argmin)
    assert v == pytest.approx(fv, rel=1e-3) and mtu == fm and at == pytest.approx(ft)

    x = a["norm_fibre_length"]
    beyond = np.maximum(0.4035 - x, x - 1.61875)
    i, j = np.unravel_index(np.argmax(beyond), x.shape)
    v, mtu, at = _parse(lines, "fibre length outside", "farthest outside")
    assert v == pytest.approx(x[i, j], rel=1e-3) and mtu == names[j] and at == pytest.approx(t[i])

    k = np.where(a["mtu_stiffness"] < 0, a["mtu_stiffness"], np.inf)
    v, mtu, at = _parse(lines, "negative MTU stiffness", "most negative")
    fv, fm, ft = where(k, np.argmin)
    assert v == pytest.approx(fv, rel=1e-3) and mtu == fm and at == pytest.approx(ft)


def test_input_warnings_give_the_worst_sample_and_its_time(tmp_path):
    lines, a, _, _ = _run(tmp_path, _known_states)
    assert "warning: t1: emg.sto: column 'ext': 49 of 1001 samples above 1 (max 1.2 at 0 s); clipped to 1" in lines
    assert "warning: t1: emg.sto: column 'ext': 30 of 1001 samples below -0.01 (min -0.05 at 0.1 s); clipped to 0" in lines
    assert any(w.startswith("warning: t1: MTU 'extensor': its channel weights sum to 3") and "(max 3.6 at 0 s); clipped to 1" in w
               for w in lines), lines
    (grid,) = [w for w in lines if "outside the B-spline grid" in w]
    knee = np.degrees(a["joint_angles"][:, 0])
    i = int(np.argmin(knee))
    m = re.search(rf"farthest ({NUMBER}) deg at ({NUMBER}) s", grid)
    assert m and float(m.group(1)) == pytest.approx(knee[i], abs=0.05) and float(m.group(2)) == pytest.approx(a["time"][i])


def test_warning_lines_without_extremes_keep_their_old_form():
    """The pure function: extremes are optional (other callers count only)."""
    from nmsctl.mtu.nonphysical import nonphysical_extremes, nonphysical_warnings

    curves = CurveSet.named("ceinms")
    counts = {"negative_force": {"a": 2}, "fibre_length_outside_domain": {}, "negative_mtu_stiffness": {},
              "failed_equilibrium": {}, "non_finite": {}}
    assert nonphysical_warnings("w", counts, 10, curves) == ["w: negative MTU force on 2 MTU-frames in 1 MTUs "
                                                            "(worst: a 2/10)"]
    arrays = {"force": np.array([[1.0, 5.0], [-0.5, 3.0], [-0.002, 2.0]]), "norm_fibre_length": np.ones((3, 2)),
              "mtu_stiffness": np.ones((3, 2)), "converged": np.ones((3, 2), dtype=bool)}
    extremes = nonphysical_extremes(arrays, ["a", "b"], curves, np.array([0.0, 0.1, 0.2]))
    assert extremes["negative_force"] == (-0.5, "a", 0.1)
    assert nonphysical_warnings("w", counts, 10, curves, extremes=extremes) == [
        "w: negative MTU force on 2 MTU-frames in 1 MTUs (worst: a 2/10); most negative -0.5 N (a at 0.1 s)"]
