"""Setup -> recordings -> decompositions: the steps ``nmsctl decompose`` runs, as functions."""
from __future__ import annotations

import logging
import time
from contextlib import contextmanager

from nmsctl.decomposition.estimator import Decomposer
from nmsctl.errors import DataFileError, InputError, Issue, SetupError
from nmsctl.io.decomposition_out import GridDecomposition
from nmsctl.io.emg import GridLayout, read_emg, select_channels

__all__ = ["load_grid", "check_grid", "decompose_grid", "decompose_setup", "layout_from_spec"]

log = logging.getLogger("nmsctl.decompose")


def layout_from_spec(spec_layout: dict, n_channels: int, setup_path=None, line=None) -> GridLayout | None:
    """A :class:`GridLayout` from a setup's ``<layout>`` attributes (None when empty)."""
    if not spec_layout:
        return None
    code = spec_layout.get("code")
    ied = float(spec_layout["ied"]) if "ied" in spec_layout else None
    if "rows" in spec_layout:
        rows, cols = int(spec_layout["rows"]), int(spec_layout["columns"])
        if rows * cols < n_channels:
            raise SetupError.at(setup_path, line, "layout", f"{rows} x {cols} = {rows * cols} positions for "
                                f"{n_channels} channels; fix rows/columns or select channels")
        return GridLayout.row_major(rows, cols, n_channels, ied, code)
    lay = GridLayout.from_code(code)
    if lay is None:
        raise SetupError.at(setup_path, line, "layout", f"unknown grid code '{code}'")
    if int(lay.layout.max()) + 1 != n_channels:
        raise SetupError.at(setup_path, line, "layout", f"grid {code} has {int(lay.layout.max()) + 1} electrodes "
                            f"but the file gives {n_channels} channels; select the channels or drop <layout>")
    if ied is not None:
        lay.ied_mm = ied
    return lay


def load_grid(spec, setup_path=None):
    """Read, select and crop the EMG of one :class:`~nmsctl.setup.decompose_xml.GridSpec`."""
    rec = read_emg(spec.file, fmt=spec.fmt, fs=spec.fs, grid=spec.select)
    if spec.channels is not None:
        bad = [c for c in spec.channels if c >= rec.n_channels]
        if bad:
            raise SetupError.at(setup_path, spec.lines.get("channels"), "channels",
                                f"channel {bad[0] + 1} does not exist: {spec.file.name} has {rec.n_channels} EMG channels")
        rec = select_channels(rec, spec.channels)
    lay = layout_from_spec(spec.layout, rec.n_channels, setup_path, spec.lines.get("layout"))
    if lay is not None:
        rec.grid = lay
    if spec.time_range is not None:
        start, end = spec.time_range
        if end > rec.duration_s + 0.5 / rec.fs:
            raise SetupError.at(setup_path, spec.lines.get("timeRange"), "timeRange",
                                f"end={end:g} s is past the end of {spec.file.name} ({rec.duration_s:.3f} s)")
        rec = rec.crop(start, min(end, rec.duration_s))
    return rec


def _bad_indices(spec, rec, setup_path):
    """0-based indices (into the selected channels) of the setup's bad channels."""
    if not spec.bad_channels:
        return []
    if spec.channels is not None:
        pos = {c: k for k, c in enumerate(spec.channels)}
        return [pos[b] for b in spec.bad_channels]
    out = []
    for b in spec.bad_channels:
        if b >= rec.n_channels:
            raise SetupError.at(setup_path, spec.lines.get("badChannels"), "badChannels",
                                f"channel {b + 1} does not exist: {spec.file.name} has {rec.n_channels} EMG channels")
        out.append(b)
    return out


@contextmanager
def _grid_errors(spec):
    """The estimator's input errors as data-file errors that name the grid and its file."""
    try:
        yield
    except (DataFileError, SetupError):
        raise
    except InputError as exc:
        raise DataFileError([Issue(i.path or spec.file, i.line, i.element or f"grid '{spec.name}'", i.message)
                             for i in exc.issues]) from None


def check_grid(spec, rec, setup_path=None) -> None:
    """What :func:`decompose_grid` would refuse before any work (``--check``), with the same message."""
    bad = _bad_indices(spec, rec, setup_path)
    with _grid_errors(spec):
        dec = Decomposer(**spec.parameters)
        dec.check_input(rec.emg.shape[0], rec.emg.shape[1], rec.fs, source=spec.file)
        # the run's channel selection itself (excluded, non-finite and noisy channels; at least 2 left)
        dec.select_channels(rec.emg, rec.fs, exclude=bad, channel_names=rec.channel_names, source=spec.file)


def decompose_grid(spec, rec, setup_path=None, progress=None) -> GridDecomposition:
    """Decompose one loaded grid; returns what the writers need."""
    dec = Decomposer(**spec.parameters)
    with _grid_errors(spec):
        dec.fit(rec.emg, rec.fs, exclude=_bad_indices(spec, rec, setup_path), channel_names=rec.channel_names,
                source=spec.file, progress=progress)
    force = rec.force
    return GridDecomposition(
        name=spec.name, muscle=spec.muscle, decomposer=dec, emg=rec.emg, fs=rec.fs,
        start_sample=rec.start_sample, channel_names=list(rec.channel_names),
        ied_mm=rec.grid.ied_mm if rec.grid is not None else None,
        grid_layout=rec.grid.layout if rec.grid is not None else None,
        reference_signal=force, source_file=str(spec.file),
        parameters={"grid": spec.name, "time_range": spec.time_range, "bad_channels_setup": [b + 1 for b in spec.bad_channels]},
    )


def decompose_setup(setup, progress=None, load_only: bool = False):
    """Load (and decompose, unless ``load_only``) every grid of a setup.

    Parameters
    ----------
    setup : DecomposeSetup
    progress : callable, optional
        ``progress(grid_name, message)``.
    load_only : bool
        Only read and check the files (``--check``); returns the recordings.

    Returns
    -------
    list of GridDecomposition (or of EmgRecording with ``load_only``)
    """
    out = []
    for spec in setup.grids:
        t0 = time.perf_counter()
        rec = load_grid(spec, setup.path)
        if load_only:  # --check: the channel choices, record and parameters must pass the run's checks
            check_grid(spec, rec, setup.path)
            out.append(rec)
            continue
        cb = None
        if progress is not None:
            def cb(n_tried, n_units, _name=spec.name):
                progress(_name, f"{n_tried} candidates, {n_units} units")
        res = decompose_grid(spec, rec, setup.path, cb)
        if progress is not None:
            progress(spec.name, f"{len(res.units)} units in {time.perf_counter() - t0:.1f} s")
        out.append(res)
    return out
