"""studies/knee_ceiling.py on CEINMS' test trials (issue 9): the walking knee moment can be fitted
but does not transfer from one fast walk to the other. Pins the figures quoted in the README and
the closing note (slow: 18 small calibrations, about 10-20 s)."""
from __future__ import annotations

import importlib.util
import sys

import pytest
from conftest import REPO, shared_path


@pytest.fixture(scope="module")
def lines():
    shared_path("gait-ceinms-testdata", "config", "subject.xml")
    sys.path.insert(0, str(REPO / "studies"))
    spec = importlib.util.spec_from_file_location("knee_ceiling", REPO / "studies" / "knee_ceiling.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return {(d["variant"], d["case"], d["trial"]): d for d in mod.main()}


@pytest.mark.slow
@pytest.mark.requires_data
def test_walking_knee_fits_but_does_not_transfer(lines):
    walks = ("FastWalking", "FastWalking1")
    for variant in ("default", "no_prior", "free"):
        for trial in walks:
            sib = lines[(variant, "sibling", trial)]
            # the sibling walk predicts the knee no better than ~0.6 whatever the freedom ...
            assert sib["knee"] < 0.65, sib
            # ... while the ankle transfers well
            assert sib["ankle"] > 0.9, sib
    # the freest set fits each walk's knee well in-sample: the model can represent it
    for trial in walks:
        assert lines[("free", "in_sample", trial)]["knee"] > 0.8
    pins = {("default", "in_sample", "FastWalking"): 0.614, ("default", "in_sample", "FastWalking1"): 0.693,
            ("default", "sibling", "FastWalking"): 0.465, ("default", "sibling", "FastWalking1"): 0.570,
            ("uncalibrated", "subject file", "FastWalking"): 0.545,
            ("uncalibrated", "subject file", "FastWalking1"): 0.631}
    for key, knee in pins.items():
        assert lines[key]["knee"] == pytest.approx(knee, abs=0.02), key


@pytest.mark.requires_data
def test_the_two_walks_relate_knee_emg_to_moment_differently():
    """Model-free (README / closing note): FastWalking1 has 26 % more vasti envelope per N·m of
    knee extension moment than FastWalking (56 % peak to peak), while the plantar flexors' envelope
    per N·m of plantar-flexion moment changes by -5 % (-14 %): a per-subject parameter can carry the
    ankle from one walk to the other but not the knee."""
    shared_path("gait-ceinms-testdata", "FastWalking", "emg.txt")
    spec = importlib.util.spec_from_file_location("knee_ceiling", REPO / "studies" / "knee_ceiling.py")
    sys.path.insert(0, str(REPO / "studies"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    a, b = (mod.emg_per_moment(t) for t in ("FastWalking", "FastWalking1"))
    ratio = {k: b[k] / a[k] for k in a if k.endswith(("_mean", "_peak"))}
    assert ratio["knee_extensors_mean"] == pytest.approx(1.262, abs=0.005)
    assert ratio["knee_extensors_peak"] == pytest.approx(1.558, abs=0.005)
    assert ratio["plantarflexors_mean"] == pytest.approx(0.952, abs=0.005)
    assert ratio["plantarflexors_peak"] == pytest.approx(0.864, abs=0.005)
