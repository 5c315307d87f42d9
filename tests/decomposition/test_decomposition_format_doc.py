"""docs/decompose.md documents the whole decomposition.h5 format: every attribute and dataset
`nmsctl decompose` writes is in its table, with the type and shape the file has, and the table
lists nothing the writer does not write."""
from __future__ import annotations

import re

import h5py
import numpy as np
import pytest
from analyze_cases import decompose, write_recording
from conftest import REPO


def documented() -> dict:
    """``{name: (type, shape)}`` from the table of the section "`decomposition.h5` format"."""
    text = (REPO / "docs" / "decompose.md").read_text()
    section = text.split("### `decomposition.h5` format", 1)[1].split("\n#", 1)[0]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"^\| `([^`]+)` \|([^|]*)\|([^|]*)\|", line)
        if m:
            rows[m.group(1)] = (m.group(2).strip(), m.group(3).strip())
    return rows


def written(path) -> dict:
    """``{name: value or dataset}`` of everything in the file, named as the table names it."""
    out = {}
    with h5py.File(path) as f:
        for k, v in f.attrs.items():
            out["/@provenance:<key>" if k.startswith("provenance:") else f"/@{k}"] = v
        for g in f.values():
            for k, v in g.attrs.items():
                out[f"/<grid>/@{k}"] = v
            for k, ds in g.items():
                out[f"/<grid>/{k}"] = (ds.dtype, ds.shape)
                for a, v in ds.attrs.items():
                    out[f"/<grid>/{k}/@{a}"] = v
        g = next(iter(f.values()))
        sizes = {"n_units": len(g["n_discharges"]), "n_samples": int(g.attrs["n_samples"]),
                 "n_channels": g["muap_templates"].shape[1], "n_used": len(g["channels_used"]),
                 "K": int(g.attrs["n_components"]), "R": int(g.attrs["extension_factor"]),
                 "n_discharges": len(g["discharge_sample"]), "grid_layout": g.attrs["grid_layout"].shape,
                 "n_t": g["muap_templates"].shape[2]}
    return out, sizes


def type_of(v) -> str:
    if isinstance(v, tuple):  # a dataset: (dtype, shape)
        dtype = v[0]
        return "str" if h5py.check_string_dtype(dtype) is not None else dtype.name
    if isinstance(v, str):
        return "str"
    a = np.asarray(v)
    return "str" if a.dtype.kind in "OU" else a.dtype.name


def shape_of(doc_shape, s):
    """The documented shape as a tuple of this file's sizes."""
    n_t = s["n_t"]
    table = {"": (), "(n_units,)": (s["n_units"],), "(n_channels,)": (s["n_channels"],), "(n_used,)": (s["n_used"],),
             "(n_discharges total,)": (s["n_discharges"],), "(rows, columns)": s["grid_layout"],
             "(K, n_units)": (s["K"], s["n_units"]), "(n_used · R, n_units)": (s["n_used"] * s["R"], s["n_units"]),
             "(n_units, n_channels, 2·half + 1)": (s["n_units"], s["n_channels"], n_t),
             "(n_units, n_samples)": (s["n_units"], s["n_samples"])}
    assert doc_shape in table, f"the test does not know the documented shape {doc_shape!r}"
    return table[doc_shape]


@pytest.fixture(scope="module")
def decomposition(tmp_path_factory):
    """A real `nmsctl decompose` result with every optional entry (grid layout, channel names,
    sources)."""
    root = tmp_path_factory.mktemp("format")
    return decompose(write_recording(root / "rec.h5", duration_s=6.0), root / "dec") / "decomposition.h5"


def test_every_written_name_is_documented_with_its_type_and_shape(decomposition):
    doc = documented()
    files, sizes = written(decomposition)
    assert len(doc) > 30
    undocumented = sorted(set(files) - set(doc))
    assert not undocumented, f"docs/decompose.md does not list {undocumented}"
    not_written = sorted(set(doc) - set(files))
    assert not not_written, f"docs/decompose.md lists {not_written}, which the writer does not write"
    for name, v in files.items():
        typ, shape = doc[name]
        assert type_of(v) == typ, f"{name}: the file has {type_of(v)}, the doc says {typ}"
        got = v[1] if isinstance(v, tuple) else np.shape(v)
        assert tuple(got) == tuple(shape_of(shape, sizes)), f"{name}: the file has shape {got}, the doc says {shape}"


def test_an_undocumented_attribute_is_caught(decomposition, tmp_path):
    """The check above is not vacuous: an extra attribute fails it."""
    import shutil

    copy = tmp_path / "d.h5"
    shutil.copy(decomposition, copy)
    with h5py.File(copy, "a") as f:
        next(iter(f.values())).attrs["new_thing"] = 1
    files, _ = written(copy)
    assert "/<grid>/@new_thing" in set(files) - set(documented())
