"""Read and write subject models: nmsctl's own model XML and CEINMS subject XML.

``read_model(path)`` looks at the root element: ``<nmsctlModel>`` is nmsctl's format
(``schemas/nmsctl_model.xsd``); ``<subject>`` is a CEINMS subject (CEINMS 0.9 layout
``mtuDefault/mtuSet/mtu/dofSet`` or CEINMS-RT layout ``muscleDefault/muscles/muscle``).
Pennation angles are stored in degrees unless ``unit="rad"`` is given; inside nmsctl they are
radians.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from lxml import etree

from nmsctl._version import __version__
from nmsctl.check import MTU_UNITS, mtu_parameter_problem, parse_number, unique_names  # noqa: F401 (MTU_UNITS re-exported)
from nmsctl.curvesets import CURVE_SET_PARAMETERS, curve_set_problem
from nmsctl.errors import Issue, SetupError
from nmsctl.model import CURVE_NAMES, DOF, MTU, MTU_PARAMETERS, Model, SplineGroup
from nmsctl.setup.xml import children, once, parse_xml, suggestion, text, validate
from nmsctl.specs import MTU_RANGES  # noqa: F401 (re-exported)

#: Defaults used when neither the MTU nor the model's defaults give a value (CEINMS' defaults).
BUILTIN_DEFAULTS = {
    "emDelay": 0.0,
    "percentageChange": 0.15,
    "damping": 0.1,
    "maxContractionVelocity": 10.0,
    "strengthCoefficient": 1.0,
}
# MTU_RANGES (admissible ranges of the MTU parameters) is shared with the calibration setup reader
#: Largest |angle| of a B-spline grid: a full turn. A knee grid of -120..10 without unit="deg" is
#: degrees read as radians (the moment arms would then be per degree, 57 times too small).
MAX_GRID_ANGLE_RAD = 2 * math.pi
#: Largest |B-spline coefficient|: coefficients are MTU lengths in metres (near the lengths at the
#: nodes; the outer ones a little beyond), and no MTU is longer than 5 m. Checked on every
#: coefficient, also those a trial never reaches (the run checks the lengths it evaluates).
MAX_SPLINE_COEFFICIENT_M = 50.0
REQUIRED_MTU = ("c1", "c2", "shapeFactor", "optimalFibreLength", "pennationAngle",
                "tendonSlackLength", "maxIsometricForce")


def read_model(path) -> Model:
    """Read a model file (nmsctl or CEINMS subject XML), validated, all problems at once.

    Raises
    ------
    SetupError
        With one line per problem: file, line, element and how to fix it.
    """
    path = Path(path)
    tree = parse_xml(path)
    root = tree.getroot()
    if root.tag == "nmsctlModel":
        return _read_nmsctl(tree, path)
    if root.tag == "subject":
        return _read_ceinms(tree, path)
    raise SetupError.at(path, root.sourceline, root.tag,
                        "not a model file: the root element must be <nmsctlModel> (nmsctl) or "
                        f"<subject> (CEINMS){suggestion(root.tag, ['nmsctlModel', 'subject'])}")


def _float(el, path, issues, what=None):
    """A finite number from an element's text (NaN, inf and text recorded as problems; NaN returned)."""
    v = parse_number(text(el), "value", path=path, line=el.sourceline, element=what or el.tag, issues=issues)
    return math.nan if v is None else v


def _attr_number(el, attr, path, issues, default=None):
    """A finite number from an attribute (``default`` when absent); NaN after a recorded problem."""
    raw = el.get(attr)
    if raw is None:
        return default
    v = parse_number(raw, f"{attr}", path=path, line=el.sourceline, element=el.tag, issues=issues)
    return math.nan if v is None else v


