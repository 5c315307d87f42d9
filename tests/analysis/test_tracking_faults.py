"""`nmsctl analyze track` tried as an adversary would: the same recording twice, damaged or odd
MUAP templates, extreme amplitudes.

The decompositions are written here by hand (the datasets and attributes `nmsctl decompose`
writes and the readers check), with Gaussian MUAPs placed on the grid.
"""
from __future__ import annotations

import h5py
import numpy as np
import pytest
from badinput import error_text, invoke

from nmsctl.analysis.tracking import grid_templates, muap_similarity


def write_decomposition(folder, templates, layout, *, fs=2048.0):
    """A decomposition.h5 with one grid: 10 discharges per unit, the given templates and layout."""
    folder.mkdir(parents=True, exist_ok=True)
    with h5py.File(folder / "decomposition.h5", "w") as f:
        f.attrs["format"] = "nmsctl decomposition 1"
        g = f.create_group("g1")
        g.attrs.update({"muscle": "ta", "fs": fs, "n_samples": 4096, "start_sample": 0, "source_file": "x.h5"})
        if layout is not None:
            g.attrs["grid_layout"] = np.asarray(layout, dtype=np.int64)
        n_units = templates.shape[0]
        g.create_dataset("discharge_unit", data=np.repeat(np.arange(n_units), 10))
        g.create_dataset("discharge_sample", data=np.tile(np.arange(10) * 300 + 100, n_units))
        g.create_dataset("n_discharges", data=np.full(n_units, 10))
        g.create_dataset("muap_templates", data=templates)
    return folder


def gaussian_muaps(rng, n_units, rows=8, cols=8, n_t=41):
    """(templates (units, channels, samples), layout): a MUAP at a random place of the grid per unit."""
    rr, cc = np.mgrid[0:rows, 0:cols]
    wave = np.sin(np.linspace(0, 2 * np.pi, n_t)) * np.hanning(n_t)
    t = np.zeros((n_units, rows * cols, n_t))
    for k in range(n_units):
        r0, c0 = rng.uniform(0, rows), rng.uniform(0, cols)
        amp = np.exp(-((rr - r0) ** 2 + (cc - c0) ** 2) / 3.0).ravel()
        t[k] = amp[:, None] * np.roll(wave, k)[None, :] + 0.01 * rng.standard_normal((rows * cols, n_t))
    return t, np.arange(rows * cols).reshape(rows, cols)


@pytest.fixture
def two(tmp_path, rng):
    t, lay = gaussian_muaps(rng, 5)
    a = write_decomposition(tmp_path / "A", t, lay)
    b = write_decomposition(tmp_path / "B", t[[1, 0, 3, 2, 4]] + 0.001 * rng.standard_normal(t.shape), lay)
    return a, b, t, lay


@pytest.mark.parametrize("second", ["same", "slash", "file"])
def test_the_same_decomposition_twice_is_an_error(tmp_path, two, second):
    """Every unit matches itself at similarity 1: not a tracking result but a mistyped argument."""
    a = two[0]
    other = {"same": str(a), "slash": str(a) + "/", "file": str(a / "decomposition.h5")}[second]
    error_text(*invoke("analyze", "track", a, other, "-o", tmp_path / "o"), "names the decomposition",
               "twice")
    assert not (tmp_path / "o").exists()


def test_infinite_templates_are_an_error(tmp_path, two):
    a, _, t, lay = two
    bad = t.copy()
    bad[2] = np.inf
    c = write_decomposition(tmp_path / "C", bad, lay)
    error_text(*invoke("analyze", "track", a, c, "-o", tmp_path / "o"), "muap_templates", "infinite")
    assert not (tmp_path / "o").exists()


def test_similarity_does_not_depend_on_the_amplitude_scale(rng):
    """The formula is scale-invariant; templates of 1e300 (or 1e-300) must not overflow it."""
    t, lay = gaussian_muaps(rng, 2)
    g = grid_templates(t, lay)
    ref = muap_similarity(g[0], g[1])
    for scale in (1e300, 1e-300):
        got = muap_similarity(g[0] * scale, g[1])
        assert got[0] == pytest.approx(ref[0], rel=1e-9) and got[1:] == ref[1:], scale


def test_huge_templates_are_tracked_as_any_other(tmp_path, two):
    a, b, t, lay = two
    c = write_decomposition(tmp_path / "C", t[[1, 0, 3, 2, 4]] * 1e300, lay)
    code, out = invoke("analyze", "track", a, c, "-o", tmp_path / "o")
    assert code == 0, out
    assert "5 matched" in out and "Warning" not in out, out


def test_a_layout_that_is_not_a_grid(tmp_path, two):
    a, _, t, _ = two
    c = write_decomposition(tmp_path / "C", t, np.arange(64))
    error_text(*invoke("analyze", "track", a, c, "-o", tmp_path / "o"), "attribute grid_layout",
               "is not a grid of rows and columns")
