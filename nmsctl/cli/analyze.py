"""``nmsctl analyze``: motor-unit properties, coherence and synergies of decoded units."""
from __future__ import annotations

from pathlib import Path

import click

from nmsctl.cli.common import SEED, FiniteFloat, error_boundary, info


def _range(text, what):
    from nmsctl.errors import SetupError

    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.replace(",", ":").split(":"))
    except ValueError:
        raise SetupError.at(None, None, what, f"'{text}' is not START:END in seconds (e.g. 8:24)") from None
    if not 0 <= a < b:
        raise SetupError.at(None, None, what, f"{a:g}:{b:g}: need 0 <= start < end")
    return a, b


def _unit_sets(decomposition, emg, reference):
    """(unit sets, EMG recordings by grid name or None, files read)."""
    from nmsctl.errors import SetupError
    from nmsctl.io.analysis_io import UnitSet, read_decomposition_dir
    from nmsctl.io.emg import read_emg

    inputs = []
    if reference:
        if emg is None:
            raise SetupError.at(None, None, "--reference", "needs --emg FILE (the file holding the reference decomposition)")
        rec = read_emg(emg)
        if not rec.reference:
            raise SetupError.at(Path(emg), None, None, "holds no reference decomposition; decompose it first "
                                                       "(nmsctl decompose --emg FILE -o DIR) and give DIR")
        from nmsctl.check import check_name

        muscle = check_name((rec.muscle or "reference").replace(" ", "_"), "muscle name", element="--emg")
        u = UnitSet(name=muscle, muscle=muscle, fs=rec.fs, n_samples=rec.n_samples, start_sample=0,
                    discharges=[r.astype("int64") for r in rec.reference],
                    sources=None if rec.reference_sources is None else rec.reference_sources.T,
                    grid_layout=None if rec.grid is None else rec.grid.layout,
                    ied_mm=None if rec.grid is None else rec.grid.ied_mm, source_file=str(emg))
        return [u], {u.name: rec}, [Path(emg)]
    if decomposition is None:
        raise click.UsageError("give the results directory of `nmsctl decompose` (or --emg FILE --reference)")
    sets = read_decomposition_dir(decomposition)
    d = Path(decomposition)
    inputs.append(d / "decomposition.h5" if d.is_dir() else d)
    recs = {}
    if emg is not None:
        if len(sets) > 1:
            raise SetupError.at(Path(emg), None, "--emg", f"names one file but the decomposition has {len(sets)} grids "
                                                          "(" + ", ".join(s.name for s in sets) + "); leave --emg out: "
                                                          "each grid's own file is read")
        rec = read_emg(emg)
        inputs.append(Path(emg))
        for s in sets:
            recs[s.name] = rec
    else:
        for s in sets:
            if s.source_file and Path(s.source_file).is_file():
                recs[s.name] = read_emg(s.source_file, grid=None)
                inputs.append(Path(s.source_file))
    return sets, recs, inputs


@click.group()
def analyze():
    """Analyses of decoded motor units (properties, coherence, synergies, twitches, tracking).

    \b
    nmsctl analyze units DECOMP_DIR -o OUT        rates, CoV, thresholds, MUAPs, conduction velocity
    nmsctl analyze units --emg rec.mat --reference -o OUT   the file's own reference decomposition
    nmsctl analyze coherence DECOMP_DIR -o OUT    pooled coherence within and between muscles
    nmsctl analyze synergies DECOMP_DIR -o OUT    NMF of smoothed CSTs, modules by VAF
    nmsctl analyze twitch DECOMP_DIR --properties UNITS/unit_properties.csv -o OUT
                                                  motor-unit-specific twitch activation (mu_twitch.sto)
    nmsctl analyze track DIR_A DIR_B ... -o OUT   the same units in several recordings (MUAP similarity)
    """


@analyze.command()
@click.argument("decomposition", type=click.Path(exists=True), required=False)
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True, help="Results directory.")
@click.option("--emg", type=click.Path(dir_okay=False, exists=True), default=None,
              help="EMG file (templates, force); default: the file named in the decomposition.")