def _floats(s: str, el, path, issues):
    """A list of finite numbers; text, NaN and inf entries are problems (empty array returned)."""
    tokens = s.split()
    values = np.full(len(tokens), np.nan)
    for i, v in enumerate(tokens):
        if not _isnum(v):
            issues.append(Issue(path, el.sourceline, el.tag, f"'{v}' (value {i + 1}) is not a number; write a "
                                "decimal number such as 0.25"))
            return np.array([])
        values[i] = float(v)
    bad = ~np.isfinite(values)
    if bad.any():
        first = int(np.argmax(bad))
        issues.append(Issue(path, el.sourceline, el.tag, f"{int(bad.sum())} of {values.size} values are not finite "
                            f"(first: value {first + 1}, {tokens[first]!r}); give finite numbers"))
        return np.array([])
    return values


def _isnum(v):
    try:
        float(v)
        return True
    except ValueError:
        return False


def _angle(el, value: float, default_unit: str = "deg") -> float:
    unit = el.get("unit", default_unit)
    return math.radians(value) if unit == "deg" else value


def _read_curve(el, path, issues, xtag="x", ytag="y"):
    xs = once(el, xtag, path, issues, required=True)
    ys = once(el, ytag, path, issues, required=True)
    if xs is None or ys is None:
        return None
    x = _floats(text(xs), xs, path, issues)
    y = _floats(text(ys), ys, path, issues)
    if len(x) != len(y):
        issues.append(Issue(path, el.sourceline, "curve",
                            f"<{xtag}> has {len(x)} values but <{ytag}> has {len(y)}; give as many of each"))
        return None
    if len(x) < 2 or np.any(np.diff(x) <= 0):
        issues.append(Issue(path, xs.sourceline, xtag,
                            "curve x values must be at least two and strictly increasing"))
        return None
    return x, y


def _check_mtus(mtus: list[MTU], path: Path, issues: list[Issue]):
    seen = {}
    for m in mtus:
        if m.name in seen:
            issues.append(Issue(path, m.line, "mtu", f"MTU '{m.name}' defined twice (also line {seen[m.name]})"))
        seen[m.name] = m.line
        for attr, *_ in MTU_RANGES:
            problem = mtu_parameter_problem(attr, getattr(m, attr))  # NaN: reported where it was read
            if problem:
                issues.append(Issue(path, m.line, f"mtu name='{m.name}'", problem))


def _check_dofs(dofs: list[DOF], mtu_names: list[str], path: Path, issues: list[Issue]):
    known = set(mtu_names)
    names = set()
    for d in dofs:
        if d.name in names:
            issues.append(Issue(path, d.line, "dof", f"DOF '{d.name}' defined twice"))
        names.add(d.name)
        d.mtus = unique_names(d.mtus, "MTU", path=path, line=d.line, element=f"dof name='{d.name}'", issues=issues)
        for m in d.mtus:
            if m not in known:
                issues.append(Issue(path, d.line, f"dof name='{d.name}'",
                                    f"MTU '{m}' is not in the MTU set{suggestion(m, mtu_names)}"))
        if not d.mtus:
            issues.append(Issue(path, d.line, f"dof name='{d.name}'", "lists no MTUs"))


