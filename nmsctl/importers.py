"""Build nmsctl models from OpenSim models and from CEINMS-RT subjects.

:func:`import_osim` turns an ``.osim`` file into a :class:`~nmsctl.model.Model`:

1. muscles, their parameters (class defaults where a tag is missing) and which coordinates they
   span are read from the XML (:mod:`nmsctl.io.osim`, no OpenSim needed);
2. with OpenSim installed (``pip install "nmsctl[opensim]"``), each MTU's length is sampled with
   ``Muscle.getLength`` on a grid of the requested coordinates (coupled coordinates follow their
   coupler functions, every other coordinate stays at its default), a geometric span that turns
   out to have no moment arm (< 0.1 mm everywhere) is dropped, and the tensor-product cubic
   B-splines of :mod:`nmsctl.kinematics` are fitted by least squares;
3. the fit is checked at seeded random poses between the samples against OpenSim's lengths and
   length-consistent moment arms ``-dL/dq`` (central differences, 1e-3 rad); the RMS residual
   and the largest length and moment-arm errors go into the model file per MTU.

:func:`import_ceinms_rt` combines a CEINMS-RT subject XML with its spline coefficient files
(:mod:`nmsctl.io.ceinms_rt`).
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nmsctl.check import MAX_SPLINE_NODES, mtu_parameter_problem
from nmsctl.curvesets import CURVE_SET_PARAMETERS, CURVE_SETS
from nmsctl.errors import Issue, NmsctlError, SetupError
from nmsctl.io.osim import OsimModel, read_osim
from nmsctl.kinematics import SplineGrid, evaluate_bspline, fit_bspline
from nmsctl.model import DOF, MTU, Model, SplineGroup
from nmsctl.opensim_bridge import opensim_available
from nmsctl.setup.xml import suggestion

__all__ = ["MuscleFit", "ImportResult", "import_osim", "import_ceinms_rt", "ACTIVATION_DEFAULTS",
           "CLASS_CURVE_SET"]

#: Activation parameters of imported MTUs (an .osim file has none): typical values inside
#: CEINMS' calibration ranges, as in nmsctl's default model. Calibrate them.
ACTIVATION_DEFAULTS = {"c1": -0.9, "c2": -0.85, "shape_factor": -1.5, "em_delay": 0.015}
#: Curve set chosen by ``curve_set="auto"`` for each OpenSim muscle class. ``millard2012``:
#: the muscles' own Millard2012 curves (quintic Bézier splines) sampled from OpenSim into point
#: curves (:func:`nmsctl.opensim_bridge.millard_point_curves`); without the opensim package the
#: DeGroote–Fregly 2016 curves, the closest analytic set (same tendon strain at one normalised
#: force, 0.049), are used with a warning.
CLASS_CURVE_SET = {
    "Thelen2003Muscle": "thelen2003",
    "DeGrooteFregly2016Muscle": "deGrooteFregly2016",
    "Millard2012EquilibriumMuscle": "millard2012",
    "Millard2012AccelerationMuscle": "deGrooteFregly2016",
}
#: Curve sets that ``import_osim`` accepts besides the named ones (sampled from OpenSim).
SAMPLED_CURVE_SETS = ("millard2012",)
#: A geometric span is kept only when the sampled moment arm exceeds this somewhere (metres).
SPAN_THRESHOLD = 1e-4
#: Central-difference step (rad) of the validation moment arms (smaller picks up wrapping jitter).
FD_STEP = 1e-3


@dataclass
class MuscleFit:
    """How well one MTU's B-spline reproduces OpenSim.

    Attributes
    ----------
    name : str
    dofs : tuple of str
        The spline's DOFs.
    held_at_default : list of str
        Coordinates the muscle spans that are not in the spline (kept at their default values).
    dropped : list of str
        Requested coordinates the path geometry crosses but about which the sampled moment arm
        never exceeds 0.1 mm.
    rms_error : float
        RMS residual of the least-squares fit on the samples (m).
    max_length_error, max_moment_arm_error : float
        At the validation poses farther than two node spacings (half the support of a cubic
        B-spline) from the muscle's conditional path-point switches, against
        ``Muscle.getLength`` and ``-dL/dq`` (m); NaN when not validated.
    switches : list of (str, float)
        Conditional path-point switches inside the grid (the length has a kink or jump there).
    switch_length_error, switch_moment_arm_error : float
        The same errors within two node spacings of a switch (NaN when none).
    max_moment_arm : dict of str to float
        Largest |moment arm| about each spline DOF seen at the validation poses (m).
    """

    name: str
    dofs: tuple[str, ...]
    held_at_default: list[str] = field(default_factory=list)
    dropped: list[str] = field(default_factory=list)
    rms_error: float = math.nan
    max_length_error: float = math.nan
    max_moment_arm_error: float = math.nan
    max_moment_arm: dict[str, float] = field(default_factory=dict)
    switches: list[tuple[str, float]] = field(default_factory=list)
    switch_length_error: float = math.nan
    switch_moment_arm_error: float = math.nan


@dataclass
class ImportResult:
    """A model built by an importer, with its per-MTU fit report and warnings."""

    model: Model
    fits: list[MuscleFit] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    inputs: list[Path] = field(default_factory=list)

    def table(self) -> str:
        """The fit report as a fixed-width text table (millimetres)."""
        if not self.fits:
            return ""
        head = (f"{'muscle':14s} {'spline DOFs':28s} {'rms fit':>8s} {'max |dL|':>9s} {'max |dr|':>9s} "
                f"{'|dL| sw':>8s} {'|dr| sw':>8s}  switches (deg)")
        rows = [head, "-" * len(head)]
        for f in self.fits:
            sw = ", ".join(f"{c} {math.degrees(v):.0f}" for c, v in f.switches) or "-"
            mm = lambda v, w: f"{1e3 * v:{w}.3f}" if math.isfinite(v) else f"{'-':>{w}s}"  # noqa: E731
            rows.append(f"{f.name:14s} {'+'.join(f.dofs):28s} {mm(f.rms_error, 8)} "
                        f"{mm(f.max_length_error, 9)} {mm(f.max_moment_arm_error, 9)} "
                        f"{mm(f.switch_length_error, 8)} {mm(f.switch_moment_arm_error, 8)}  {sw}")
        return "\n".join(rows) + ("\n(mm; max errors at random validation poses between the fit samples, vs "
                                  "OpenSim's lengths and -dL/dq; 'sw': within two node spacings of a "
                                  "conditional path-point switch, where the path has a kink or a jump and "
                                  "a finite-difference moment arm means little; '-': does not apply)")


def _parse_ranges(ranges, osim: OsimModel, dofs) -> dict[str, tuple[float, float]]:
    """Grid limits per DOF (radians/metres): the coordinate's .osim range unless overridden."""
    out = {d: tuple(osim.coordinates[d].range) for d in dofs}
    for name, (lo, hi) in (ranges or {}).items():
        if name not in out:
            raise NmsctlError(f"range given for '{name}', which is not one of the DOFs {', '.join(dofs)}")
        if not hi > lo:
            raise NmsctlError(f"range of '{name}': min {lo:g} must be below max {hi:g}")
        for end, v in (("min", lo), ("max", hi)):
            if abs(v) > 2 * math.pi:
                raise NmsctlError(f"range of '{name}': {end} {math.degrees(v):.2g} degrees is beyond 360 degrees; "
                                  "give the grid range of the coordinate in degrees")
        out[name] = (float(lo), float(hi))
    return out


