"""studies/loto_variants.py: a declared round builds the setup it meant when it ran, whatever the
shipped default became afterwards (needs ../shared/data; no calibration is run)."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from conftest import REPO, shared_path

from nmsctl.pipeline import curve_set
from nmsctl.setup.model_xml import read_model


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("loto_variants", REPO / "studies" / "loto_variants.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def bases(tool):
    shared_path("gait-ceinms-testdata", "config", "subject.xml")
    return tool.read_bases()


def _fv_deviation_ratio(model, subject):
    v = np.linspace(-1.0, 1.0, 201)
    full, got = curve_set(subject).force_velocity(v), curve_set(model).force_velocity(v)
    dev = np.abs(full - 1.0) > 1e-3
    return np.unique(np.round((got[dev] - 1.0) / (full[dev] - 1.0), 12))


@pytest.mark.requires_data
def test_rounds_mean_what_they_meant_when_they_ran(tool, bases):
    subject = read_model(bases["loto"].model.path)
    names = lambda s: [p.name for p in s.steps[0].parameters]  # noqa: E731
    # round 8: kappa 0.5 of the subject's curve (not 0.5 of the shipped setup's already halved one)
    s = tool.variant_setup(bases, tool.ROUND8[0])
    assert _fv_deviation_ratio(s.model, subject).tolist() == [0.5]
    assert s.model.provenance["forceVelocityScale"] == "0.5" and s.force_velocity_scale == 0.5
    assert names(s).count("maxContractionVelocity") == 1 and names(s).count("damping") == 1
    s = tool.variant_setup(bases, tool.ROUND8[1])
    assert _fv_deviation_ratio(s.model, subject).tolist() == [0.0]
    assert "maxContractionVelocity" not in names(s) and all(m.damping == 0 for m in s.model.mtus)
    # round 7: the round-6 default (full curve, fixed velocity) plus each addition once
    s = tool.variant_setup(bases, tool.ROUND7[0])
    assert _fv_deviation_ratio(s.model, subject).tolist() == [1.0]
    assert "maxContractionVelocity" not in names(s) and "damping" not in names(s)
    s = tool.variant_setup(bases, tool.ROUND7[3])
    assert names(s).count("maxContractionVelocity") == 1 and names(s).count("damping") == 1
    # rounds before 6: CEINMS' c1/c2 range; round 6 its own
    c1 = lambda s: next((p.lo, p.hi) for p in s.steps[0].parameters if p.name == "c1")  # noqa: E731
    assert c1(tool.variant_setup(bases, tool.ROUND5[0])) == (-0.95, -0.05)
    assert c1(tool.variant_setup(bases, tool.ROUND6[0])) == (-0.995, -0.05)
    # round 9 is against the shipped (round-8) default
    s = tool.variant_setup(bases, tool.ROUND9[0])
    assert _fv_deviation_ratio(s.model, subject).tolist() == [0.5]


@pytest.mark.requires_data
def test_rounds_10_11_build_what_they_declare_and_typos_are_refused(tool, bases):
    """"relative_bounds" and "only" (rounds 10-11): a misspelled parameter or MTU used to be
    ignored silently (the variant ran as the default, or without that MTU, and was scored as the
    variant); it is refused before any calibration."""
    from nmsctl.calibration.parameters import ParameterSpace

    tsl = lambda s: next(p for p in s.steps[0].parameters if p.name == "tendonSlackLength")  # noqa: E731
    p = tsl(tool.variant_setup(bases, tool.ROUND10[1]))
    assert (p.lo, p.hi, p.mode, p.sharing) == (0.95, 1.05, "relative", "single")
    assert "tendonSlackLength" not in [q.name for q in tool.variant_setup(bases, tool.ROUND10[3]).steps[0].parameters]
    s = tool.variant_setup(bases, tool.ROUND11[0])
    space = ParameterSpace(s.model.subset(s.steps[0].dofs), s.steps[0].parameters)
    assert [lab for lab in space.labels if lab.startswith("tendonSlackLength")] == [
        f"tendonSlackLength[{m}]" for m in tool.ANKLE_MTUS]
    for cfg, needle in (({"base": "loto", "relative_bounds": {"tendonSlackLenght": [0.95, 1.05]}}, "tendonSlackLenght"),
                        ({"base": "loto", "bounds": {"emDelay": [0.0, 0.1]}}, "emDelay"),
                        ({"base": "loto", "only": {"tendonSlackLength": ["sol_r", "soleus_r"]}}, "soleus_r"),
                        ({"base": "loto", "only": {"optimalFibreLength": ["sol_r"]}}, "optimalFibreLength")):
        with pytest.raises(ValueError, match=needle):
            tool.variant_setup(bases, cfg)