def _read_nmsctl(tree, path: Path) -> Model:
    issues = validate(tree, "nmsctl_model.xsd", path)
    if issues:
        raise SetupError(issues)
    root = tree.getroot()
    defaults = dict(BUILTIN_DEFAULTS)
    curves: dict = {}
    curve_set, activation = "ceinms", "exponential"
    curve_set_line = None
    curve_params: dict = {}
    d_el = once(root, "defaults", path, issues)
    default_lines = {}
    seen_defaults: dict = {}
    if d_el is not None:
        for c in d_el:
            if not isinstance(c.tag, str):
                continue
            key = (c.tag, c.get("name")) if c.tag == "curve" else (c.tag, None)
            if key in seen_defaults:
                shown = f"curve name='{c.get('name')}'" if c.tag == "curve" else c.tag
                issues.append(Issue(path, c.sourceline, shown, f"given twice in <defaults> (first at line "
                                    f"{seen_defaults[key]}); keep one"))
                continue
            seen_defaults[key] = c.sourceline
            if c.tag == "curve":
                parsed = _read_curve(c, path, issues)
                if parsed is not None:
                    curves[c.get("name")] = parsed
            elif c.tag == "curveSet":
                curve_set = text(c)
                curve_set_line = c.sourceline
            elif c.tag == "curveParameters":
                for q in c:
                    if isinstance(q.tag, str):
                        curve_params[q.tag] = (_float(q, path, issues), q.sourceline)
            elif c.tag == "activation":
                activation = text(c)
            else:
                v = _float(c, path, issues)
                defaults[c.tag] = _angle(c, v) if c.tag == "pennationAngle" else v
                default_lines[c.tag] = c.sourceline
    curve_parameters = _check_curve_parameters(curve_set, curve_set_line, curve_params, d_el, path, issues)
    mtus = []
    set_el = once(root, "mtuSet", path, issues, required=True)
    for el in children(set_el, "mtu") if set_el is not None else []:
        values = {}
        for c in el:
            if not isinstance(c.tag, str):
                continue
            if c.tag in values:
                issues.append(Issue(path, c.sourceline, c.tag, f"given twice for MTU '{el.get('name')}'"))
            v = _float(c, path, issues)
            values[c.tag] = _angle(c, v) if c.tag == "pennationAngle" else v
        merged = {**defaults, **values}
        missing = [k for k in REQUIRED_MTU if k not in merged]
        if missing:
            issues.append(Issue(path, el.sourceline, f"mtu name='{el.get('name')}'",
                                "missing " + ", ".join(f"<{k}>" for k in missing)
                                + " (give them in the <mtu> or in <defaults>)"))
            continue
        mtus.append(MTU(name=el.get("name"), line=el.sourceline,
                        **{MTU_PARAMETERS[k]: merged[k] for k in MTU_PARAMETERS}))
    _check_mtus(mtus, path, issues)
    dofs = []
    dof_el = once(root, "dofSet", path, issues, required=True)
    for el in children(dof_el, "dof") if dof_el is not None else []:
        mt = once(el, "mtus", path, issues)
        dofs.append(DOF(name=el.get("name"), mtus=text(mt).split() if mt is not None else [], line=el.sourceline))
    _check_dofs(dofs, [m.name for m in mtus], path, issues)
    groups = []
    kin = once(root, "kinematics", path, issues)
    for g in children(kin, "bsplines") if kin is not None else []:
        group = _read_spline_group(g, path, issues, [m.name for m in mtus])
        if group is not None:
            groups.append(group)
    _check_spline_coverage(groups, dofs, {m.name for m in mtus}, path, issues)
    if issues:
        raise SetupError(issues)
    prov = {}
    p_el = once(root, "provenance", path, [])
    if p_el is not None:
        prov = {i.get("key"): text(i) for i in children(p_el, "item")}
    desc = once(root, "description", path, [])
    return Model(name=root.get("name", path.stem), mtus=mtus, dofs=dofs, curves=curves,
                 curve_set=curve_set, activation=activation, spline_groups=groups, path=path,
                 source_format="nmsctl", description=text(desc) if desc is not None else "",
                 provenance=prov, curve_parameters=curve_parameters)


def _check_curve_parameters(curve_set, curve_set_line, given, d_el, path, issues) -> dict[str, float]:
    """Parameters of the selected curve set: each must belong to it, and the set must build."""
    allowed = CURVE_SET_PARAMETERS.get(curve_set, {})
    out = {}
    for name, (value, line) in given.items():
        if name not in allowed:
            owners = [k for k, v in CURVE_SET_PARAMETERS.items() if name in v]
            fix = (f"it is a parameter of curve set '{owners[0]}'; change <curveSet> or remove it"
                   if owners else "remove it")
            listed = f" (its parameters: {', '.join(allowed)})" if allowed else " (it takes none)"
            issues.append(Issue(path, line, name, f"not a parameter of curve set '{curve_set}'{listed}; {fix}"))
        elif not math.isnan(value):
            out[name] = value
    if len(out) == len(given):
        problem = curve_set_problem(curve_set, out)
        if problem:
            line = curve_set_line or (d_el.sourceline if d_el is not None else None)
            issues.append(Issue(path, line, "curveParameters", problem))
    return out