def _select(osim: OsimModel, dofs, muscles, extras=()):
    issues = []
    path = osim.path
    for d in list(dofs) + [e for e in extras if e not in dofs]:
        if d not in osim.coordinates:
            issues.append(Issue(path, None, None, f"coordinate '{d}' is not in the model{suggestion(d, list(osim.coordinates))}"))
        elif osim.independent(d) != [d]:
            issues.append(Issue(path, osim.coordinates[d].line, f"Coordinate name='{d}'",
                                f"is coupled to {', '.join(osim.independent(d))}; use that coordinate"))
        elif osim.coordinates[d].locked:
            issues.append(Issue(path, osim.coordinates[d].line, f"Coordinate name='{d}'", "is locked"))
    for e in extras:
        if e in dofs:
            issues.append(Issue(path, None, None, f"'{e}' is both a DOF and an extra coordinate; list it once"))
    if len(set(dofs)) != len(dofs):
        issues.append(Issue(path, None, None, f"DOFs listed twice: {', '.join(sorted({d for d in dofs if list(dofs).count(d) > 1}))}"))
    if issues:
        raise SetupError(issues)
    if muscles is None:
        chosen = [m for m in osim.muscles_spanning(dofs) if osim.muscles[m].applies_force]
        if not chosen:
            raise NmsctlError(f"{path}: no muscle spans {', '.join(dofs)}")
    else:
        chosen = list(dict.fromkeys(muscles))
        for m in chosen:
            if m not in osim.muscles:
                issues.append(Issue(path, None, None, f"muscle '{m}' is not in the model{suggestion(m, osim.muscle_names)}"))
            elif not set(osim.spanned_coordinates(m)) & set(dofs):
                issues.append(Issue(path, osim.muscles[m].line, f"muscle '{m}'",
                                    f"spans none of {', '.join(dofs)} (it spans {', '.join(osim.spanned_coordinates(m)) or 'nothing'})"))
        if issues:
            raise SetupError(issues)
    return chosen