@click.option("--reference", is_flag=True, help="Analyse the reference decomposition stored in --emg.")
@click.option("--mvc", type=FiniteFloat(min=0, min_open=True), default=None, help="Force that is 100 %% (default: the record's maximum).")
@click.option("--plateau", default=None, help="Steady state START:END (s); default: force >= 90 %% of its maximum.")
@click.option("--fibre-axis", type=click.Choice(["rows", "columns"]), default="rows",
              help="Fibres along the grid's rows index (default, the long side of a 13x5 grid) or its columns.")
@click.option("--max-isi", type=FiniteFloat(min=0, min_open=True), default=None, help="Leave intervals longer than this (s) out of the rates.")
@click.pass_context
@error_boundary
def units(ctx, decomposition, output, emg, reference, mvc, plateau, fibre_axis, max_isi):
    """Per-unit properties: unit_properties.csv and muap_templates.h5."""
    import numpy as np
    import pandas as pd

    from nmsctl.analysis.units import plateau_from_force, unit_properties
    from nmsctl.errors import SetupError
    from nmsctl.io.analysis_io import write_csv, write_muap_templates
    from nmsctl.io.commit import results_transaction
    from nmsctl.io.emg import GridLayout
    from nmsctl.provenance import provenance

    pl_s = _range(plateau, "--plateau")
    sets, recs, inputs = _unit_sets(decomposition, emg, reference)
    plateaus = _plateau_samples(ctx, sets, pl_s)
    prov = provenance(None, inputs, {"command_kind": "analyze units"})
    frames, templates = [], {}
    for s in sets:
        rec = recs.get(s.name)
        a = s.start_sample
        force = None if rec is None or rec.force is None else rec.force[a:a + s.n_samples]
        grid = GridLayout(np.asarray(s.grid_layout), s.ied_mm) if s.grid_layout is not None else (
            rec.grid if rec is not None else None)
        if plateaus[s.name] is not None:
            pl = plateaus[s.name]
        elif force is not None:
            pl = plateau_from_force(force, s.fs)
        else:
            pl = None
        if force is not None and mvc is None and not np.max(force) > 0:
            raise SetupError.at(None, None, "--mvc", f"the force channel's maximum over the record of grid '{s.name}' "
                                f"is {np.max(force):g} (not > 0): thresholds are % of it; give the MVC (--mvc)")
        df = unit_properties(s.local(), s.fs, emg=None if rec is None else rec.emg[a:a + s.n_samples], grid=grid,
                             force=force, mvc=mvc, plateau=pl, sources=s.sources,
                             fibre_axis=0 if fibre_axis == "rows" else 1, max_isi_s=max_isi, start_sample=a)
        templates[s.name] = df.attrs.pop("templates")
        df.insert(0, "unit", np.arange(len(df)))
        df.insert(0, "grid", s.name)  # (units are numbered per grid)
        df.insert(0, "muscle", s.muscle)
        _check_thresholds(df, s.name, mvc)
        frames.append(df)
        info(ctx, f"{s.name}: {len(df)} units")
        for line in _unit_warnings(df, s, rec, force, pl, pl_s, mvc, decomposition):
            info(ctx, f"warning: {line}")
    table = pd.concat(frames, ignore_index=True)
    with results_transaction(output, command="analyze units", inputs=inputs) as stage:
        write_csv(stage / "unit_properties.csv", table, prov)
        write_muap_templates(stage / "muap_templates.h5", templates, prov)
    info(ctx, f"wrote {output}")


def _plateau_samples(ctx, sets, pl_s) -> dict:
    """``--plateau`` (file seconds) as first/last sample of each grid's record, or None per grid.

    A window outside a grid's record is an error (it would give no plateau value); one that
    extends beyond it is cut to the record, with a warning.
    """
    from nmsctl.errors import Issue, SetupError

    out, problems = {}, []
    for s in sets:
        out[s.name] = None
        if pl_s is None:
            continue
        t0, t1 = s.start_sample / s.fs, (s.start_sample + s.n_samples) / s.fs  # (the record's end)
        if pl_s[0] >= t1 or pl_s[1] <= t0:
            problems.append(Issue(None, None, "--plateau", f"{pl_s[0]:g}:{pl_s[1]:g} s is outside the record of grid "
                                  f"'{s.name}' ({t0:g}-{t1:g} s, file time); give a window inside it"))
            continue
        if pl_s[0] < t0 or pl_s[1] > t1:
            info(ctx, f"warning: --plateau {pl_s[0]:g}:{pl_s[1]:g} s extends beyond the record of grid '{s.name}' "
                      f"({t0:g}-{t1:g} s, file time); the plateau used is {max(pl_s[0], t0):g}-{min(pl_s[1], t1):g} s")
        first = min(max(int(round(pl_s[0] * s.fs)) - s.start_sample, 0), s.n_samples - 1)
        last = min(max(int(round(pl_s[1] * s.fs)) - s.start_sample, 0), s.n_samples - 1)
        out[s.name] = (first, last)
    if problems:
        raise SetupError(problems)
    return out