def _read_spline_group(g, path, issues, mtu_names):
    grids = children(g, "grid")
    if not grids:
        issues.append(Issue(path, g.sourceline, "bsplines", "needs at least one <grid dof=... min=... max=... nodes=...>"))
        return None
    if len(grids) > 4:
        issues.append(Issue(path, g.sourceline, "bsplines", f"{len(grids)} grids: at most 4 DOFs per spline"))
        return None
    names, lower, upper, nodes = [], [], [], []
    for gr in grids:
        n_bad = len(issues)
        lo, hi = _attr_number(gr, "min", path, issues), _attr_number(gr, "max", path, issues)
        if len(issues) > n_bad:
            return None
        if gr.get("unit", "rad") == "deg":
            lo, hi = math.radians(lo), math.radians(hi)
        n = int(gr.get("nodes"))
        if max(abs(lo), abs(hi)) > MAX_GRID_ANGLE_RAD:
            raw = f"{gr.get('min')} to {gr.get('max')}"
            issues.append(Issue(path, gr.sourceline, "grid", f"DOF '{gr.get('dof')}': the grid {raw} "
                                f"{'degrees' if gr.get('unit', 'rad') == 'deg' else 'rad'} goes beyond a full turn "
                                f"(|angle| <= {MAX_GRID_ANGLE_RAD:.4g} rad); grids are in radians unless unit=\"deg\": "
                                "add unit=\"deg\" if these are degrees, or give radians"))
            return None
        if not hi > lo or n < 2:
            issues.append(Issue(path, gr.sourceline, "grid", f"needs min < max and nodes >= 2 (got min={gr.get('min')}, max={gr.get('max')}, nodes={n})"))
            return None
        names.append(gr.get("dof"))
        lower.append(lo)
        upper.append(hi)
        nodes.append(n)
    shape = tuple(n + 2 for n in nodes)
    size = int(np.prod(shape))
    coefs, mtus, rms, max_l, max_r = [], [], [], [], []
    for m in children(g, "mtu"):
        name = m.get("name")
        if name not in mtu_names:
            issues.append(Issue(path, m.sourceline, "mtu", f"spline for '{name}', which is not in the MTU set{suggestion(name, mtu_names)}"))
            continue
        c = _floats(text(m), m, path, issues)
        big = np.flatnonzero(np.abs(c) > MAX_SPLINE_COEFFICIENT_M)
        if big.size:
            k = int(big[np.argmax(np.abs(c[big]))])
            issues.append(Issue(path, m.sourceline, f"mtu name='{name}'",
                                f"B-spline coefficient {k + 1} of {c.size} is {c[k]:.4g}, beyond +-{MAX_SPLINE_COEFFICIENT_M:g} m "
                                f"({big.size} such coefficient{'s' if big.size > 1 else ''}); they are MTU lengths in "
                                "metres: fix the coefficients (or re-import the model)"))
        if c.size != size:
            issues.append(Issue(path, m.sourceline, f"mtu name='{name}'",
                                f"{c.size} coefficients, but the grid {'x'.join(map(str, nodes))} nodes needs "
                                f"{'x'.join(map(str, shape))} = {size}"))
            continue
        mtus.append(name)
        coefs.append(c.reshape(shape))
        rms.append(float(m.get("rmsError", "nan")))
        max_l.append(float(m.get("maxError", "nan")))
        max_r.append(float(m.get("maxMomentArmError", "nan")))
    if not mtus:
        return None
    return SplineGroup(dofs=tuple(names), lower=np.array(lower), upper=np.array(upper),
                       n_nodes=np.array(nodes), mtus=mtus, coefficients=np.array(coefs),
                       fit_rms_error=np.array(rms), line=g.sourceline,
                       fit_max_error=np.array(max_l), fit_max_moment_arm_error=np.array(max_r))


