"""Read ``nmsctl decompose`` setups (``<nmsctlDecompose>``).

A setup names one or more grids (each an EMG file, the muscle, optional layout, channels,
bad channels and time range) and the decomposition parameters: global ``<parameters>`` that
each grid's own ``<parameters>`` can override. Every path resolves against the setup file's
folder. All problems found (schema, missing files, duplicate names, out-of-range values) are
reported at once, each with file:line and the element.

Channel numbers in ``<channels>`` and ``<badChannels>`` count from 1, as on the adapter and in
OTBiolab+ (``12 40``, ranges ``1-32``, separated by spaces or commas).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from nmsctl.check import MAX_EMG_CHANNELS, check_name, input_file_problem, parse_number, short_text, unique_names
from nmsctl.errors import Issue, SetupError
from nmsctl.setup.xml import children, once, parse_xml, resolve, suggestion, text, validate
from nmsctl.specs import DECOMPOSER_DEFAULTS

__all__ = ["DecomposeSetup", "GridSpec", "read_decompose_setup", "parse_channel_list", "PARAMETERS",
           "TEMPLATE", "parameters_from_options"]


def _auto_or(kind):
    def conv(v):
        return None if v == "auto" else kind(v)
    return conv


def _bool(v):
    return v in ("true", "1")


def _powerline(v):
    return v if v in ("auto", "none") else _finite(v)


def _threshold(v):
    return v if v == "auto" else _finite(v)


def _finite(v: str) -> float:
    """float() that refuses NaN and infinity (a ValueError, reported as 'not valid here')."""
    x = float(v)
    if not math.isfinite(x):
        raise ValueError(v)
    return x


#: XML element -> (Decomposer parameter, converter, check or None, what the check requires)
PARAMETERS = {
    "bandLow": ("band_low", _finite, lambda v: v >= 0, ">= 0 Hz"),
    "bandHigh": ("band_high", _finite, lambda v: v > 0, "> 0 Hz"),
    "powerLine": ("powerline", _powerline, lambda v: v in ("auto", "none") or 0 < v < 1000, "auto, none or a frequency in Hz"),
    "badChannelDetection": ("bad_channels", lambda v: "auto" if _bool(v) else "none", None, ""),
    "extensionFactor": ("extension_factor", _auto_or(int), lambda v: v is None or 1 <= v <= 200, "auto or 1..200"),
    "extensionTarget": ("extension_target", int, lambda v: 16 <= v <= 10000, "16..10000"),
    "whiteningThreshold": ("whitening_threshold", _threshold, lambda v: v == "auto" or v >= 0, "auto or >= 0"),
    "contrast": ("contrast", str, None, ""),
    "maxSources": ("max_sources", int, lambda v: 1 <= v <= 10000, "1..10000"),
    "batchSize": ("batch_size", int, lambda v: 1 <= v <= 256, "1..256"),
    "maxIterations": ("max_iter", int, lambda v: 1 <= v <= 10000, "1..10000"),
    "tolerance": ("tol", _finite, lambda v: 0 < v < 0.1, "in (0, 0.1)"),
    "fixedPointStride": ("fixed_point_stride", int, lambda v: 1 <= v <= 16, "1..16"),
    "refineIterations": ("refine_iter", int, lambda v: 0 <= v <= 1000, "0..1000"),
    "minDistance": ("min_distance_s", _finite, lambda v: 0.001 <= v <= 0.2, "0.001..0.2 s"),
    "silThreshold": ("sil_threshold", _finite, lambda v: 0 < v < 1, "in (0, 1)"),
    "silThresholdRegular": ("sil_threshold_regular", _finite, lambda v: 0 < v < 1, "in (0, 1)"),
    "maxCovRegular": ("max_cov_regular", _finite, lambda v: v >= 0, ">= 0"),
    "searchSilThreshold": ("search_sil_threshold", _finite, lambda v: 0 < v < 1, "in (0, 1)"),
    "minDischarges": ("min_discharges", int, lambda v: v >= 2, ">= 2"),
    "duplicateRoa": ("duplicate_roa", _finite, lambda v: 0 < v <= 1, "in (0, 1]"),
    "duplicateTolerance": ("duplicate_tolerance_s", _finite, lambda v: 0 <= v <= 0.01, "0..0.01 s"),
    "duplicateMaxLag": ("duplicate_max_lag_s", _finite, lambda v: 0 <= v <= 0.2, "0..0.2 s"),
    "deflation": ("deflation", str, None, ""),
    "deflationLags": ("deflation_lags", _auto_or(int), lambda v: v is None or 0 <= v <= 200, "auto or 0..200"),
    "patience": ("patience", int, lambda v: v >= 1, ">= 1"),
    "finalIterations": ("final_iter", int, lambda v: v >= 1, ">= 1"),
    "templateHalfWidth": ("template_window_s", _finite, lambda v: 0.002 <= v <= 0.2, "0.002..0.2 s"),
    "precision": ("dtype", str, None, ""),
    "threads": ("n_threads", lambda v: "auto" if v == "auto" else int(v), lambda v: v == "auto" or 1 <= v <= 1024, "auto or 1..1024"),
}
_XML_OF = {p: x for x, (p, _, _, _) in PARAMETERS.items()}


@dataclass(eq=False)
class GridSpec:
    """One grid of a decomposition setup."""

    name: str
    muscle: str
    file: Path
    fmt: str | None = None
    fs: float | None = None
    select: str | None = None
    layout: dict = field(default_factory=dict)   # code/rows/columns/ied as given
    channels: list | None = None                  # 0-based
    bad_channels: list = field(default_factory=list)  # 0-based
    time_range: tuple | None = None
    parameters: dict = field(default_factory=dict)    # Decomposer keyword arguments
    line: int | None = None
    lines: dict = field(default_factory=dict)


@dataclass(eq=False)
class DecomposeSetup:
    """A validated decomposition setup."""

    path: Path | None
    grids: list
    results_dir: Path
    write_openhdemg: bool = True
    write_sources: bool = True
    parameters: dict = field(default_factory=dict)  # the global <parameters>
    input_files: list = field(default_factory=list)
    description: str = ""


def parse_channel_list(value: str, *, path=None, line=None, element="channels", issues=None) -> list[int]:
    """``"1-4, 9 12"`` -> ``[0, 1, 2, 3, 8, 11]`` (channel numbers from 1 -> 0-based indices)."""
    out = []
    own = issues is None
    issues = [] if own else issues
    for tok in re.split(r"[\s,;]+", value.strip()):
        if not tok:
            continue
        m = re.fullmatch(r"(\d+)(?:\s*[-:]\s*(\d+))?", tok)
        if not m:
            issues.append(Issue(path, line, element, f"'{tok}' is not a channel number or range (write e.g. 12 or 1-32; channels count from 1)"))
            continue
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) else a
        if a < 1 or b < a:
            issues.append(Issue(path, line, element, f"'{tok}': channels count from 1 and ranges go upwards (e.g. 1-32)"))
            continue
        if b > MAX_EMG_CHANNELS:
            issues.append(Issue(path, line, element, f"'{short_text(tok, 40)}': channel numbers go up to "
                                f"{MAX_EMG_CHANNELS}; give the channels of the recording"))
            continue
        out.extend(range(a - 1, b))
    out = [c - 1 for c in unique_names([c + 1 for c in out], "channel", path=path, line=line, element=element,
                                       issues=issues)]
    if own and issues:
        raise SetupError(issues)
    return out


def _read_parameters(el, path, issues) -> dict:
    params = {}
    seen = {}
    for c in el:
        if not isinstance(c.tag, str):
            continue
        tag = c.tag
        if tag in seen:
            issues.append(Issue(path, c.sourceline, tag, f"given twice in <parameters> (first at line {seen[tag]}); keep one"))
            continue
        seen[tag] = c.sourceline
        name, conv, check, need = PARAMETERS[tag]
        try:
            v = conv(text(c))
        except ValueError:
            issues.append(Issue(path, c.sourceline, tag, f"'{text(c)}' is not valid here ({need})"))
            continue
        if check is not None and not check(v):
            issues.append(Issue(path, c.sourceline, tag, f"{text(c)} is out of range: must be {need}"))
            continue
        params[name] = v
    return params


def _check_band(params, path, line, issues):
    lo = params.get("band_low", DECOMPOSER_DEFAULTS["band_low"])
    hi = params.get("band_high", DECOMPOSER_DEFAULTS["band_high"])
    if not lo < hi:
        issues.append(Issue(path, line, "bandLow", f"bandLow {lo:g} Hz must be below bandHigh {hi:g} Hz"))


_ELEMENTS = sorted(set(PARAMETERS) | {"description", "resultsDirectory", "writeOpenhdemg", "writeSources",
                                      "parameters", "grid", "file", "layout", "channels", "badChannels", "timeRange"})


def _better_suggestion(issue: Issue) -> Issue:
    """libxml2 lists only some of the allowed elements; suggest from all of ours instead."""
    if issue.message.startswith("unknown or misplaced element") and issue.element and issue.element not in _ELEMENTS:
        hint = suggestion(issue.element, _ELEMENTS)
        if hint:
            return Issue(issue.path, issue.line, issue.element, f"unknown or misplaced element{hint}")
    return issue


def read_decompose_setup(path, *, results_dir=None) -> DecomposeSetup:
    """Read and validate a decomposition setup.

    Parameters
    ----------
    path : str or Path
        The ``<nmsctlDecompose>`` XML file.
    results_dir : str or Path, optional
        Overrides ``<resultsDirectory>`` (the CLI's ``-o``).

    Raises
    ------
    SetupError
        Listing every problem found, each with file:line.
    """
    path = Path(path)
    tree = parse_xml(path)
    root = tree.getroot()
    if root.tag != "nmsctlDecompose":
        hint = suggestion(root.tag, ["nmsctlDecompose"])
        if root.tag == "nmsctlRun":
            hint += " (this is a run setup: use 'nmsctl run')"
        raise SetupError.at(path, root.sourceline, root.tag,
                            f"not a decomposition setup: the root element must be <nmsctlDecompose>{hint}")
    issues = validate(tree, "nmsctl_decompose.xsd", path)
    if issues:
        raise SetupError([_better_suggestion(i) for i in issues])
    desc_el = once(root, "description", path, issues)
    res_el = once(root, "resultsDirectory", path, issues)
    oh_el = once(root, "writeOpenhdemg", path, issues)
    src_el = once(root, "writeSources", path, issues)
    par_el = once(root, "parameters", path, issues)
    global_params = _read_parameters(par_el, path, issues) if par_el is not None else {}
    if par_el is not None:
        _check_band(global_params, path, par_el.sourceline, issues)
    results = text(res_el) if res_el is not None else "results"
    results_path = Path(results_dir) if results_dir is not None else resolve(path, results or "results")
    grids = []
    names = {}
    inputs = []
    for g in children(root, "grid"):
        spec = _read_grid(g, path, issues, global_params)
        if spec is None:
            continue
        check_name(spec.name, "grid name", path=path, line=g.sourceline, element="grid", issues=issues)
        if spec.muscle != spec.name:
            check_name(spec.muscle, "muscle name", path=path, line=g.sourceline, element="grid", issues=issues)
        if spec.name in names:
            issues.append(Issue(path, g.sourceline, "grid", f"grid name '{spec.name}' used twice (also line "
                                f"{names[spec.name]}); names must be unique (they name the outputs)"))
        names[spec.name] = g.sourceline
        grids.append(spec)
        inputs.append(spec.file)
    if not children(root, "grid"):
        issues.append(Issue(path, root.sourceline, "nmsctlDecompose", "no <grid> given; add at least one "
                            "(<grid name=\"...\" muscle=\"...\"><file>emg.mat</file></grid>)"))
    if issues:
        raise SetupError(issues)
    return DecomposeSetup(path=path, grids=grids, results_dir=results_path,
                          write_openhdemg=_bool(text(oh_el)) if oh_el is not None else True,
                          write_sources=_bool(text(src_el)) if src_el is not None else True,
                          parameters=global_params, input_files=inputs,
                          description=text(desc_el) if desc_el is not None else "")


def _read_grid(el, path, issues, global_params) -> GridSpec | None:
    name = el.get("name")
    muscle = el.get("muscle") or name
    lines = {}
    f_el = once(el, "file", path, issues, required=True)
    file = None
    fmt = fs = select = None
    if f_el is not None:
        lines["file"] = f_el.sourceline
        if not text(f_el):
            issues.append(Issue(path, f_el.sourceline, "file", "empty file name; give the EMG file's path"))
        else:
            file = resolve(path, text(f_el))
            problem = input_file_problem("EMG file", text(f_el), file)
            if problem:
                issues.append(Issue(path, f_el.sourceline, "file", problem))
            elif f_el.get("format") is None and file.suffix.lower() not in (".mat", ".h5", ".hdf5", ".hdf", ".csv", ".txt",
                                                                            ".otb+"):
                issues.append(Issue(path, f_el.sourceline, "file", f"cannot tell the format of '{file.name}' from its "
                                    "extension; add format=\"otb-mat\", \"otb+\", \"hdf5\" or \"csv\""))
        fmt = f_el.get("format")
        if f_el.get("fs") is not None:
            fs = parse_number(f_el.get("fs"), "fs", path=path, line=f_el.sourceline, element="file", issues=issues)
            if fs is not None and not fs > 0:
                issues.append(Issue(path, f_el.sourceline, "file", f"fs=\"{f_el.get('fs')}\" must be a positive sampling rate in Hz"))
        select = f_el.get("select")
        suffix = Path(text(f_el)).suffix.lower()
        kind = fmt or ("otb-mat" if suffix == ".mat" else "otb+" if suffix == ".otb+" else
                       "hdf5" if suffix in (".h5", ".hdf5", ".hdf") else "csv" if suffix in (".csv", ".txt") else None)
        if select is not None and kind in ("hdf5", "csv"):  # only OTBiolab+ files hold several grids
            issues.append(Issue(path, f_el.sourceline, "file", f"select=\"{select}\" picks a grid of a multi-grid "
                                f"OTBiolab+ .mat file, but this file is {kind} (one grid): it would be ignored; "
                                "remove it"))
    layout = {}
    l_el = once(el, "layout", path, issues)
    if l_el is not None:
        lines["layout"] = l_el.sourceline
        for k in ("code", "rows", "columns", "ied"):
            if l_el.get(k) is not None:
                layout[k] = l_el.get(k)
        if ("rows" in layout) != ("columns" in layout):
            issues.append(Issue(path, l_el.sourceline, "layout", "give both rows and columns (or a grid code)"))
        elif "rows" in layout and all(layout[k].strip().isdigit() for k in ("rows", "columns")):
            size = int(layout["rows"]) * int(layout["columns"])
            if size > MAX_EMG_CHANNELS:
                issues.append(Issue(path, l_el.sourceline, "layout", f"rows x columns = {size} electrodes; a grid "
                                    f"has at most {MAX_EMG_CHANNELS}: give the grid's rows and columns"))
        ied = (parse_number(layout["ied"], "ied", path=path, line=l_el.sourceline, element="layout", issues=issues)
               if "ied" in layout else None)
        if ied is not None and not ied > 0:
            issues.append(Issue(path, l_el.sourceline, "layout", f"ied=\"{layout['ied']}\" must be a positive distance in mm"))
        if "code" in layout:
            from nmsctl.io.emg import KNOWN_GRIDS

            if layout["code"].upper() not in KNOWN_GRIDS and "rows" not in layout:
                issues.append(Issue(path, l_el.sourceline, "layout", f"unknown grid code '{layout['code']}'"
                                    f"{suggestion(layout['code'].upper(), list(KNOWN_GRIDS))} (known: "
                                    f"{', '.join(KNOWN_GRIDS)}; or give rows, columns and ied)"))
    channels = None
    c_el = once(el, "channels", path, issues)
    if c_el is not None:
        lines["channels"] = c_el.sourceline
        channels = parse_channel_list(text(c_el), path=path, line=c_el.sourceline, element="channels", issues=issues)
        if not text(c_el):
            issues.append(Issue(path, c_el.sourceline, "channels", "no channel listed"))
    bad = []
    b_el = once(el, "badChannels", path, issues)
    if b_el is not None:
        lines["badChannels"] = b_el.sourceline
        bad = parse_channel_list(text(b_el), path=path, line=b_el.sourceline, element="badChannels", issues=issues)
        if channels is not None:
            for b in bad:
                if b not in channels:
                    issues.append(Issue(path, b_el.sourceline, "badChannels", f"channel {b + 1} is not among <channels>"))
    tr = once(el, "timeRange", path, issues)
    time_range = None
    if tr is not None:
        lines["timeRange"] = tr.sourceline
        n_before = len(issues)
        time_range = tuple(parse_number(tr.get(k), k, path=path, line=tr.sourceline, element="timeRange", issues=issues)
                           for k in ("start", "end"))
        if len(issues) > n_before:
            time_range = None
        elif not (time_range[0] >= 0 and time_range[1] > time_range[0]):
            issues.append(Issue(path, tr.sourceline, "timeRange", f"start={time_range[0]:g} s must be >= 0 and before end={time_range[1]:g} s"))
    p_el = once(el, "parameters", path, issues)
    params = dict(global_params)
    if p_el is not None:
        lines["parameters"] = p_el.sourceline
        params.update(_read_parameters(p_el, path, issues))
        _check_band(params, path, p_el.sourceline, issues)
    if file is None:
        return None
    return GridSpec(name=name, muscle=muscle, file=file, fmt=fmt, fs=fs, select=select, layout=layout,
                    channels=channels, bad_channels=bad, time_range=time_range, parameters=params,
                    line=el.sourceline, lines=lines)


def parameters_from_options(options: dict) -> dict:
    """Decomposer keyword arguments from ``{xmlName: text}`` (e.g. CLI ``--param name=value``).

    Raises
    ------
    SetupError
        For unknown names (with a suggestion) and invalid values.
    """
    issues = []
    out = {}
    for k, v in options.items():
        if k not in PARAMETERS:
            issues.append(Issue(None, None, k, f"unknown parameter{suggestion(k, list(PARAMETERS))} "
                                f"(known: {', '.join(PARAMETERS)})"))
            continue
        name, conv, check, need = PARAMETERS[k]
        try:
            val = conv(str(v).strip())
        except ValueError:
            issues.append(Issue(None, None, k, f"'{v}' is not valid ({need})"))
            continue
        if name in ("contrast", "deflation", "dtype"):
            allowed = {"contrast": ["skew", "logcosh", "kurtosis", "exp"], "deflation": ["peel", "delays", "vector"],
                       "dtype": ["float32", "float64"]}[name]
            if val not in allowed:
                issues.append(Issue(None, None, k, f"'{val}' is not allowed{suggestion(val, allowed)} (allowed: {', '.join(allowed)})"))
                continue
        if check is not None and not check(val):
            issues.append(Issue(None, None, k, f"{v} is out of range: must be {need}"))
            continue
        out[name] = val
    if issues:
        raise SetupError(issues)
    return out


TEMPLATE = """<?xml version="1.0" encoding="UTF-8"?>
<!-- nmsctl decomposition setup: HD-EMG grids -> motor-unit discharges.
     Run:   nmsctl decompose this_file.xml   (option -o DIR overrides resultsDirectory;
            the check flag validates the setup and reads the files without decomposing,
            see nmsctl decompose -h)
     Paths are relative to this file's folder. Every element below is optional except <grid>
     and its <file>; the values shown are the defaults. -->
<nmsctlDecompose version="1">
  <description>What was recorded</description>
  <resultsDirectory>results</resultsDirectory>
  <!-- openhdemg-compatible JSON per grid (gzip-compressed, includes the raw EMG) -->
  <writeOpenhdemg>true</writeOpenhdemg>
  <!-- store the unit sources in decomposition.h5 (samples x units, float32) -->
  <writeSources>true</writeSources>

  <!-- Parameters for every grid; a grid's own <parameters> override them. -->
  <parameters>
    <bandLow>20</bandLow>                 <!-- band-pass, Hz -->
    <bandHigh>500</bandHigh>
    <powerLine>auto</powerLine>           <!-- auto (notch when 50/60 Hz stands out), none, or Hz -->
    <badChannelDetection>true</badChannelDetection>  <!-- leave out flat/noisy/line-dominated channels -->
    <extensionFactor>auto</extensionFactor>          <!-- auto: channels x R ~ extensionTarget -->
    <extensionTarget>1000</extensionTarget>
    <whiteningThreshold>auto</whiteningThreshold>    <!-- eigenvalues below are dropped; auto = mean of the smaller half -->
    <contrast>skew</contrast>             <!-- skew, logcosh, kurtosis, exp -->
    <maxSources>128</maxSources>          <!-- candidates tried at most -->
    <batchSize>16</batchSize>             <!-- candidates iterated together -->
    <maxIterations>25</maxIterations>     <!-- fixed-point iterations per candidate -->
    <tolerance>0.0001</tolerance>
    <fixedPointStride>2</fixedPointStride> <!-- fixed point on every n-th sample (refinement uses all) -->
    <refineIterations>10</refineIterations> <!-- CKC refinement steps (while regularity improves) -->
    <minDistance>0.02</minDistance>       <!-- s between discharges at least -->
    <silThreshold>0.9</silThreshold>      <!-- accept sources with SIL >= this -->
    <silThresholdRegular>0.9</silThresholdRegular> <!-- ... or with SIL >= this and regular discharges: -->
    <maxCovRegular>0.4</maxCovRegular>    <!-- CoV of the intervals (< 0.5 s) <= this -->
    <searchSilThreshold>0.9</searchSilThreshold> <!-- candidates peeled off during the search -->
    <minDischarges>10</minDischarges>
    <duplicateRoa>0.3</duplicateRoa>      <!-- units agreeing this much (at the best lag) are duplicates -->
    <duplicateTolerance>0.001</duplicateTolerance>   <!-- s -->
    <duplicateMaxLag>0.03</duplicateMaxLag>          <!-- s -->
    <deflation>peel</deflation>           <!-- peel (subtract found units), delays, vector -->
    <deflationLags>auto</deflationLags>   <!-- for deflation=delays: lags either side, auto = R -->
    <patience>2</patience>                <!-- stop after this many batches without a new unit -->
    <finalIterations>3</finalIterations>  <!-- re-estimation steps on the whole signal -->
    <templateHalfWidth>0.025</templateHalfWidth>     <!-- s, MUAP templates -->
    <precision>float32</precision>        <!-- of the whitened signals -->
    <threads>auto</threads>               <!-- BLAS threads; auto = cores not busy with other work -->
  </parameters>

  <grid name="vl" muscle="vastus_lateralis">
    <!-- format: otb-mat (OTBiolab+ .mat), hdf5 (/emg samples x channels, attribute fs), csv;
         fs is needed for CSV files without a time column; select picks a grid in a
         multi-grid OTBiolab+ file (number, muscle or grid code) -->
    <file format="otb-mat">recording.mat</file>
    <!-- geometry when the file has none: a known code or rows/columns/ied (mm) -->
    <!-- <layout code="GR08MM1305"/> -->
    <!-- channels count from 1; ranges allowed -->
    <!-- <channels>1-64</channels> -->
    <!-- <badChannels>12 40</badChannels> -->
    <!-- <timeRange start="2" end="30"/> -->
    <!-- <parameters><silThreshold>0.88</silThreshold></parameters> -->
  </grid>
</nmsctlDecompose>
"""