#: Recruitment thresholds above this % of --mvc are an error (a unit cannot be recruited above the
#: maximal force; up to it, an MVC measured in another trial, a warning).
MAX_THRESHOLD_PCT = 150.0


def _check_thresholds(df, grid, mvc):
    """Thresholds far above 100 % of ``--mvc``: exit 2 (the MVC is not in the force channel's unit)."""
    import numpy as np

    from nmsctl.errors import SetupError

    pct = df[["rt_pct_max", "dert_pct_max"]].to_numpy()
    if mvc is not None and np.isfinite(pct).any() and np.nanmax(pct) > MAX_THRESHOLD_PCT:
        k = int(np.nanargmax(np.nanmax(pct, axis=1)))
        raise SetupError.at(None, None, "--mvc", f"{mvc:g} makes the thresholds of grid '{grid}' up to "
                            f"{np.nanmax(pct):.3g} % of it (unit {k}; force {df.rt_abs.iat[k]:.4g} at recruitment), "
                            f"more than {MAX_THRESHOLD_PCT:g} %: give the MVC in the force channel's unit")


def _unit_warnings(df, s, rec, force, pl, pl_s, mvc, decomposition) -> list[str]:
    """Why columns of a grid are empty, and the units that look implausible (counts, worst value)."""
    import numpy as np

    from nmsctl.analysis.units import FLAG_CRITERIA

    out = []
    name = f"grid '{s.name}'"
    if rec is None:
        why = f"the decomposed file {s.source_file} is not found" if s.source_file else "the decomposition names no file"
        out.append(f"{name}: no EMG ({why}; give --emg FILE): the MUAP and conduction-velocity columns are empty")
    if rec is not None and force is None:
        out.append(f"{name}: no force channel in {rec.path or 'the EMG file'}: "
                   "the recruitment thresholds (rt_*, dert_*) are empty" +
                   ("" if pl_s is not None else " and there is no plateau (give --plateau START:END for the "
                                                "plateau values)"))
        if mvc is not None:
            out.append(f"{name}: --mvc {mvc:g} is not used: there is no force channel")
    if s.sources is None and decomposition is not None:
        out.append(f"{name}: decomposition.h5 has no /{s.name}/sources (decomposed with "
                   "<writeSources>false</writeSources>?): source_lag, sil, sil_centroid and pnr_db are empty")
    pct = df["rt_pct_max"].to_numpy()
    if mvc is not None and np.isfinite(pct).any() and np.nanmax(pct) > 100.0:
        k = int(np.nanargmax(pct))
        out.append(f"{name}: {int(np.sum(pct > 100.0))} unit(s) recruited above 100 % of --mvc {mvc:g} (worst "
                   f"{pct[k]:.1f} %, unit {k}): is the MVC from this session?")
    if np.isfinite(pct).any() and np.nanmin(pct) < 0:
        k = int(np.nanargmin(pct))
        out.append(f"{name}: {int(np.sum(pct < 0))} unit(s) with a negative recruitment threshold (worst "
                   f"{pct[k]:.2f} %, unit {k}): the force channel has an offset; remove it before decomposing")
    flags = [set(f.split(";")) - {""} for f in df["flags"]]
    if any(flags):
        parts = []
        for flag, (column, op, _, _) in FLAG_CRITERIA.items():
            hit = [k for k, f in enumerate(flags) if flag in f]
            if hit:
                v = df[column].to_numpy(dtype=np.float64)[hit]
                k = hit[int(np.argmax(v) if op == ">" else np.argmin(v))]
                parts.append(f"{flag} {len(hit)} (worst {column} {df[column].iat[k]:.3g}, unit {k})")
        out.append(f"{name}: {sum(map(bool, flags))} of {len(df)} units flagged, see the flags column "
                   "(criteria in docs/analyze.md): " + ", ".join(parts))
    return out