def _curve_choice(osim: OsimModel, muscles, curve_set: str, warnings: list[str]):
    classes = Counter(osim.muscles[m].class_name for m in muscles)
    main_class = classes.most_common(1)[0][0]
    if len(classes) > 1:
        warnings.append(f"muscles of several classes ({', '.join(f'{k} x{v}' for k, v in classes.items())}); "
                        f"nmsctl uses one curve set per model, chosen from {main_class}")
    if curve_set == "auto":
        chosen = CLASS_CURVE_SET.get(main_class, "ceinms")
        if chosen == "millard2012" and not opensim_available():
            chosen = "deGrooteFregly2016"
            warnings.append(f"{main_class}: its own curves are sampled from OpenSim, which is not installed; using "
                            f"the closest analytic set, '{chosen}' (pip install \"nmsctl[opensim]\" for Millard's)")
        elif main_class.startswith("Millard2012") and chosen != "millard2012":
            warnings.append(f"{main_class} curves are not implemented in nmsctl; using the closest analytic set, "
                            f"'{chosen}' (choose another with --curve-set)")
        elif main_class not in CLASS_CURVE_SET:
            warnings.append(f"no nmsctl curve set for {main_class}; using CEINMS' curves")
    elif curve_set in CURVE_SETS or curve_set in SAMPLED_CURVE_SETS:
        chosen = curve_set
    else:
        choices = list(CURVE_SETS) + list(SAMPLED_CURVE_SETS)
        raise NmsctlError(f"unknown curve set '{curve_set}'{suggestion(curve_set, choices + ['auto'])} "
                          f"(choose auto, {', '.join(choices)})")
    if chosen == "millard2012":
        others = sorted(m for m in muscles if osim.muscles[m].class_name != "Millard2012EquilibriumMuscle")
        if others:
            raise NmsctlError(f"curve set millard2012 samples each muscle's Millard2012EquilibriumMuscle curves, but "
                              f"{', '.join(others[:5])}{' …' if len(others) > 5 else ''} are of another class; "
                              "choose another --curve-set or leave those muscles out")
    # curve parameters: the muscles' own values when their class has the set's parameters
    params = {}
    for key in CURVE_SET_PARAMETERS.get(chosen, {}):
        values = [osim.muscles[m].properties[key] for m in muscles if key in osim.muscles[m].properties]
        if not values:
            continue
        common = Counter(values).most_common()
        params[key] = float(common[0][0])
        if len(common) > 1:
            warnings.append(f"{key} differs between muscles ({', '.join(f'{v:g}' for v, _ in common)}); "
                            f"nmsctl uses one value per model: {common[0][0]:g}")
    return chosen, params, main_class


def _sampled_millard_curves(osim_path, muscles, paths, warnings):
    """(point curves, interpolation errors, OpenSim version) of the muscles' Millard2012 curves,
    sampled from OpenSim: the first muscle's, with a warning naming the muscles whose differ.
    """
    from nmsctl.opensim_bridge import millard_point_curves, require_opensim

    osim_mod = require_opensim("sampling the muscles' Millard2012 curves (or choose another --curve-set)")
    model = getattr(paths, "model", None)  # the OpenSim model that sampled the paths
    if model is None:
        try:
            model = osim_mod.Model(str(osim_path))
            model.initSystem()
        except Exception as exc:  # OpenSim raises RuntimeError with its own message
            raise NmsctlError(f"{osim_path}: OpenSim could not load the model: {exc}") from None
    ms = model.getMuscles()
    first, errors = millard_point_curves(ms.get(muscles[0]))
    differ = [m for m in muscles[1:]
              if any(not np.array_equal(c[1], first[k][1]) for k, c in millard_point_curves(ms.get(m))[0].items())]
    if differ:
        warnings.append(f"Millard2012 curve properties of {', '.join(differ[:5])}{' …' if len(differ) > 5 else ''} "
                        f"differ from {muscles[0]}'s; nmsctl uses one curve set per model: {muscles[0]}'s")
    return first, errors, getattr(osim_mod, "__version__", "")


def _mtu(osim: OsimModel, name: str, curve_set: str, activation: dict) -> MTU:
    m = osim.muscles[name]
    p = m.parameters
    if curve_set == "ceinms":
        damping, gamma = 0.1, 0.15  # CEINMS' defaults go with CEINMS' curves
    else:
        damping, gamma = m.properties.get("fiber_damping", 0.0), 0.0  # OpenSim: no activation-dependent l0
    return MTU(name=name, c1=activation["c1"], c2=activation["c2"], shape_factor=activation["shape_factor"],
               optimal_fibre_length=p["optimal_fiber_length"], pennation_angle=p["pennation_angle_at_optimal"],
               tendon_slack_length=p["tendon_slack_length"], max_isometric_force=p["max_isometric_force"],
               strength_coefficient=1.0, max_contraction_velocity=p["max_contraction_velocity"],
               em_delay=activation["em_delay"], damping=damping, percentage_change=gamma)


#: the .osim element each imported MTU parameter comes from (the others come from options)
_OSIM_SOURCE = {"optimal_fibre_length": "optimal_fiber_length", "pennation_angle": "pennation_angle_at_optimal",
                "tendon_slack_length": "tendon_slack_length", "max_isometric_force": "max_isometric_force",
                "max_contraction_velocity": "max_contraction_velocity", "damping": "fiber_damping"}
_OPTION = {"c1": "--c1", "c2": "--c2", "shape_factor": "--shape-factor", "em_delay": "--em-delay"}


def _check_parameters(osim: OsimModel, osim_path: Path, chosen, curve_set: str, activation: dict) -> None:
    """Every imported MTU parameter must be admissible (:func:`nmsctl.check.mtu_parameter_problem`),
    checked before any work and reported where the value comes from: the .osim element and its
    line, or the command-line option (the written model's read-back check used to name a deleted
    temporary file).
    """
    from nmsctl.specs import MTU_RANGES

    issues, options = [], set()
    for name in chosen:
        mtu, muscle = _mtu(osim, name, curve_set, activation), osim.muscles[name]
        for attr, *_, label in MTU_RANGES:
            problem = mtu_parameter_problem(attr, getattr(mtu, attr))
            if not problem:
                continue
            key = _OSIM_SOURCE.get(attr)
            if key is not None and (key in muscle.parameters or key in muscle.properties):
                issues.append(Issue(osim_path, muscle.lines.get(key, muscle.line), f"{muscle.class_name} name='{name}'/{key}",
                                    problem.replace(label, key, 1)))
            elif attr in _OPTION and attr not in options:
                options.add(attr)  # one message per option, not per muscle
                issues.append(Issue(None, None, _OPTION[attr], problem.replace(label, _OPTION[attr], 1)))
            elif attr not in _OPTION:
                issues.append(Issue(osim_path, muscle.line, f"{muscle.class_name} name='{name}'", problem))
    if issues:
        raise SetupError(issues)


