"""Setup -> recordings -> decompositions: the steps ``nmsctl decompose`` runs, as functions."""
from __future__ import annotations

import logging
import time
from contextlib import contextmanager

from nmsctl.decomposition.estimator import Decomposer
from nmsctl.errors import DataFileError, InputError, Issue, SetupError
from nmsctl.io.decomposition_out import GridDecomposition
from nmsctl.io.emg import GridLayout, read_emg, select_channels

__all__ = ["load_grid", "check_grid", "decompose_grid", "decompose_setup", "layout_from_spec",
           "mark_duplicates_between_grids"]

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


@contextmanager
def _quiet(enabled: bool):
    """The decomposition log's warnings held back (restored on exit) when ``enabled``."""
    level = log.level
    if enabled:
        log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)


def decompose_setup(setup, progress=None, load_only: bool = False):
    """Load (and decompose, unless ``load_only``) every grid of a setup.

    Every grid is read and checked first, so that the problems of all grids are reported at once
    and before any decomposition (each file is then read a second time, when its turn comes,
    rather than all of them being held in memory).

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

    Raises
    ------
    InputError
        With every problem of every grid (a :class:`SetupError` or :class:`DataFileError` when
        they are all of that kind).
    """
    issues, kinds, recs = [], set(), []
    rates: dict = {}  # muscle -> (grid name, fs) of its first grid
    for spec in setup.grids:
        try:
            rec = load_grid(spec, setup.path)
            with _quiet(not load_only):  # (the decomposition says the same again)
                check_grid(spec, rec, setup.path)
        except InputError as exc:
            issues += exc.issues
            kinds.add(type(exc))
            continue
        first = rates.setdefault(spec.muscle, (spec.name, rec.fs))
        if rec.fs != first[1]:  # its CST sums the grids sample by sample
            issues.append(Issue(setup.path, spec.line, "grid", f"grid '{spec.name}' of muscle '{spec.muscle}' is sampled "
                                f"at {rec.fs:g} Hz, grid '{first[0]}' of the same muscle at {first[1]:g} Hz: one "
                                "muscle's grids are summed into one CST; resample them alike or name different muscles"))
            kinds.add(SetupError)
        if load_only:
            recs.append(rec)
        del rec
    if issues:
        raise (kinds.pop() if len(kinds) == 1 else InputError)(issues)
    if load_only:
        return recs
    out = []
    for spec in setup.grids:
        t0 = time.perf_counter()
        rec = load_grid(spec, setup.path)
        cb = None
        if progress is not None:
            def cb(n_tried, n_units, _name=spec.name):
                progress(_name, f"{n_tried} candidates, {n_units} units")
        res = decompose_grid(spec, rec, setup.path, cb)
        del rec
        if progress is not None:
            progress(spec.name, f"{len(res.units)} units in {time.perf_counter() - t0:.1f} s")
        out.append(res)
    mark_duplicates_between_grids(out)
    return out


def mark_duplicates_between_grids(grids) -> None:
    """Set ``duplicate_of`` of decomposed grids: units that another grid of the same muscle also
    found (:func:`~nmsctl.decomposition.duplicates.duplicates_by_muscle`); a warning counts them.
    """
    from nmsctl.decomposition.duplicates import duplicates_by_muscle

    marks, unchecked = duplicates_by_muscle(
        [g.muscle for g in grids], [g.fs for g in grids],
        [[u.discharges + g.start_sample for u in g.units] for g in grids], [[u.sil for u in g.units] for g in grids],
        [g.decomposer.get_params() for g in grids],
        spans=[(g.start_sample, g.start_sample + g.n_samples) for g in grids])
    for g, mk in zip(grids, marks):
        g.duplicate_of = [None if m is None else (grids[m[0]].name, m[1]) for m in mk]
    for muscle in dict.fromkeys(g.muscle for g in grids):
        names = [g.name for g in grids if g.muscle == muscle]
        n_dup = sum(m is not None for g in grids if g.muscle == muscle for m in g.duplicate_of)
        if n_dup:
            log.warning("muscle %s: %d unit(s) found on more than one of its grids (%s) are counted once in its "
                        "CST (units.csv column duplicate_of)", muscle, n_dup, ", ".join(names))
    for muscle in unchecked:  # (decompose_setup refuses this before any work)
        log.warning("muscle %s: its grids have different sampling rates; units found on two of them are not "
                    "detected", muscle)