@analyze.command()
@click.argument("decomposition", type=click.Path(exists=True))
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True, help="Results directory.")
@click.option("--window", type=FiniteFloat(min=0.05, max=60.0), default=1.0, show_default=True, help="Welch segment (s).")
@click.option("--iterations", type=click.IntRange(min=1, max=100000), default=100, show_default=True, help="Random splits averaged.")
@click.option("--group-size", type=click.IntRange(min=1), default=None, help="Units per group (default: as many as possible).")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--alpha", type=FiniteFloat(min=0, max=1, min_open=True, max_open=True), default=0.95, show_default=True, help="Confidence of the confidence level.")
@click.pass_context
@error_boundary
def coherence(ctx, decomposition, output, window, iterations, group_size, seed, alpha):
    """Pooled coherence within each muscle and between muscle pairs: coherence.csv, coherence_bands.csv."""
    import itertools

    import pandas as pd

    from nmsctl.analysis.coherence import pooled_coherence
    from nmsctl.analysis.pooling import pool_by_muscle
    from nmsctl.errors import DataFileError, Issue
    from nmsctl.io.analysis_io import read_decomposition_dir, write_csv
    from nmsctl.io.commit import results_transaction
    from nmsctl.provenance import provenance

    d = Path(decomposition)
    inputs = [d / "decomposition.h5" if d.is_dir() else d]
    # per muscle: its grids' units pooled, a unit two grids found counted once
    pools = pool_by_muscle(read_decomposition_dir(decomposition), inputs[0])
    prov = provenance(None, inputs, {"command_kind": "analyze coherence", "seed": seed})
    pairs = [(s, None) for s in pools] + list(itertools.combinations(pools, 2))
    spectra, bands = [], []
    for a, b in pairs:
        label = a.muscle if b is None else f"{a.muscle}:{b.muscle}"
        if b is None and len(a.discharges) < 2 or b is not None and min(len(a.discharges), len(b.discharges)) < 1:
            info(ctx, f"{label}: too few units, skipped")
            continue
        # between muscles: one time base (file samples) over the common span
        start = a.start_sample if b is None else max(a.start_sample, b.start_sample)
        end = a.end_sample if b is None else min(a.end_sample, b.end_sample)
        if b is not None and a.fs != b.fs:
            raise DataFileError([Issue(inputs[0], None, None, f"{label}: the muscles' grids have different sampling "
                                                              "rates; analyse them separately")])
        if end <= start:
            info(ctx, f"{label}: no common recorded span, skipped")
            continue
        ua = [x[(x >= start) & (x < end)] - start for x in a.discharges]
        ub = None if b is None else [x[(x >= start) & (x < end)] - start for x in b.discharges]
        n_units = len(ua) // 2 if ub is None else min(len(ua), len(ub))
        if group_size is not None and group_size > n_units:
            raise click.BadParameter(f"{group_size} units per group, but {label} allows at most {n_units} "
                                     "(two disjoint groups within a muscle)", param_hint="--group-size")
        if 2 * int(round(window * a.fs)) > end - start:
            # the confidence level needs at least two disjoint segments
            raise click.BadParameter(f"{window:g} s gives fewer than 2 disjoint segments of the "
                                     f"{(end - start) / a.fs:g} s record of {label} (the confidence level needs 2); "
                                     f"use at most {(end - start) / a.fs / 2:g} s", param_hint="--window")
        r = pooled_coherence(ua, end - start, a.fs, ub, group_size=group_size, n_iter=iterations, window_s=window,
                             alpha=alpha, seed=seed)
        spectra.append(pd.DataFrame({"pair": label, "frequency_hz": r.freqs, "coherence": r.coherence,
                                     "coherence_sd": r.coherence_sd, "z": r.z, "z_corrected": r.z_corrected,
                                     "confidence_level": r.confidence_level}))
        for name, v in r.bands.items():
            bands.append({"pair": label, "band": name, **v, "confidence_level": r.confidence_level,
                          "n_segments": r.n_segments, "group_size": r.group_size, "n_iter": r.n_iter,
                          "z_bias": r.z_bias})
        info(ctx, f"{label}: groups of {r.group_size}, {r.n_segments} segments, CL {r.confidence_level:.3f}, "
                  + ", ".join(f"{k} {v['area_above_cl']:.3f}" for k, v in r.bands.items()))
    if not spectra:
        raise DataFileError([Issue(inputs[0], None, None, "no muscle has 2 units (or two muscles 1 each); nothing to do")])
    with results_transaction(output, command="analyze coherence", inputs=inputs) as stage:
        write_csv(stage / "coherence.csv", pd.concat(spectra, ignore_index=True), prov)
        write_csv(stage / "coherence_bands.csv", pd.DataFrame(bands), prov)
    info(ctx, f"wrote {output}")