def _n_nodes(lo, hi, spacing) -> int:
    return max(4, int(math.ceil((hi - lo) / spacing - 1e-9)) + 1)


def import_osim(osim_path, dofs, *, muscles=None, extra_coordinates=None, ranges=None,
                node_spacing: float = math.radians(5.0),
                samples_per_interval: int = 2, validation_poses: int = 200, seed: int = 0,
                curve_set: str = "auto", activation: dict | None = None, kinematics: bool = True,
                name: str | None = None, paths=None) -> ImportResult:
    """Import an OpenSim model as an nmsctl model with B-spline MTU kinematics.

    Parameters
    ----------
    osim_path : path-like
        The ``.osim`` file.
    dofs : sequence of str
        Coordinates to model (nmsctl DOFs), e.g. ``["knee_angle_r", "ankle_angle_r"]``.
    muscles : sequence of str, optional
        Muscles to import (default: every force-applying muscle that spans one of ``dofs``).
    extra_coordinates : sequence of str, optional
        Coordinates that also vary in the B-splines of the muscles spanning them, without being
        DOFs of the model (e.g. ``hip_flexion_r`` for the hamstrings of a knee + ankle model);
        their angles must then be given in a run's joint-angle file.
    ranges : dict of str to (float, float), optional
        Grid limits per DOF in radians (metres for translations); default: the coordinate's range.
    node_spacing : float, optional
        Largest node spacing of the B-spline grids (radians; default 5 degrees). Nodes are
        uniform per DOF, at least 4.
    samples_per_interval : int, optional
        OpenSim samples per node interval along each DOF for the least-squares fit (default 2).
    validation_poses : int, optional
        Random poses (seeded) at which the fit is compared with OpenSim; 0 skips the check.
    seed : int, optional
        Seed of the validation poses.
    curve_set : {"auto", "ceinms", "deGrooteFregly2016", "thelen2003", "millard2012"}
        ``auto``: from the muscles' OpenSim class (:data:`CLASS_CURVE_SET`), with the muscles' own
        curve parameters; ``millard2012`` (needs OpenSim): the muscles' own Millard2012 curves
        sampled from OpenSim into point curves.
    activation : dict, optional
        ``c1, c2, shape_factor, em_delay`` for every MTU (default :data:`ACTIVATION_DEFAULTS`).
    kinematics : bool, optional
        False: parameters only, no B-splines and no OpenSim needed (use the model with
        precomputed MTU lengths and moment arms, e.g. from MuscleAnalysis).
    name : str, optional
        Model name (default: the .osim model's name).
    paths : object, optional
        Source of MTU lengths instead of OpenSim (for tests): has ``coordinate_names`` and
        ``lengths(poses)``.

    Returns
    -------
    ImportResult

    Raises
    ------
    SetupError
        Unknown, coupled or locked coordinates; unknown muscles; muscles spanning none of ``dofs``.
    NmsctlError
        OpenSim missing (``pip install "nmsctl[opensim]"``) when ``kinematics`` is True.
    """
    t_start = time.perf_counter()
    osim_path = Path(osim_path)
    osim = read_osim(osim_path)
    dofs = list(dofs)
    if not dofs:
        raise NmsctlError("give at least one DOF (coordinate name)")
    extras = list(extra_coordinates or [])
    chosen = _select(osim, dofs, muscles, extras)
    varied = dofs + extras
    warnings: list[str] = []
    cs_name, cs_params, main_class = _curve_choice(osim, chosen, curve_set, warnings)
    act = {**ACTIVATION_DEFAULTS, **(activation or {})}
    _check_parameters(osim, osim_path, chosen, cs_name, act)
    spans = {m: [d for d in varied if d in osim.spanned_coordinates(m)] for m in chosen}
    held = {m: [c for c in osim.spanned_coordinates(m) if c not in varied] for m in chosen}
    defaults_used = sorted({k for m in chosen for k in osim.muscles[m].defaults_used})
    if defaults_used:
        warnings.append("missing in the .osim file, OpenSim class defaults used: " + ", ".join(defaults_used))
    limits = _parse_ranges(ranges, osim, varied)
    _check_node_count(limits, node_spacing)
    seconds = {"read": time.perf_counter() - t_start}
    fits: dict[str, MuscleFit] = {m: MuscleFit(name=m, dofs=tuple(spans[m]), held_at_default=held[m]) for m in chosen}
    groups: list[SplineGroup] = []
    opensim_version = None
    if kinematics:
        t0 = time.perf_counter()
        if paths is None:
            from nmsctl.opensim_bridge import OpenSimPaths, require_opensim

            osim_mod = require_opensim("sampling MTU lengths for the B-splines (or import with --no-kinematics)")
            opensim_version = getattr(osim_mod, "__version__", "")
            paths = OpenSimPaths(osim_path, chosen, varied)
        sampling = _PoseSampling(paths=paths, limits=limits, rng=np.random.default_rng(seed),
                                 col={d: paths.coordinate_names.index(d) for d in varied},
                                 base=np.array([osim.coordinates[c].default_value for c in paths.coordinate_names]),
                                 mus_index={m: i for i, m in enumerate(chosen)})
        _check_spans(sampling, chosen, dofs, varied, spans, fits, warnings)
        seconds["span_check"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        for combo in dict.fromkeys(tuple(spans[m]) for m in chosen):
            members = [m for m in chosen if tuple(spans[m]) == combo]
            groups.append(_fit_group(sampling, osim, combo, members, fits, node_spacing=node_spacing,
                                     samples_per_interval=samples_per_interval, validation_poses=validation_poses))
        seconds["fit"] = time.perf_counter() - t0
    else:
        warnings.append("no B-spline kinematics (--no-kinematics): run this model with <mtuLengths> and "
                        "<momentArms> files (e.g. OpenSim MuscleAnalysis outputs)")
    mtus = [_mtu(osim, m, cs_name, act) for m in chosen]
    dof_list = _dofs_of(osim_path, dofs, chosen, spans)
    held_any = sorted({c for m in chosen for c in held[m]})
    if held_any:
        warnings.append(f"coordinates spanned but not modelled, held at their default values: {', '.join(held_any)}")
    sampled = None
    if cs_name == "millard2012":
        t0 = time.perf_counter()
        sampled = _sampled_millard_curves(osim_path, chosen, paths, warnings)
        seconds["curves"] = time.perf_counter() - t0
        opensim_version = opensim_version or sampled[2]
    description = _description(osim, osim_path, groups, dofs, extras, n_mtus=len(mtus), main_class=main_class,
                               cs_name=cs_name, act=act)
    prov = _provenance(osim_path, dofs, extras, chosen, curve_set=curve_set, cs_name=cs_name, main_class=main_class,
                       node_spacing=node_spacing, samples_per_interval=samples_per_interval,
                       validation_poses=validation_poses, seed=seed, opensim_version=opensim_version,
                       sampled=sampled, warnings=warnings)
    # sampled curves: every curve given as points over CEINMS' (unused) base set
    model = Model(name=name or osim.name, mtus=mtus, dofs=dof_list,
                  curves={} if sampled is None else sampled[0],
                  curve_set="ceinms" if sampled is not None else cs_name,
                  activation="exponential", spline_groups=groups, source_format="osim",
                  description=description, provenance=prov, curve_parameters=cs_params)
    seconds["total"] = time.perf_counter() - t_start
    return ImportResult(model=model, fits=[fits[m] for m in chosen], warnings=warnings, seconds=seconds,
                        inputs=[osim_path])


def _check_node_count(limits: dict, node_spacing: float) -> None:
    """Refuse a node spacing that would give more than ``MAX_SPLINE_NODES`` nodes along a DOF."""
    for d, (lo, hi) in limits.items():
        if (hi - lo) / node_spacing + 1 > MAX_SPLINE_NODES:
            raise NmsctlError(f"node spacing {math.degrees(node_spacing):g} degrees gives "
                              f"{int((hi - lo) / node_spacing) + 1} B-spline nodes over the range of '{d}' "
                              f"({math.degrees(lo):g}..{math.degrees(hi):g} degrees); at most {MAX_SPLINE_NODES}: "
                              "give a larger --node-spacing")


@dataclass
class _PoseSampling:
    """Where MTU lengths come from and how poses are drawn, shared by the span check and the fits.

    One random generator serves the span check and then every group's validation poses, in that
    order, so an import is reproducible from its seed.
    """

    paths: object  # has coordinate_names and lengths(poses)
    limits: dict  # DOF -> (low, high)
    rng: np.random.Generator
    col: dict  # varied coordinate -> column in the poses given to ``paths``
    base: np.ndarray  # default value of every coordinate of ``paths``
    mus_index: dict  # muscle -> column of ``paths.lengths``


def _check_spans(sampling: _PoseSampling, chosen, dofs, varied, spans, fits, warnings) -> None:
    """Drop from ``spans`` (in place) the coordinates a path crosses with a negligible moment arm.

    The geometric spans are checked against moment arms sampled at 24 random poses; a muscle keeps at
    least one DOF of the model.
    """
    s = sampling
    probe = _random_poses(s.rng, s.base, s.col, varied, s.limits, 24)
    arm = _fd_arms(s.paths, probe, [s.col[d] for d in varied], s.limits, varied)
    for m in chosen:
        keep = []
        for d in spans[m]:
            if np.max(np.abs(arm[:, s.mus_index[m], varied.index(d)])) > SPAN_THRESHOLD:
                keep.append(d)
            else:
                fits[m].dropped.append(d)
        if not [d for d in keep if d in dofs]:
            keep = [d for d in spans[m] if d in dofs][:1] + keep  # the MTU must span a DOF
        spans[m] = keep
        fits[m].dofs = tuple(keep)
        if fits[m].dropped:
            warnings.append(f"{m}: path crosses {', '.join(fits[m].dropped)} but its moment arm there is "
                            f"below {SPAN_THRESHOLD * 1e3:g} mm; not a spanned DOF")


def _fit_group(sampling: _PoseSampling, osim: OsimModel, combo: tuple, members: list, fits: dict, *,
               node_spacing: float, samples_per_interval: int, validation_poses: int) -> SplineGroup:
    """Fit the B-splines of the muscles spanning the DOF combination ``combo``; fill their ``fits``.

    Least squares on a regular grid of sampled lengths, then (``validation_poses`` > 0) lengths and
    moment arms compared with the source at random poses, away from and near the path switches.
    """
    s = sampling
    limits = s.limits
    lo = np.array([limits[d][0] for d in combo])
    hi = np.array([limits[d][1] for d in combo])
    nodes = np.array([_n_nodes(limits[d][0], limits[d][1], node_spacing) for d in combo])
    grid = SplineGrid(names=combo, lower=lo, upper=hi, n_nodes=nodes)
    axes = tuple(np.linspace(lo[j], hi[j], (nodes[j] - 1) * samples_per_interval + 1) for j in range(len(combo)))
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(combo))
    poses = np.tile(s.base, (mesh.shape[0], 1))
    for j, d in enumerate(combo):
        poses[:, s.col[d]] = mesh[:, j]
    columns = [s.mus_index[m] for m in members]
    L = s.paths.lengths(poses)[:, columns]
    data = L.T.reshape((len(members),) + tuple(a.size for a in axes))
    h = (hi - lo) / (nodes - 1)
    coef = np.empty((len(members),) + grid.shape)
    for i, m in enumerate(members):
        coef[i] = _fit_around_switches(grid, data[i], axes, osim.muscles[m].switches, combo, h)
    fit_l, _, _ = evaluate_bspline(grid, coef, mesh, derivatives=0)
    rms = np.sqrt(np.mean((fit_l - L) ** 2, axis=0))
    max_l = np.full(len(members), np.nan)
    max_r = np.full(len(members), np.nan)
    if validation_poses:
        combo_cols = [s.col[d] for d in combo]
        vposes = _random_poses(s.rng, s.base, combo_cols, combo, limits, validation_poses, margin=FD_STEP)
        q = vposes[:, combo_cols]
        ref_l = s.paths.lengths(vposes)[:, columns]
        ref_r = _fd_arms(s.paths, vposes, combo_cols, limits, combo)[:, columns]
        spl_l, spl_r, _ = evaluate_bspline(grid, coef, q, derivatives=1)
        err_l = np.abs(spl_l - ref_l)
        err_r = np.max(np.abs(spl_r - ref_r), axis=2)
        for i, m in enumerate(members):
            near = _near_switches(osim.muscles[m].switches, combo, q, h)
            far = ~near
            max_l[i] = err_l[far, i].max() if far.any() else math.nan
            max_r[i] = err_r[far, i].max() if far.any() else math.nan
            fits[m].switch_length_error = float(err_l[near, i].max()) if near.any() else math.nan
            fits[m].switch_moment_arm_error = float(err_r[near, i].max()) if near.any() else math.nan
            fits[m].switches = [(c, v) for c, v in osim.muscles[m].switches
                                if c in combo and limits[c][0] < v < limits[c][1]]
            fits[m].max_moment_arm = {d: float(np.max(np.abs(ref_r[:, i, j]))) for j, d in enumerate(combo)}
    for i, m in enumerate(members):
        fits[m].rms_error = float(rms[i])
        fits[m].max_length_error = float(max_l[i])
        fits[m].max_moment_arm_error = float(max_r[i])
    return SplineGroup(dofs=combo, lower=lo, upper=hi, n_nodes=nodes, mtus=members, coefficients=coef,
                       fit_rms_error=rms, fit_max_error=max_l, fit_max_moment_arm_error=max_r)


