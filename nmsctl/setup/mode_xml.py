"""The ``<mode>`` element of a run setup and CEINMS' execution XML (read as it is).

``<mode type="hybrid">`` (or ``<mode file="execution_hybrid.xml"/>``, a CEINMS execution file,
whose values the children of ``<mode>`` override) selects a closed-loop mode; see
:mod:`nmsctl.closedloop` for the objective. Problems go to the caller's ``issues`` list so that
the run setup reports everything at once.
"""
from __future__ import annotations

from pathlib import Path

from nmsctl.check import check_range, parse_number, path_length_problem, short_text, unique_names
from nmsctl.errors import Issue, SetupError
from nmsctl.model import ModeSpec
from nmsctl.setup.xml import children, once, parse_xml, resolve, suggestion, text

MODE_KINDS = ("openLoop", "staticOptimisation", "emgAssisted", "hybrid", "synergyExtrapolation")
_CEINMS_TENDON = {"stiff": "stiff", "equilibriumElastic": "elastic", "integrationElastic": "elastic"}
#: CEINMS' alpha, beta, gamma as its hybrid objective uses them (MinTorqueTrackEMGs)
_CEINMS_WEIGHTS = {"alpha": "moment_weight", "beta": "tracking_weight", "gamma": "excitation_weight"}


def _names(el, path, issues) -> list[str]:
    """The MTU names of a list element (each once: :func:`nmsctl.check.unique_names`)."""
    if el is None:
        return []
    return unique_names(text(el), "MTU", path=path, line=el.sourceline, element=el.tag, issues=issues)


def read_ceinms_execution(path) -> tuple[ModeSpec, dict]:
    """Read a CEINMS execution XML (``<execution>``) into a :class:`ModeSpec`.

    ``NMSmodel/type`` is ``openLoop`` or ``hybrid`` (alpha, beta, gamma, trackedMuscles,
    predictedMuscles); ``NMSmodel/tendon`` and ``NMSmodel/activation`` are returned for
    comparison with the run setup. The per-frame algorithm (simulated annealing), online/offline,
    samplingFrequency, elaboratedDoFs and logging are recorded in ``ModeSpec.ignored``: nmsctl
    solves every frame exactly (see :mod:`nmsctl.closedloop`) at the kinematic frames.

    Returns
    -------
    (ModeSpec, dict)
        The mode and ``{"tendon": ..., "activation": ...}`` (None where absent).

    Raises
    ------
    SetupError
        Every problem found, with file:line.
    """
    spec, settings, _ = _read_ceinms_execution(path)
    return spec, settings


def _read_ceinms_execution(path) -> tuple[ModeSpec, dict, dict]:
    """:func:`read_ceinms_execution`, and the lines of alpha, beta and gamma (``{tag: line}``)."""
    path = Path(path)
    root = parse_xml(path).getroot()
    issues: list[Issue] = []
    if root.tag != "execution":
        raise SetupError.at(path, root.sourceline, root.tag, "not a CEINMS execution file (root <execution>)"
                            f"{suggestion(root.tag, ['execution'])}")
    spec = ModeSpec(source=path, line=root.sourceline)
    settings = {"tendon": None, "activation": None}
    lines = {}
    nms = once(root, "NMSmodel", path, issues, required=True)
    if nms is not None:
        typ = once(nms, "type", path, issues, required=True)
        kinds = [c for c in (typ if typ is not None else []) if isinstance(c.tag, str)]
        if typ is not None and len(kinds) != 1:
            issues.append(Issue(path, typ.sourceline, "type", "needs exactly one of <openLoop/> or <hybrid>"))
        for k in kinds[:1]:
            if k.tag == "openLoop":
                spec.kind = "openLoop"
            elif k.tag == "hybrid":
                spec.kind = "hybrid"
                for tag, attr in _CEINMS_WEIGHTS.items():
                    el = once(k, tag, path, issues, required=True)
                    if el is not None:
                        lines[tag] = el.sourceline
                        v = parse_number(text(el), f"<{tag}>", path=path, line=el.sourceline, element=tag,
                                         issues=issues)
                        if v is not None and check_range(v, f"<{tag}>", 0.0, path=path, line=el.sourceline,
                                                         element=tag, issues=issues) is not None:
                            setattr(spec, attr, v)
                tr = once(k, "trackedMuscles", path, issues)
                pr = once(k, "predictedMuscles", path, issues)
                spec.tracked = _names(tr, path, issues)
                spec.predicted = _names(pr, path, issues)
                for c in k:
                    if isinstance(c.tag, str) and c.tag == "algorithm":
                        spec.ignored.append("hybrid/algorithm (nmsctl's per-frame solver is used)")
            else:
                issues.append(Issue(path, k.sourceline, k.tag, f"unknown model type <{k.tag}>"
                                    f"{suggestion(k.tag, ['openLoop', 'hybrid'])}; use <openLoop/> or <hybrid>"))
        for tag, table in (("tendon", _CEINMS_TENDON), ("activation", {"exponential": "exponential",
                                                                     "piecewise": "piecewise"})):
            el = once(nms, tag, path, issues)
            if el is None:
                continue
            opts = [c for c in el if isinstance(c.tag, str)]
            if len(opts) != 1 or opts[0].tag not in table:
                issues.append(Issue(path, el.sourceline, tag, f"needs one of {', '.join('<' + t + '/>' for t in table)}"))
            else:
                settings[tag] = table[opts[0].tag]
    for tag in ("online", "offline", "samplingFrequency", "elaboratedDoFs", "logging"):
        if children(root, tag):
            spec.ignored.append(tag)
    if issues:
        raise SetupError(issues)
    return spec, settings, lines