@analyze.command()
@click.argument("decomposition", type=click.Path(exists=True))
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True, help="Results directory.")
@click.option("--smoothing", type=FiniteFloat(min=0, max=10, min_open=True), default=0.4, show_default=True, help="Hann window of the CSTs (s).")
@click.option("--vaf", "vaf_threshold", type=FiniteFloat(min=0, max=1, min_open=True), default=0.9, show_default=True, help="VAF threshold.")
@click.option("--muscle-vaf", type=FiniteFloat(min=0, max=1), default=0.75, show_default=True, help="Per-muscle VAF threshold.")
@click.option("--rate", type=FiniteFloat(min=1, max=100000), default=100.0, show_default=True,
              help="Resample the smoothed CSTs to this rate (Hz; anti-aliased, at most the EMG rate).")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--all-ranks", is_flag=True, help="Fit every rank up to the number of muscles (the whole VAF curve); "
                                                "by default the search stops at the chosen rank.")
@click.pass_context
@error_boundary
def synergies(ctx, decomposition, output, smoothing, vaf_threshold, muscle_vaf, rate, seed, all_ranks):
    """NMF of the muscles' smoothed CSTs: synergy_weights.csv, synergy_activations.sto, synergy_vaf.csv."""
    import numpy as np
    import pandas as pd

    from nmsctl.analysis.pooling import pool_by_muscle
    from nmsctl.analysis.synergies import Synergies, resample
    from nmsctl.errors import DataFileError, Issue
    from nmsctl.excitation import cst_excitation, cumulative_spike_train
    from nmsctl.io.analysis_io import read_decomposition_dir, write_csv
    from nmsctl.io.commit import results_transaction
    from nmsctl.io.sto import write_sto
    from nmsctl.provenance import provenance

    d = Path(decomposition)
    inputs = [d / "decomposition.h5" if d.is_dir() else d]
    # one CST per muscle: its grids' units pooled, a unit two grids found counted once
    sets = pool_by_muscle(read_decomposition_dir(decomposition), inputs[0])
    start = max(s.start_sample for s in sets)
    end = min(s.end_sample for s in sets)
    fs = sets[0].fs
    problems = [Issue(inputs[0], None, None, f"muscle '{s.muscle}' is sampled at {s.fs:g} Hz, '{sets[0].muscle}' at "
                      f"{fs:g} Hz; synergies need one time base: decompose them alike") for s in sets if s.fs != fs]
    if end - start < 2 and not problems:
        problems.append(Issue(inputs[0], None, None, "the muscles' records share no common span; synergies need "
                                                     "the muscles recorded together"))
    if problems:
        raise DataFileError(problems)
    if rate > fs:
        raise click.BadParameter(f"{rate:g} Hz is above the EMG rate of {fs:g} Hz", param_hint="--rate")
    silent = [s.muscle for s in sets
              if not any(np.any((x >= start) & (x < end)) for x in s.discharges)]
    if len(silent) == len(sets):
        raise DataFileError([Issue(inputs[0], None, None, "no muscle has a discharge in the span they were recorded "
                                   "together (" + ", ".join(f"'{m}'" for m in silent) + "): nothing to factorise")])
    if silent:
        info(ctx, f"warning: {len(silent)} of {len(sets)} muscles have no discharge in the common span and are left "
                  "out of the synergies: " + ", ".join(f"'{m}'" for m in silent))
    sets = [s for s in sets if s.muscle not in silent]
    cols = []
    for s in sets:
        cst = cumulative_spike_train([x[(x >= start) & (x < end)] - start for x in s.discharges], end - start)
        cols.append(cst_excitation(cst, fs, smoothing_s=smoothing)[:, 0])
    X, true_rate = resample(np.array(cols), fs, rate)
    if abs(true_rate - rate) > 1e-9 * rate:
        info(ctx, f"resampled at {true_rate:.10g} Hz (the nearest ratio of small integers to {fs:g} Hz)")
    model = Synergies(vaf_threshold=vaf_threshold, muscle_vaf_threshold=muscle_vaf, seed=seed,
                      all_ranks=all_ranks).fit(X)
    prov = provenance(None, inputs, {"command_kind": "analyze synergies", "seed": seed, "rate_hz": repr(true_rate),
                                     "all_ranks": all_ranks})
    muscles = [s.muscle for s in sets]
    t = start / fs + np.arange(X.shape[1]) / true_rate
    with results_transaction(output, command="analyze synergies", inputs=inputs) as stage:
        w = pd.DataFrame(model.weights_, columns=[f"module{j + 1}" for j in range(model.n_modules_)])
        w.insert(0, "muscle", muscles)
        write_csv(stage / "synergy_weights.csv", w, prov)
        write_sto(stage / "synergy_activations.sto", t, model.activations_.T,
                  [f"module{j + 1}" for j in range(model.n_modules_)], name="synergy_activations", provenance=prov)
        v = pd.DataFrame({"n_modules": model.ranks_, "vaf": model.vaf_curve_,
                          "min_muscle_vaf": np.nanmin(model.muscle_vaf_curve_, axis=1),
                          "chosen": model.ranks_ == model.n_modules_})
        write_csv(stage / "synergy_vaf.csv", v, prov)
    info(ctx, f"{model.n_modules_} modules (VAF {model.vaf_:.3f}"
              + ("" if model.threshold_reached_ else f", threshold {vaf_threshold} not reached")
              + f"; ranks 1-{model.ranks_[-1]} fitted); wrote {output}")


