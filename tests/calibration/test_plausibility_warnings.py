"""The plausibility warnings say what docs/calibration.md says: count, worst value, the next five."""
from __future__ import annotations

from nmsctl.calibration import plausibility as pl


def _row(name, lo=0.8, hi=1.2, passive=0.0, share=0.1):
    return {"mtu": name, "fibre_length_p01": lo, "fibre_length_p99": hi, "fibre_length_min": lo,
            "fibre_length_max": hi, "passive_peak_share": passive, "passive_peak_n": 1000 * passive,
            "activation_at_passive_peak": 0.1, "passive_share": share, "peak_force_share": 0.5,
            "tendon_strain_max": 0.02}


def test_every_mtu_warning_names_the_worst_and_the_next_five():
    rows = [_row(f"m{k}", lo=0.5 - 0.01 * k, hi=1.5 + 0.01 * k, passive=0.3 + 0.01 * k, share=0.6 + 0.01 * k)
            for k in range(8)]
    w = pl.warnings_for(rows, [], 10)
    assert len(w) == 4, w
    for line in w:
        assert "worst m7" in line, line
        # the next five, worst first: m6 ... m2, and neither m1 nor m0
        tail = line.split("worst m7", 1)[1]
        assert all(f"m{k}" in tail for k in (6, 5, 4, 3, 2)), line
        assert "m1" not in tail and "m0" not in tail, line
        assert tail.index("m6") < tail.index("m2"), line


def test_a_single_mtu_warning_ends_cleanly():
    w = pl.warnings_for([_row("a"), _row("b", lo=0.5)], [], 10)
    assert len(w) == 1 and w[0].endswith("worst b 0.50-1.20 l0"), w