def read_mode_element(root, path: Path, issues: list[Issue], model, *, tendon: str, activation: str):
    """The ``<mode>`` of a run setup (None when absent: open loop); problems go to ``issues``.

    Parameters
    ----------
    root : lxml element
        ``<nmsctlRun>``.
    path : Path
        The setup file (for messages and relative paths).
    model : Model or None
        To check the MTU lists.
    tendon, activation : str
        The run setup's choices, compared with a CEINMS execution file's.
    """
    el = once(root, "mode", path, issues)
    if el is None:
        return None
    spec = ModeSpec(line=el.sourceline)
    exe_lines = {}
    if el.get("file") is not None:
        exe = resolve(path, el.get("file"))
        reason = path_length_problem(exe)
        if reason:
            issues.append(Issue(path, el.sourceline, "mode", f"CEINMS execution file '{short_text(el.get('file'))}': {reason}"))
            return None
        if not exe.is_file():
            issues.append(Issue(path, el.sourceline, "mode", f"CEINMS execution file '{el.get('file')}' not found "
                                f"(looked for {exe})"))
            return None
        try:
            spec, settings, exe_lines = _read_ceinms_execution(exe)
        except SetupError as e:
            issues.extend(e.issues)
            return None
        spec.line = el.sourceline
        for what, ours in (("tendon", tendon), ("activation", activation)):
            theirs = settings[what]
            if theirs is not None and theirs != ours:
                issues.append(Issue(path, el.sourceline, "mode", f"{exe.name} asks for a {theirs} {what} but this "
                                    f"setup runs {ours}; set <{what}>{theirs}</{what}> (or edit {exe.name})"))
    kind = el.get("type")
    if kind is not None:
        if kind not in MODE_KINDS:
            issues.append(Issue(path, el.sourceline, "mode", f"type '{kind}' is not a mode{suggestion(kind, MODE_KINDS)}; "
                                f"use one of {', '.join(MODE_KINDS)}"))
            return None
        spec.kind = kind
    elif el.get("file") is None:
        issues.append(Issue(path, el.sourceline, "mode", f"give type=\"...\" (one of {', '.join(MODE_KINDS)}) "
                            "or file=\"CEINMS execution XML\""))
        return None

    def number(tag, low=0.0, high=None, low_open=False):
        c = once(el, tag, path, issues)
        if c is None:
            return None
        v = parse_number(text(c), f"<{tag}>", path=path, line=c.sourceline, element=tag, issues=issues)
        if v is None:
            return None
        return check_range(v, f"<{tag}>", low, high, low_open=low_open, path=path, line=c.sourceline,
                           element=tag, issues=issues)

    for tag, attr in (("momentWeight", "moment_weight"), ("trackingWeight", "tracking_weight"),
                      ("excitationWeight", "excitation_weight")):
        v = number(tag)
        if v is not None:
            setattr(spec, attr, v)
    if spec.kind != "openLoop" and spec.moment_weight == 0:
        # every closed-loop mode exists to follow the recorded moments: without the moment term
        # the synthesised excitations go to their lower bound and the adjusted ones stay recorded
        mw = once(el, "momentWeight", path, [])
        where = ((path, mw.sourceline, "momentWeight", "momentWeight = 0") if mw is not None
                 else (spec.source, exe_lines.get("alpha"), "alpha", "alpha = 0 (CEINMS' moment weight)"))
        issues.append(Issue(where[0], where[1], where[2], f"{where[3]} leaves the joint moments out of the closed-loop "
                            f"objective, so mode '{spec.kind}' tracks nothing (all weights 0 make every excitation "
                            "optimal); give momentWeight > 0 (1 is the default)"))
    v = number("maxAdjustment", 0.0, 1.0, low_open=True)
    if v is not None:
        spec.max_adjustment = v
    s = number("synergies", 1.0, 64.0)
    if s is not None:
        if s != int(s):
            issues.append(Issue(path, el.sourceline, "synergies", f"{s:g} is not a whole number of synergies"))
        spec.synergies = int(s)
    b = once(el, "excitationBounds", path, issues)
    if b is not None:
        bounds = []
        for att, default in (("lower", "0"), ("upper", "1")):
            v = parse_number(b.get(att, default), att, path=path, line=b.sourceline, element="excitationBounds",
                             issues=issues)
            if v is not None:
                v = check_range(v, att, 0.0, 1.0, path=path, line=b.sourceline, element="excitationBounds",
                                issues=issues)
            bounds.append(v)
        lo, hi = bounds
        if lo is not None and hi is not None:
            if not lo < hi:
                issues.append(Issue(path, b.sourceline, "excitationBounds", f"lower={lo:g} must be below upper={hi:g}"))
            spec.lower, spec.upper = lo, hi
    for tag, attr in (("trackedMTUs", "tracked"), ("predictedMTUs", "predicted")):
        c = once(el, tag, path, issues)
        if c is not None:
            setattr(spec, attr, _names(c, path, issues))
    if model is not None:
        known = model.mtu_names
        for attr, what in (("tracked", "tracked"), ("predicted", "predicted")):
            for name in getattr(spec, attr) or []:
                if name not in known:
                    where = spec.source.name if spec.source is not None and el.find(f"{attr}MTUs") is None else path.name
                    issues.append(Issue(path, el.sourceline, "mode", f"{what} MTU '{name}' (in {where}) is not in the "
                                        f"model{suggestion(name, known)}"))
        both = set(spec.tracked or []) & set(spec.predicted or [])
        if both:
            issues.append(Issue(path, el.sourceline, "mode", f"MTUs both tracked and predicted: {', '.join(sorted(both))}; "
                                "list each in one of the two"))
    return spec