@analyze.command()
@click.argument("decomposition", type=click.Path(exists=True))
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True, help="Results directory.")
@click.option("--properties", type=click.Path(dir_okay=False, exists=True), required=True,
              help="unit_properties.csv of `nmsctl analyze units` (recruitment thresholds rt_pct_max).")
@click.option("--exponent", type=FiniteFloat(min=0.2, max=5.0), default=1.0, show_default=True,
              help="Twitch force = (threshold / lowest threshold) ** exponent (1: force thresholds, Milner-Brown et al. 1973).")
@click.option("--no-saturation", is_flag=True, help="No Fuglevand rate saturation of the twitches.")
@click.pass_context
@error_boundary
def twitch(ctx, decomposition, output, properties, exponent, no_saturation):
    """Motor-unit-specific twitch activation per muscle: mu_twitch.sto, twitch_parameters.csv.

    mu_twitch.sto drives `nmsctl run` as <excitations type="muTwitch">.
    """
    import numpy as np
    import pandas as pd

    from nmsctl.analysis.pooling import pool_by_muscle
    from nmsctl.errors import DataFileError, Issue
    from nmsctl.excitation import motor_unit_twitch_excitation
    from nmsctl.io.analysis_io import read_decomposition_dir, read_unit_properties, write_csv
    from nmsctl.io.commit import results_transaction
    from nmsctl.io.sto import write_sto
    from nmsctl.provenance import provenance

    sets = read_decomposition_dir(decomposition)
    d = Path(decomposition)
    inputs = [d / "decomposition.h5" if d.is_dir() else d, Path(properties)]
    props = read_unit_properties(properties)  # (names as text: a grid '1' or a muscle 'NA')
    lines = dict(zip(props.index, props.attrs["lines"], strict=True))
    missing = [c for c in ("muscle", "unit", "rt_pct_max") if c not in props.columns]
    if not missing and not pd.api.types.is_numeric_dtype(props["rt_pct_max"]):
        bad = pd.to_numeric(props["rt_pct_max"], errors="coerce").isna() & props["rt_pct_max"].notna()
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise DataFileError([Issue(Path(properties), props.attrs["lines"][row], "column 'rt_pct_max'",
                                   f"{props['rt_pct_max'].iat[row]!r} is not a number")])
    if missing:
        raise DataFileError([Issue(Path(properties), 1, None, f"no column(s) {', '.join(missing)}; give the "
                                                              "unit_properties.csv of `nmsctl analyze units`")])
    fs = sets[0].fs
    if any(abs(s.fs - fs) > 1e-9 for s in sets):
        raise DataFileError([Issue(inputs[0], None, None, "grids with different sampling rates; decompose them separately")])
    start = min(s.start_sample for s in sets)
    end = max(s.start_sample + s.n_samples for s in sets)
    # per muscle: its grids' units pooled, a unit two grids found counted once (its twitch too)
    pools = pool_by_muscle(sets, inputs[0])
    by_grid = "grid" in props.columns  # (unit numbers are per grid)
    if not by_grid:
        shared = [m for m in dict.fromkeys(s.muscle for s in sets) if sum(s.muscle == m for s in sets) > 1]
        if shared:
            raise DataFileError([Issue(Path(properties), 1, None, f"no column grid, but muscle '{shared[0]}' has "
                                       "several grids (units are numbered per grid); re-run `nmsctl analyze units`")])
    discharges, labels, rts, rows = [], [], [], []
    problems = []
    for m, pool in enumerate(pools):
        for (grid, k), x in zip(pool.origins, pool.discharges):
            p = props[(props.grid == grid) if by_grid else (props.muscle == pool.muscle)]
            p = p[p.unit == k]
            rt = float(p["rt_pct_max"].iloc[0]) if len(p) == 1 else np.nan
            if len(p) != 1 or not np.isfinite(rt) or rt < 0:
                why = ("listed more than once" if len(p) > 1 else
                       "no recruitment threshold: not listed; give the unit_properties.csv of this decomposition"
                       if len(p) == 0 else
                       f"rt_pct_max = {rt:g} is negative: the force channel has an offset; remove it and re-run "
                       "`nmsctl analyze units`" if rt < 0 else
                       "no recruitment threshold; run `nmsctl analyze units` with a force channel")
                line = lines[p.index[0]] if len(p) == 1 else None
                problems.append(Issue(Path(properties), line, "column 'rt_pct_max'" if len(p) == 1 else None,
                                      f"{pool.muscle} (grid {grid}) unit {k}: {why}"))
                continue
            discharges.append(x - start)
            labels.append(m)
            rts.append(rt)
            rows.append((pool.muscle, grid, k))
    if problems:
        raise DataFileError(problems)
    exc, P, T = motor_unit_twitch_excitation(discharges, fs, end - start, rts, unit_to_muscle=labels,
                                             n_muscles=len(pools), exponent=exponent, saturation=not no_saturation)
    for m, pool in enumerate(pools):
        # thresholds spanning more than the pool's 100-fold force range: the bottom is raised
        rt_m = np.array([r for r, lab in zip(rts, labels, strict=True) if lab == m])
        if len(rt_m) and rt_m.max() > 0:
            floor = rt_m.max() / 100.0 ** (1.0 / exponent)
            low = rt_m < floor
            if low.any():
                info(ctx, f"warning: {pool.muscle}: {int(low.sum())} of {len(rt_m)} units recruited below "
                          f"{floor:.3g} % (the largest threshold / 100^(1/exponent); lowest {rt_m.min():.3g} %) get "
                          "the smallest twitch (P = 1) and the largest unit P = 100: twitch forces span at most "
                          "100-fold (Fuglevand et al. 1993)")
    prov = provenance(None, inputs, {"command_kind": "analyze twitch", "exponent": exponent,
                                     "saturation": not no_saturation})
    table = pd.DataFrame({"muscle": [r[0] for r in rows], "grid": [r[1] for r in rows], "unit": [r[2] for r in rows],
                          "rt_pct_max": rts,
                          "peak_force_rel": P, "contraction_time_s": T})
    with results_transaction(output, command="analyze twitch", inputs=inputs) as stage:
        write_sto(stage / "mu_twitch.sto", (start + np.arange(end - start)) / fs, exc, [p.muscle for p in pools],
                  name="mu_twitch", provenance=prov,
                  comments="motor-unit-specific twitch activation per muscle (sum of per-unit twitches / its maximum)")
        write_csv(stage / "twitch_parameters.csv", table, prov)
    info(ctx, f"{len(discharges)} units, {len(pools)} muscle(s); wrote {output}")