def _dofs_of(osim_path: Path, dofs, chosen, spans) -> list[DOF]:
    """The model's DOFs with the MTUs spanning each; a DOF no imported muscle spans is an error."""
    dof_list = []
    for d in dofs:
        members = [m for m in chosen if d in spans[m]]
        if not members:
            raise NmsctlError(f"{osim_path}: none of the imported muscles spans '{d}' (sampled moment arms "
                              f"< {SPAN_THRESHOLD * 1e3:g} mm); drop it from the DOFs")
        dof_list.append(DOF(name=d, mtus=members))
    return dof_list


def _description(osim: OsimModel, osim_path: Path, groups, dofs, extras, *, n_mtus: int, main_class: str,
                 cs_name: str, act: dict) -> str:
    """The model's one-paragraph description: source, curve set, activation and B-spline grids."""
    grid_desc = "; ".join(f"{'+'.join(g.dofs)}: " + ", ".join(
        f"{math.degrees(g.lower[j]):.1f}..{math.degrees(g.upper[j]):.1f} deg, {int(g.n_nodes[j])} nodes"
        for j in range(len(g.dofs))) for g in groups)
    return (f"Imported from OpenSim model '{osim.name}' ({osim_path.name}): {n_mtus} MTUs, DOFs "
            f"{', '.join(dofs)}" + (f" (splines also vary {', '.join(extras)})" if extras else "")
            + f"; muscle parameters from the .osim file ({main_class}); curve set "
            f"{cs_name}; activation parameters c1={act['c1']:g}, c2={act['c2']:g}, A={act['shape_factor']:g}, "
            f"EMD={act['em_delay']:g} s (defaults, to be calibrated). "
            + (f"MTU kinematics: cubic B-splines fitted by nmsctl to OpenSim path lengths ({grid_desc}); "
               "other coordinates at their default values." if groups else "No B-spline kinematics."))


