"""The acceptance rule of decomposed units and the search's peel threshold (issue 23)."""
from __future__ import annotations

import pytest

from nmsctl.decomposition import DEFAULTS, Decomposer
from nmsctl.errors import InputError


@pytest.mark.parametrize("sil, cov, accepted", [
    (0.90, 5.0, True),      # SIL at the threshold: accepted whatever its regularity
    (0.95, 0.77, True),     # an irregular unit with a clear source (as openhdemg's reference unit 0)
    (0.87, 0.30, True),     # below 0.9 but regular
    (0.87, 0.40, True),     # at the CoV bound
    (0.87, 0.41, False),
    (0.85, 0.10, True),
    (0.849, 0.10, False),   # below the lower SIL bound
    (0.87, float("inf"), False),  # fewer than three intervals: no regularity to speak of
])
def test_acceptance_rule(sil, cov, accepted):
    # the rule with its lower bound switched on (the default 0.9 leaves it off)
    assert Decomposer(sil_threshold_regular=0.85).accepts(sil, cov) is accepted


def test_the_default_accepts_sil_0_9_only():
    d = Decomposer()
    assert d.accepts(0.9, 5.0) and not d.accepts(0.899, 0.1)


def test_acceptance_rule_follows_its_parameters():
    d = Decomposer(sil_threshold=0.92, sil_threshold_regular=0.88, max_cov_regular=0.2)
    assert d.accepts(0.92, 1.0) and not d.accepts(0.91, 0.25) and d.accepts(0.88, 0.2) and not d.accepts(0.879, 0.0)


def test_defaults_of_the_rule():
    assert (DEFAULTS["sil_threshold"], DEFAULTS["sil_threshold_regular"], DEFAULTS["max_cov_regular"],
            DEFAULTS["search_sil_threshold"]) == (0.9, 0.9, 0.4, 0.9)


@pytest.mark.parametrize("kwargs, needle", [
    ({"sil_threshold_regular": 1.2}, "silThresholdRegular"),
    ({"max_cov_regular": -0.1}, "maxCovRegular"),
    ({"search_sil_threshold": 0.0}, "searchSilThreshold"),
])
def test_rule_parameters_are_checked(kwargs, needle):
    with pytest.raises(InputError, match=needle):
        Decomposer(**kwargs).check_input(20480, 8, 2048.0)