def _check_spline_coverage(groups, dofs, known_mtus, path, issues):
    if not groups:
        return
    where = {}
    for g in groups:
        for m in g.mtus:
            if m in where:
                issues.append(Issue(path, g.line, "bsplines", f"MTU '{m}' has a spline in two groups (also line {where[m].line})"))
            where[m] = g
    for d in dofs:
        for m in d.mtus:
            g = where.get(m)
            if m not in known_mtus:
                continue  # reported by _check_dofs
            if g is None:
                issues.append(Issue(path, d.line, f"dof name='{d.name}'", f"MTU '{m}' spans this DOF but has no B-spline in <kinematics>"))
            elif d.name not in g.dofs:
                issues.append(Issue(path, g.line, "bsplines", f"MTU '{m}' spans DOF '{d.name}' but its spline grid has only {', '.join(g.dofs)}; add a <grid dof=\"{d.name}\" .../>"))


def _first(element, tags):
    """The first child whose tag is one of ``tags`` (CEINMS 0.9 and CEINMS-RT spell them differently)."""
    for tag in tags:
        found = children(element, tag)
        if found:
            return found[0]
    return None


# --- CEINMS subject XML -------------------------------------------------------------------

_CEINMS_TAGS = {  # CEINMS-RT spellings -> CEINMS 0.9 spellings
    "C1": "c1", "C2": "c2", "optimalFiberLength": "optimalFibreLength",
}


def _read_ceinms(tree, path: Path) -> Model:
    root = tree.getroot()
    issues: list[Issue] = []
    default_el = _first(root, ("mtuDefault", "muscleDefault"))
    if default_el is None:
        issues.append(Issue(path, root.sourceline, "subject", "CEINMS subject without <mtuDefault> (or <muscleDefault>)"))
    defaults = dict(BUILTIN_DEFAULTS)
    curves = {}
    if default_el is not None:
        for c in default_el:
            if not isinstance(c.tag, str):
                continue
            if c.tag in ("curve", "Curve"):
                n_el = once(c, "name", path, issues, required=True)
                parsed = _read_curve(c, path, issues, "xPoints", "yPoints")
                if n_el is not None and parsed is not None:
                    name = text(n_el)
                    if name not in CURVE_NAMES:
                        issues.append(Issue(path, n_el.sourceline, "name", f"unknown curve '{name}'{suggestion(name, CURVE_NAMES)}"))
                    curves[name] = parsed
            elif c.tag in ("emDelay", "percentageChange", "damping", "maxContractionVelocity"):
                defaults[c.tag] = _float(c, path, issues)
    set_el = _first(root, ("mtuSet", "muscles"))
    mtus = []
    if set_el is None:
        issues.append(Issue(path, root.sourceline, "subject", "CEINMS subject without <mtuSet> (or <muscles>)"))
    for el in (c for c in (set_el if set_el is not None else []) if isinstance(c.tag, str)):
        values, name = {}, None
        for c in el:
            if not isinstance(c.tag, str):
                continue
            tag = _CEINMS_TAGS.get(c.tag, c.tag)
            if tag == "name":
                name = text(c)
            elif tag in MTU_PARAMETERS:
                v = _float(c, path, issues)
                values[tag] = _angle(c, v, "deg") if tag == "pennationAngle" else v
            else:
                issues.append(Issue(path, c.sourceline, c.tag, f"unknown MTU parameter{suggestion(c.tag, list(MTU_PARAMETERS) + ['name'])}"))
        if name is None:
            issues.append(Issue(path, el.sourceline, el.tag, "MTU without <name>"))
            continue
        merged = {**defaults, **values}
        missing = [k for k in REQUIRED_MTU if k not in merged]
        if missing:
            issues.append(Issue(path, el.sourceline, f"mtu '{name}'", "missing " + ", ".join(f"<{k}>" for k in missing)))
            continue
        mtus.append(MTU(name=name, line=el.sourceline, **{MTU_PARAMETERS[k]: merged[k] for k in MTU_PARAMETERS}))
    _check_mtus(mtus, path, issues)
    dofs = []
    dof_set = _first(root, ("dofSet", "DoFs"))
    if dof_set is None:
        issues.append(Issue(path, root.sourceline, "subject", "CEINMS subject without <dofSet> (or <DoFs>)"))
    for el in (c for c in (dof_set if dof_set is not None else []) if isinstance(c.tag, str)):
        n_el = once(el, "name", path, issues, required=True)
        m_el = _first(el, ("mtuNameSet", "muscleSequence"))
        if m_el is None:
            issues.append(Issue(path, el.sourceline, el.tag, "missing <mtuNameSet> (or <muscleSequence>)"))
        if n_el is not None and m_el is not None:
            dofs.append(DOF(name=text(n_el), mtus=text(m_el).split(), line=el.sourceline))
    _check_dofs(dofs, [m.name for m in mtus], path, issues)
    if issues:
        raise SetupError(issues)
    return Model(name=path.stem, mtus=mtus, dofs=dofs, curves=curves, path=path,
                 source_format="ceinms", description=f"CEINMS subject {path.name}",
                 provenance=_ceinms_provenance(root))