def _provenance(osim_path: Path, dofs, extras, chosen, *, curve_set: str, cs_name: str, main_class: str,
                node_spacing: float, samples_per_interval: int, validation_poses: int, seed: int,
                opensim_version, sampled, warnings) -> dict:
    """The model file's provenance entries: the import's inputs, choices, versions and warnings."""
    prov = {
        "importer": "nmsctl.importers.import_osim",
        "osim_file": str(osim_path.resolve()),
        "dofs": " ".join(dofs),
        **({"extra_coordinates": " ".join(extras)} if extras else {}),
        "curve_set_choice": f"{curve_set} -> {cs_name} (muscle class {main_class})",
        "node_spacing_deg": f"{math.degrees(node_spacing):g}",
        "samples_per_interval": str(samples_per_interval),
        "validation": f"{validation_poses} random poses per spline group, seed {seed}; moment arms -dL/dq, "
                      f"central differences h={FD_STEP:g} rad",
    }
    if opensim_version:
        prov["opensim_version"] = opensim_version
    if sampled is not None:
        prov["curves"] = (f"Millard2012 curves of {chosen[0]} sampled from OpenSim's calcValue into point lists; "
                          "largest interpolation error at the sample midpoints (x max isometric force): "
                          + ", ".join(f"{k} {v:.1e}" for k, v in sampled[1].items()))
    for i, w in enumerate(warnings):
        prov[f"warning_{i + 1}"] = w
    return prov