# ------------------------------------------------------------------------------ track (issue 23)
@analyze.command("track")
@click.argument("decompositions", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True, help="Results directory.")
@click.option("--threshold", type=FiniteFloat(min=0.0, max=1.0), default=0.8, show_default=True,
              help="Smallest MUAP similarity (normalised 2-D cross-correlation) of a matched pair.")
@click.option("--max-shift", type=click.IntRange(min=0, max=4), default=1, show_default=True,
              help="Largest grid displacement searched, in electrodes along each axis.")
@click.option("--max-lag", type=FiniteFloat(min=0.0, max=0.05), default=0.01, show_default=True,
              help="Largest time lag searched between two MUAPs (s).")
@click.option("--derivation", type=click.Choice(["sd", "dd", "monopolar"]), default="sd", show_default=True,
              help="Compare single or double differentials along the fibres, or monopolar MUAPs.")
@click.option("--fibre-axis", type=click.Choice(["rows", "columns"]), default="rows", show_default=True,
              help="Grid axis the fibres run along.")
@click.option("--per-unit-shift", is_flag=True,
              help="Search the grid displacement per pair of units (as openhdemg) instead of one for all units "
                   "of two recordings.")
@click.pass_context
@error_boundary
def track(ctx, decompositions, output, threshold, max_shift, max_lag, derivation, fibre_axis, per_unit_shift):
    """Follow units across decompositions of the same muscle by their MUAP shapes over the grid.

    \b
    nmsctl analyze track SESSION1_DIR SESSION2_DIR [MORE...] -o OUT
    Writes tracking.csv (matched pairs and their similarity) and tracking_similarity.csv (every
    pair of units); one summary line per pair of recordings.
    """
    import pandas as pd

    from nmsctl.analysis.tracking import grid_templates, track_units
    from nmsctl.errors import SetupError
    from nmsctl.io.analysis_io import write_csv
    from nmsctl.io.commit import results_transaction
    from nmsctl.io.tracking_io import read_template_sets
    from nmsctl.provenance import provenance

    sets = read_template_sets(decompositions)
    if len(sets) < 2:
        raise SetupError.at(None, None, "DECOMPOSITIONS", f"{len(sets)} grid in {', '.join(decompositions)}: give two "
                                                          "or more decompositions (or one with several grids)")
    grids = [grid_templates(s.templates, s.layout, derivation=derivation, fibre_axis=fibre_axis) for s in sets]
    lag = int(round(max_lag * sets[0].fs))
    pairs, mats = track_units(grids, threshold=threshold, max_shift=max_shift, max_lag=lag,
                              common_shift=not per_unit_shift)
    inputs = list(dict.fromkeys(s.path for s in sets))
    prov = provenance(None, inputs, {"command_kind": "analyze track", "threshold": threshold, "max_shift": max_shift,
                                     "max_lag_s": max_lag, "derivation": derivation, "fibre_axis": fibre_axis,
                                     "common_shift": not per_unit_shift})
    fs = sets[0].fs
    table = pd.DataFrame({
        "recording_a": [sets[p.a].label for p in pairs], "unit_a": [p.unit_a for p in pairs],
        "recording_b": [sets[p.b].label for p in pairs], "unit_b": [p.unit_b for p in pairs],
        "similarity": [round(p.similarity, 6) for p in pairs], "lag_ms": [1000.0 * p.lag_samples / fs for p in pairs],
        "shift_rows": [p.shift_rows for p in pairs], "shift_columns": [p.shift_columns for p in pairs]},
        columns=["recording_a", "unit_a", "recording_b", "unit_b", "similarity", "lag_ms", "shift_rows", "shift_columns"])
    rows = [(sets[a].label, i, sets[b].label, j, float(m[i, j]))
            for (a, b), m in mats.items() for i in range(m.shape[0]) for j in range(m.shape[1])]
    full = pd.DataFrame(rows, columns=["recording_a", "unit_a", "recording_b", "unit_b", "similarity"])
    with results_transaction(output, command="analyze track", inputs=inputs) as stage:
        write_csv(stage / "tracking.csv", table, prov)
        write_csv(stage / "tracking_similarity.csv", full, prov)
    for (a, b), m in mats.items():
        got = [p for p in pairs if p.a == a and p.b == b]
        med = f", similarity median {float(pd.Series([p.similarity for p in got]).median()):.3f}" if got else ""
        if got and not per_unit_shift:
            med += f", grid displaced by {got[0].shift_rows:+d} rows, {got[0].shift_columns:+d} columns"
        info(ctx, f"{sets[a].label} ({m.shape[0]} units) - {sets[b].label} ({m.shape[1]} units): "
                  f"{len(got)} matched at >= {threshold:g}{med}")
    info(ctx, f"wrote {output}")