def _ceinms_provenance(root) -> dict:
    """The provenance nmsctl wrote into a CEINMS subject (``<!-- key: value -->`` comments after
    ``<!-- written by nmsctl ... -->``, :func:`model_to_ceinms_xml`); empty for other subjects.
    """
    prov: dict = {}
    ours = False
    for node in root:
        if isinstance(node.tag, str):
            break  # nmsctl writes them before <mtuDefault>
        if not isinstance(node, etree._Comment):
            continue
        body = (node.text or "").strip()
        if body.startswith("written by nmsctl"):
            ours = True
        elif ours and ": " in body:
            key, value = body.split(": ", 1)
            prov[key] = value
    return prov


# --- writing ------------------------------------------------------------------------------

def _fmt(v: float) -> str:
    return repr(float(v))


def model_to_xml(model: Model, provenance: dict | None = None) -> bytes:
    """Serialise ``model`` as nmsctl model XML (pennation in degrees, angles of grids in rad)."""
    root = etree.Element("nmsctlModel", name=model.name, version="1")
    root.addprevious(etree.Comment(f" written by nmsctl {__version__} "))
    if model.description:
        etree.SubElement(root, "description").text = model.description
    prov = {**model.provenance, **(provenance or {})}
    if prov:
        p = etree.SubElement(root, "provenance")
        for k, v in prov.items():
            etree.SubElement(p, "item", key=k).text = str(v)
    d = etree.SubElement(root, "defaults")
    etree.SubElement(d, "curveSet").text = model.curve_set
    if model.curve_parameters:
        cp = etree.SubElement(d, "curveParameters")
        for name, value in model.curve_parameters.items():
            etree.SubElement(cp, name).text = _fmt(value)
    etree.SubElement(d, "activation").text = model.activation
    for name, (x, y) in model.curves.items():
        c = etree.SubElement(d, "curve", name=name)
        etree.SubElement(c, "x").text = " ".join(_fmt(v) for v in x)
        etree.SubElement(c, "y").text = " ".join(_fmt(v) for v in y)
    ms = etree.SubElement(root, "mtuSet")
    for m in model.mtus:
        e = etree.SubElement(ms, "mtu", name=m.name)
        for tag, attr in MTU_PARAMETERS.items():
            v = getattr(m, attr)
            if tag == "pennationAngle":
                etree.SubElement(e, tag, unit="deg").text = _fmt(math.degrees(v))
            else:
                etree.SubElement(e, tag).text = _fmt(v)
    ds = etree.SubElement(root, "dofSet")
    for dof in model.dofs:
        e = etree.SubElement(ds, "dof", name=dof.name)
        etree.SubElement(e, "mtus").text = " ".join(dof.mtus)
    if model.spline_groups:
        k = etree.SubElement(root, "kinematics")
        for g in model.spline_groups:
            ge = etree.SubElement(k, "bsplines")
            for i, dof in enumerate(g.dofs):
                etree.SubElement(ge, "grid", dof=dof, min=_fmt(g.lower[i]), max=_fmt(g.upper[i]),
                                 nodes=str(int(g.n_nodes[i])), unit="rad")
            for i, name in enumerate(g.mtus):
                attrs = {"name": name}
                for key, values in (("rmsError", g.fit_rms_error), ("maxError", g.fit_max_error),
                                    ("maxMomentArmError", g.fit_max_moment_arm_error)):
                    if values is not None and np.isfinite(values[i]):
                        attrs[key] = f"{values[i]:.3e}"
                ge_m = etree.SubElement(ge, "mtu", **attrs)
                ge_m.text = " ".join(repr(float(v)) for v in np.ravel(g.coefficients[i]))
    return etree.tostring(root.getroottree(), pretty_print=True, xml_declaration=True, encoding="UTF-8")