def _fit_around_switches(grid, data, axes, switches, combo, h):
    """Least-squares B-spline of one MTU, leaving out the samples within one node spacing of its
    conditional path-point switches.

    A switch can make the length jump (gait2392's gastrocnemii: 0.36 mm at knee 45 deg); fitted
    across, a continuous spline rings for several intervals on both sides. Without the samples
    next to it, each side is fitted by its own data and the spline bridges the gap smoothly, so
    the error stays within about one node spacing of the switch.
    """
    keep = [np.ones(a.size, dtype=bool) for a in axes]
    for c, v in switches:
        if c in combo:
            j = combo.index(c)
            if axes[j][0] < v < axes[j][-1]:
                keep[j] &= np.abs(axes[j] - v) >= h[j]
    # keep enough samples per axis to determine the spline (else fit through the switch)
    for j, k in enumerate(keep):
        if k.sum() < grid.n_nodes[j]:
            keep[j] = np.ones_like(k)
    sub = data[np.ix_(*keep)]
    return fit_bspline(grid, sub, points=tuple(a[k] for a, k in zip(axes, keep)))


def _near_switches(switches, combo, q, h) -> np.ndarray:
    """Poses (rows of ``q``, columns ``combo``) within two node spacings of a path-point switch.

    Two spacings is half the support of a cubic B-spline: how far a kink or jump of the length
    spreads into the least-squares fit.
    """
    near = np.zeros(q.shape[0], dtype=bool)
    for c, v in switches:
        if c in combo:
            j = combo.index(c)
            near |= np.abs(q[:, j] - v) <= 2.0 * h[j]
    return near


def _random_poses(rng, base, cols, names, limits, n, margin=0.0):
    poses = np.tile(base, (n, 1))
    for c, d in zip(cols if not isinstance(cols, dict) else [cols[d] for d in names], names):
        lo, hi = limits[d]
        poses[:, c] = rng.uniform(lo + margin, hi - margin, n)
    return poses


def _fd_arms(paths, poses, cols, limits, names, step=FD_STEP):
    """-dL/dq by central differences, one-sided within ``step`` of a grid limit; (n, m, k)."""
    n = poses.shape[0]
    out = None
    for j, (c, d) in enumerate(zip(cols, names)):
        lo, hi = limits[d]
        up, down = poses.copy(), poses.copy()
        up[:, c] = np.minimum(poses[:, c] + step, hi)
        down[:, c] = np.maximum(poses[:, c] - step, lo)
        width = up[:, c] - down[:, c]
        dl = paths.lengths(up) - paths.lengths(down)
        if out is None:
            out = np.empty((n, dl.shape[1], len(cols)))
        out[:, :, j] = -dl / width[:, None]
    return out


# --------------------------------------------------------------------------------------------
# CEINMS-RT
# --------------------------------------------------------------------------------------------
_SHAPE_RANGE = {"exponential": (-3.0, 0.0), "piecewise": (0.0, 0.12)}


def _first_names(names, shown: int = 5) -> str:
    """``a, b, c`` or ``a, b, c, d, e, +3 more`` (for warnings that count MTUs)."""
    more = f", +{len(names) - shown} more" if len(names) > shown else ""
    return ", ".join(names[:shown]) + more