def write_model(model: Model, path, provenance: dict | None = None) -> None:
    """Write ``model`` as nmsctl model XML, atomically."""
    from nmsctl.io.atomic import atomic_write

    data = model_to_xml(model, provenance)
    with atomic_write(path, "wb") as fh:
        fh.write(data)


def model_to_ceinms_xml(model: Model, provenance: dict | None = None) -> bytes:
    """Serialise ``model`` as a CEINMS 0.9 subject XML (pennation in degrees).

    Per-MTU ``percentageChange`` (which CEINMS only has as a default) is written inside each
    ``<mtu>`` when the MTUs differ; nmsctl reads it back, CEINMS would ignore it. The provenance
    is written as ``<!-- key: value -->`` comments, which nmsctl reads back too.

    Raises
    ------
    ValueError
        For a model with another curve set than CEINMS' (or curve parameters): a CEINMS subject
        file has no way to say so, and the curves would be lost without a word.
    """
    if model.curve_set != "ceinms" or model.curve_parameters:
        raise ValueError(f"model '{model.name}' uses the curve set '{model.curve_set}'"
                         + (f" with parameters {model.curve_parameters}" if model.curve_parameters else "")
                         + "; a CEINMS subject file can only hold CEINMS' curves: write it in nmsctl's format")
    root = etree.Element("subject")
    prov = {**model.provenance, **(provenance or {})}
    root.append(etree.Comment(f" written by nmsctl {__version__} "))
    for k, v in prov.items():
        root.append(etree.Comment(f" {k}: {str(v).replace('--', '- -')} "))
    d = etree.SubElement(root, "mtuDefault")
    first = model.mtus[0]
    shared = {tag: getattr(first, attr) for tag, attr in (("emDelay", "em_delay"), ("percentageChange", "percentage_change"),
                                                          ("damping", "damping"))
              if all(getattr(m, attr) == getattr(first, attr) for m in model.mtus)}
    for tag, v in shared.items():
        etree.SubElement(d, tag).text = _fmt(v)
    for name, (x, y) in model.curves.items():
        c = etree.SubElement(d, "curve")
        etree.SubElement(c, "name").text = name
        etree.SubElement(c, "xPoints").text = " ".join(_fmt(v) for v in x)
        etree.SubElement(c, "yPoints").text = " ".join(_fmt(v) for v in y)
    ms = etree.SubElement(root, "mtuSet")
    for m in model.mtus:
        e = etree.SubElement(ms, "mtu")
        etree.SubElement(e, "name").text = m.name
        for tag, attr in MTU_PARAMETERS.items():
            if tag in shared:
                continue
            v = getattr(m, attr)
            etree.SubElement(e, tag).text = _fmt(math.degrees(v) if tag == "pennationAngle" else v)
    ds = etree.SubElement(root, "dofSet")
    for dof in model.dofs:
        e = etree.SubElement(ds, "dof")
        etree.SubElement(e, "name").text = dof.name
        etree.SubElement(e, "mtuNameSet").text = " ".join(dof.mtus)
    return etree.tostring(root.getroottree(), pretty_print=True, xml_declaration=True, encoding="UTF-8")


def write_model_like_source(model: Model, path, provenance: dict | None = None) -> None:
    """Write ``model`` in the format it was read from (nmsctl or CEINMS subject), atomically."""
    from nmsctl.io.atomic import atomic_write

    data = (model_to_ceinms_xml(model, provenance) if model.source_format == "ceinms"
            else model_to_xml(model, provenance))
    with atomic_write(path, "wb") as fh:
        fh.write(data)