def import_ceinms_rt(subject_xml, splines, *, activation: str = "exponential", em_delay: float | None = None,
                     all_mtus: bool = False, name: str | None = None) -> ImportResult:
    """A CEINMS-RT subject with its B-spline coefficient files as an nmsctl model.

    Parameters
    ----------
    subject_xml : path-like
        CEINMS-RT (or CEINMS 0.9) subject XML (muscle parameters, curves, DOFs).
    splines : path-like
        A folder of CEINMS-RT spline coefficient files, or one file.
    activation : {"exponential", "piecewise"}
        Activation model the model will be run with. Shape factors outside nmsctl's range for it
        (CEINMS-RT leaves uncalibrated MTUs at A = 0.1, which its exponential model accepts) are
        moved to the nearest admissible value, with a warning: for A = 0.1 the exponential curve
        differs from the linear one (A = 0) by at most 1.3 % of activation.
    em_delay : float, optional
        Electromechanical delay (s) for every MTU (CEINMS-RT keeps it in its calibration setup,
        ``<EMD>``, not in the subject).
    all_mtus : bool, optional
        Keep MTUs that span none of the subject's DOFs (default: drop them).
    name : str, optional
        Model name (default: the subject file's stem).

    Returns
    -------
    ImportResult

    Raises
    ------
    SetupError, DataFileError
        Problems in the subject XML or the coefficient files; a DOF's MTU without a spline over
        that DOF.
    """
    from dataclasses import replace

    from nmsctl.io.ceinms_rt import read_spline_directory
    from nmsctl.setup.model_xml import read_model

    subject_xml = Path(subject_xml)
    subject = read_model(subject_xml)
    if em_delay is not None and mtu_parameter_problem("em_delay", em_delay):
        raise SetupError([Issue(None, None, "--em-delay", mtu_parameter_problem("em_delay", em_delay).replace(
            "emDelay", "--em-delay", 1))])
    files = read_spline_directory(splines)
    groups = [f.spline_group() for f in files]
    warnings: list[str] = []
    used = {m for d in subject.dofs for m in d.mtus}
    mtus = [m for m in subject.mtus if all_mtus or m.name in used]
    names = {m.name for m in mtus}
    issues = []
    where = {m: g for g in groups for m in g.mtus}
    for d in subject.dofs:
        for m in d.mtus:
            g = where.get(m)
            if g is None:
                issues.append(Issue(subject_xml, d.line, f"DoF '{d.name}'", f"MTU '{m}' has no spline in {Path(splines)}"))
            elif d.name not in g.dofs:
                issues.append(Issue(g and files[groups.index(g)].path, None, None,
                                    f"the spline of '{m}' spans {', '.join(g.dofs)}, not '{d.name}' "
                                    f"(listed for it in {subject_xml.name})"))
    if issues:
        raise SetupError(issues)
    kept_groups = []
    for g in groups:
        keep = [i for i, m in enumerate(g.mtus) if m in names]
        unknown = [m for m in g.mtus if m not in {x.name for x in subject.mtus}]
        if unknown:
            warnings.append(f"splines for MTUs not in the subject, ignored: {', '.join(unknown)}")
        if keep:
            kept_groups.append(replace(g, mtus=[g.mtus[i] for i in keep], coefficients=g.coefficients[keep],
                                       fit_rms_error=g.fit_rms_error[keep]))
    lo, hi = _SHAPE_RANGE[activation]
    moved: dict = {}
    fixed = []
    for m in mtus:
        a = m.shape_factor
        ok = (lo < a <= hi) if activation == "exponential" else (lo <= a <= hi)
        if not ok:
            new = min(max(a, lo + 1e-3), hi)
            moved.setdefault((a, new), []).append(m.name)
            m = replace(m, shape_factor=new)
        if em_delay is not None:
            m = replace(m, em_delay=float(em_delay))
        fixed.append(m)
    for (a, new), which in moved.items():
        warnings.append(f"shapeFactor {a:g} of {len(which)} MTUs ({_first_names(which)}) is outside nmsctl's range "
                        f"for {activation} activation; set to {new:g}")
    dofs = [DOF(name=d.name, mtus=list(d.mtus)) for d in subject.dofs]
    without = [m.name for m in fixed if m.name not in where]
    if without:
        warnings.append(f"{len(without)} MTUs without splines kept (--all-mtus: {_first_names(without)}): they need "
                        "<mtuLengths> inputs")
    prov = {
        "importer": "nmsctl.importers.import_ceinms_rt",
        "subject_file": str(subject_xml.resolve()),
        "spline_files": " ".join(str(f.path.resolve()) for f in files),
        "spline_convention": "CEINMS-RT coefficients x 6^nDoF (unnormalised basis), first DOF fastest; "
                             "nIntervals + 1 nodes per DOF",
    }
    if em_delay is not None:
        prov["em_delay"] = f"{em_delay:g} s for every MTU (CEINMS-RT calibration/execution setting)"
    for i, w in enumerate(warnings):
        prov[f"warning_{i + 1}"] = w
    description = (f"CEINMS-RT subject {subject_xml.name} with its B-spline coefficient files "
                   f"({', '.join(f.path.name for f in files)}): {len(fixed)} MTUs, DOFs "
                   f"{', '.join(d.name for d in dofs)}; CEINMS curves.")
    model = Model(name=name or subject_xml.stem, mtus=fixed, dofs=dofs, curves=dict(subject.curves),
                  curve_set="ceinms", activation=activation, spline_groups=kept_groups,
                  source_format="ceinms-rt", description=description, provenance=prov)
    fits = [MuscleFit(name=m, dofs=tuple(g.dofs)) for g in kept_groups for m in g.mtus]
    return ImportResult(model=model, fits=fits, warnings=warnings, inputs=[subject_xml] + [f.path for f in files])
