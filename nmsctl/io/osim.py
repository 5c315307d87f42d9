"""Read OpenSim ``.osim`` models with lxml: muscles, coordinates, joints and which muscle spans what.

No OpenSim installation is needed. :func:`read_osim` returns an :class:`OsimModel` with

* every muscle of the force set (any element whose tag ends in ``Muscle`` and that has a path),
  its class, the five Hill parameters (``max_isometric_force``, ``optimal_fiber_length``,
  ``tendon_slack_length``, ``pennation_angle_at_optimal``, ``max_contraction_velocity``) and its
  class's curve properties, with OpenSim 4.6's class defaults where a tag is missing (the
  defaults used are listed per muscle);
* the coordinates (range, default value, locked, motion type) and the joints (parent and child
  body, the coordinates that drive them), and the coordinate coupler constraints;
* the path geometry reduced to what decides which coordinates change a muscle's length: the
  bodies of its path points and wrap objects, and the coordinates of its moving and conditional
  path points (or, for a ``FunctionBasedPath``, its coordinates).

A muscle **spans** a coordinate when the coordinate moves a joint on the chain of bodies between
its path's bodies, or drives one of its moving/conditional path points; a coupled (dependent)
coordinate is replaced by the independent coordinates of its coupler constraint. This is a
geometric rule: a muscle whose path crosses a joint spans all of that joint's coordinates, even
one about which its moment arm happens to be tiny (the importer reports the sampled moment arms).

Both the OpenSim 4 layout (``<jointset>``, ``socket_parent_frame``) and the 3.x layout (joints
inside bodies, ``<body>`` and ``<parent_body>`` tags) are read.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from nmsctl.check import suggestion
from nmsctl.errors import Issue, SetupError
from nmsctl.safexml import parse_xml

__all__ = ["OsimModel", "OsimMuscle", "OsimCoordinate", "OsimJoint", "OsimCoupler", "read_osim",
           "MUSCLE_DEFAULTS", "CLASS_CURVE_PROPERTIES"]

#: OpenSim 4.6 class defaults of the Hill parameters (the same for every muscle class).
MUSCLE_DEFAULTS = {
    "max_isometric_force": 1000.0,
    "optimal_fiber_length": 0.1,
    "tendon_slack_length": 0.2,
    "pennation_angle_at_optimal": 0.0,
    "max_contraction_velocity": 10.0,
}

#: Per muscle class: its curve (and damping) properties and their OpenSim 4.6 defaults.
CLASS_CURVE_PROPERTIES = {
    "Thelen2003Muscle": {
        "FmaxTendonStrain": 0.04, "FmaxMuscleStrain": 0.6, "KshapeActive": 0.45,
        "KshapePassive": 5.0, "Af": 0.25, "Flen": 1.4, "fv_linear_extrap_threshold": 0.95,
    },
    "DeGrooteFregly2016Muscle": {
        "active_force_width_scale": 1.0, "passive_fiber_strain_at_one_norm_force": 0.6,
        "tendon_strain_at_one_norm_force": 0.049, "fiber_damping": 0.0,
    },
    "Millard2012EquilibriumMuscle": {"fiber_damping": 0.1},
    "Millard2012AccelerationMuscle": {},
}

_POINT_COORD_TAGS = ("socket_x_coordinate", "socket_y_coordinate", "socket_z_coordinate",
                     "socket_coordinate", "x_coordinate", "y_coordinate", "z_coordinate", "coordinate")
_GROUND = "ground"


@dataclass
class OsimCoordinate:
    """A generalised coordinate of the model.

    Attributes
    ----------
    name, joint : str
    rotational : bool
        False for translational coordinates (metres).
    default_value : float
        Radians (rotational) or metres.
    range : tuple of float
        ``(min, max)`` from the ``<range>`` tag.
    locked, clamped : bool
    line : int or None
    """

    name: str
    joint: str
    rotational: bool
    default_value: float
    range: tuple[float, float]
    locked: bool = False
    clamped: bool = False
    line: int | None = None


@dataclass
class OsimJoint:
    """A joint: parent and child body and the coordinates that move it."""

    name: str
    kind: str
    parent_body: str
    child_body: str
    coordinates: list[str]
    line: int | None = None


@dataclass
class OsimCoupler:
    """A ``CoordinateCouplerConstraint``: ``dependent = f(independent...)``."""

    name: str
    dependent: str
    independent: list[str]
    line: int | None = None


@dataclass
class OsimMuscle:
    """One muscle of the force set.

    Attributes
    ----------
    name, class_name : str
    parameters : dict of str to float
        The five Hill parameters, OpenSim names, SI units (pennation in radians).
    properties : dict of str to float
        Curve and damping properties of the class (see :data:`CLASS_CURVE_PROPERTIES`).
    defaults_used : list of str
        Parameters/properties that were missing and took the class default.
    bodies : list of str
        Bodies of the path points and wrap objects, in path order.
    path_coordinates : list of str
        Coordinates of moving/conditional path points (or of a function-based path).
    switches : list of (str, float)
        ``(coordinate, value)`` where a conditional path point becomes active or inactive: the
        path length has a kink (or a small jump) there.
    applies_force : bool
    line : int or None
    lines : dict of str to int
        Line of each parameter or property given in the file (OpenSim names), for messages.
    """

    name: str
    class_name: str
    parameters: dict[str, float]
    properties: dict[str, float]
    defaults_used: list[str]
    bodies: list[str]
    path_coordinates: list[str]
    switches: list[tuple[str, float]] = field(default_factory=list)
    applies_force: bool = True
    line: int | None = None
    lines: dict = field(default_factory=dict)


@dataclass
class OsimModel:
    """What nmsctl needs of an ``.osim`` file (see the module docstring)."""

    path: Path
    name: str
    version: str
    muscles: dict[str, OsimMuscle]
    coordinates: dict[str, OsimCoordinate]
    joints: dict[str, OsimJoint]
    couplers: list[OsimCoupler] = field(default_factory=list)
    body_parent: dict[str, tuple[str, str]] = field(default_factory=dict)

    @property
    def muscle_names(self) -> list[str]:
        return list(self.muscles)

    def independent(self, coordinate: str, _seen=None) -> list[str]:
        """The independent coordinates behind ``coordinate`` (itself unless it is coupled)."""
        seen = set() if _seen is None else _seen
        if coordinate in seen:
            return []
        seen.add(coordinate)
        for c in self.couplers:
            if c.dependent == coordinate:
                out = []
                for ind in c.independent:
                    out += [x for x in self.independent(ind, seen) if x not in out]
                return out
        return [coordinate]

    def _chain(self, body: str) -> list[tuple[str, str]]:
        """(body, joint) pairs from ``body`` up to the root."""
        out = []
        seen = set()
        while body in self.body_parent and body not in seen:
            seen.add(body)
            parent, joint = self.body_parent[body]
            out.append((body, joint))
            body = parent
        out.append((body, None))
        return out

    def joints_between(self, bodies) -> list[str]:
        """Joints on the minimal subtree of the body tree connecting ``bodies``."""
        bodies = list(dict.fromkeys(bodies))
        if len(bodies) < 2:
            return []
        chains = [self._chain(b) for b in bodies]
        common = set(b for b, _ in chains[0])
        for ch in chains[1:]:
            common &= set(b for b, _ in ch)
        joints = []
        for ch in chains:
            for b, j in ch:
                if b in common:
                    break
                if j is not None and j not in joints:
                    joints.append(j)
        # the lowest common ancestor is where every chain stops; joints above it are shared
        return joints

    def spanned_coordinates(self, muscle: str) -> list[str]:
        """Independent, unlocked coordinates that change ``muscle``'s length (model order)."""
        m = self.muscles[muscle]
        coords = []
        for j in self.joints_between(m.bodies):
            coords += self.joints[j].coordinates
        coords += m.path_coordinates
        out = set()
        for c in coords:
            for ind in self.independent(c):
                if ind in self.coordinates and not self.coordinates[ind].locked:
                    out.add(ind)
        return [c for c in self.coordinates if c in out]

    def muscles_spanning(self, coordinates) -> list[str]:
        """Muscles (model order) that span at least one of ``coordinates``."""
        wanted = set(coordinates)
        return [m for m in self.muscles if wanted & set(self.spanned_coordinates(m))]

    def dependents(self) -> dict[str, list[str]]:
        """Coupled coordinate -> the independent coordinates it follows."""
        return {c.dependent: self.independent(c.dependent) for c in self.couplers}


def _float_text(el, path, issues, what):
    try:
        return float((el.text or "").split()[0])
    except (ValueError, IndexError):
        issues.append(Issue(path, el.sourceline, what, f"'{(el.text or '').strip()}' is not a number"))
        return math.nan


def _bool_text(el) -> bool:
    return (el.text or "").strip().lower() in ("true", "1", "yes")


def _local(tag) -> str:
    return etree.QName(tag).localname if isinstance(tag, str) else ""


def _child(el, tag):
    for c in el:
        if _local(c.tag) == tag:
            return c
    return None


def _name_of_path(ref: str) -> str:
    """The last component of a socket path (``/bodyset/femur_r`` -> ``femur_r``)."""
    ref = (ref or "").strip().rstrip("/")
    return ref.split("/")[-1] if ref else ""


class _Frames:
    """Resolve frame references (bodies, ground, offset frames) to body names."""

    def __init__(self, root, bodies):
        self.bodies = set(bodies)
        self.offsets_global = {}  # offset frame name -> parent reference (last wins)
        self.offsets_in = {}  # (owner element id, frame name) -> parent reference
        for fr in root.iter():
            if _local(fr.tag) != "PhysicalOffsetFrame":
                continue
            parent = _child(fr, "socket_parent")
            ref = (parent.text or "").strip() if parent is not None else ""
            owner = fr.getparent().getparent() if fr.getparent() is not None else None
            name = fr.get("name")
            self.offsets_global[name] = ref
            if owner is not None:
                self.offsets_in[(id(owner), name)] = ref

    def body(self, ref: str, owner=None, depth=0) -> str | None:
        ref = (ref or "").strip()
        name = _name_of_path(ref)
        if not name or depth > 20:
            return None
        if name == _GROUND or ref in ("/ground", "ground"):
            return _GROUND
        if owner is not None and (id(owner), name) in self.offsets_in and name not in self.bodies:
            return self.body(self.offsets_in[(id(owner), name)], owner, depth + 1)
        if name in self.bodies and "/jointset/" not in ref:
            return name
        if name in self.offsets_global:
            return self.body(self.offsets_global[name], None, depth + 1)
        return name if name in self.bodies else None


def read_osim(path) -> OsimModel:
    """Read an ``.osim`` file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    OsimModel

    Raises
    ------
    SetupError
        Not well-formed XML, not an OpenSim model, or unreadable values (file:line for each).
    """
    path = Path(path)
    tree = parse_xml(path)
    root = tree.getroot()
    model_el = root if _local(root.tag) == "Model" else _child(root, "Model")
    if model_el is None:
        raise SetupError.at(path, root.sourceline, _local(root.tag),
                            "not an OpenSim model: expected <OpenSimDocument><Model ...>")
    issues: list[Issue] = []
    version = root.get("Version", "")

    bodies = [b.get("name") for b in model_el.iter() if _local(b.tag) == "Body" and b.get("name")]
    frames = _Frames(model_el, bodies)

    coordinates: dict[str, OsimCoordinate] = {}
    joints: dict[str, OsimJoint] = {}
    body_parent: dict[str, tuple[str, str]] = {}
    for j in model_el.iter():
        tag = _local(j.tag)
        if not tag.endswith("Joint") or not j.get("name") or _child(j, "coordinates") is None and \
                _child(j, "CoordinateSet") is None and _child(j, "socket_parent_frame") is None and \
                _child(j, "parent_body") is None:
            continue
        jname = j.get("name")
        # parent / child bodies (4.x sockets, else 3.x: joint inside the child body)
        pf, cf = _child(j, "socket_parent_frame"), _child(j, "socket_child_frame")
        if pf is not None:
            parent = frames.body(pf.text, j)
            child = frames.body(cf.text, j) if cf is not None else None
        else:
            pb = _child(j, "parent_body")
            parent = _name_of_path(pb.text) if pb is not None else None
            owner = j.getparent()
            while owner is not None and _local(owner.tag) != "Body":
                owner = owner.getparent()
            child = owner.get("name") if owner is not None else None
        if parent is None or child is None:
            issues.append(Issue(path, j.sourceline, f"{tag} name='{jname}'",
                                "cannot tell its parent and child bodies (unknown frame names)"))
            continue
        cnames = []
        for co in j.iter():
            if _local(co.tag) != "Coordinate" or not co.get("name"):
                continue
            cname = co.get("name")
            dv = _child(co, "default_value")
            rg = _child(co, "range")
            lk = _child(co, "locked")
            cl = _child(co, "clamped")
            mt = _child(co, "motion_type")
            try:
                lo, hi = (float(v) for v in (rg.text or "").split()[:2]) if rg is not None else (-math.pi, math.pi)
            except ValueError:
                issues.append(Issue(path, rg.sourceline, "range", f"'{(rg.text or '').strip()}' is not two numbers"))
                lo, hi = -math.pi, math.pi
            rotational = _coordinate_is_rotational(j, cname, mt)
            coordinates[cname] = OsimCoordinate(
                name=cname, joint=jname, rotational=rotational,
                default_value=_float_text(dv, path, issues, "default_value") if dv is not None else 0.0,
                range=(lo, hi), locked=_bool_text(lk) if lk is not None else False,
                clamped=_bool_text(cl) if cl is not None else False, line=co.sourceline)
            cnames.append(cname)
        joints[jname] = OsimJoint(name=jname, kind=tag, parent_body=parent, child_body=child,
                                  coordinates=cnames, line=j.sourceline)
        body_parent[child] = (parent, jname)

    couplers = []
    for c in model_el.iter():
        if _local(c.tag) != "CoordinateCouplerConstraint":
            continue
        dep = _child(c, "dependent_coordinate_name")
        ind = _child(c, "independent_coordinate_names")
        enforced = _child(c, "isEnforced") if _child(c, "isEnforced") is not None else _child(c, "isDisabled")
        if enforced is not None and _local(enforced.tag) == "isEnforced" and not _bool_text(enforced):
            continue
        if enforced is not None and _local(enforced.tag) == "isDisabled" and _bool_text(enforced):
            continue
        if dep is None or ind is None:
            continue
        couplers.append(OsimCoupler(name=c.get("name", ""), dependent=(dep.text or "").strip(),
                                    independent=(ind.text or "").split(), line=c.sourceline))

    wrap_body = {}
    for b in model_el.iter():
        if _local(b.tag) not in ("Body", "Ground"):
            continue
        bname = b.get("name") or _GROUND
        ws = _child(b, "WrapObjectSet")
        if ws is None:
            continue
        for w in ws.iter():
            if _local(w.tag).startswith("Wrap") and w.get("name") and _local(w.tag) != "WrapObjectSet":
                wrap_body[w.get("name")] = bname

    muscles: dict[str, OsimMuscle] = {}
    force_sets = [f for f in model_el.iter() if _local(f.tag) == "ForceSet"]
    for fs in force_sets:
        objs = _child(fs, "objects")
        for m in (objs if objs is not None else []):
            tag = _local(m.tag)
            if not tag.endswith("Muscle") and "Muscle" not in tag:
                continue
            name = m.get("name")
            if not name:
                continue
            muscles[name] = _read_muscle(m, tag, name, path, issues, frames, wrap_body, coordinates)
    if issues:
        raise SetupError(issues)
    return OsimModel(path=path, name=model_el.get("name", path.stem), version=version, muscles=muscles,
                     coordinates=coordinates, joints=joints, couplers=couplers, body_parent=body_parent)


def _coordinate_is_rotational(joint, cname, motion_type_el) -> bool:
    if motion_type_el is not None:
        return (motion_type_el.text or "").strip().lower() != "translational"
    kind = _local(joint.tag)
    if kind in ("SliderJoint",):
        return False
    if kind == "FreeJoint":
        return not cname.endswith(("_tx", "_ty", "_tz"))
    # CustomJoint: translational when the coordinate drives only translation axes
    for ta in joint.iter():
        if _local(ta.tag) != "TransformAxis":
            continue
        cs = _child(ta, "coordinates")
        if cs is not None and cname in (cs.text or "").split():
            return (ta.get("name") or "").startswith("rotation")
    return True


def _read_muscle(m, tag, name, path, issues, frames, wrap_body, coordinates) -> OsimMuscle:
    params, used, lines = {}, [], {}
    for key, default in MUSCLE_DEFAULTS.items():
        el = _child(m, key)
        if el is None:
            params[key] = default
            used.append(key)
        else:
            params[key] = _float_text(el, path, issues, f"{tag} name='{name}'/{key}")
            lines[key] = el.sourceline
    props = {}
    for key, default in CLASS_CURVE_PROPERTIES.get(tag, {}).items():
        el = _child(m, key)
        if el is None:
            props[key] = default
            used.append(key)
        else:
            props[key] = _float_text(el, path, issues, f"{tag} name='{name}'/{key}")
            lines[key] = el.sourceline
    applies = _child(m, "appliesForce")
    disabled = _child(m, "isDisabled")
    applies_force = (_bool_text(applies) if applies is not None else True) and not (
        disabled is not None and _bool_text(disabled))
    bodies, coords, switches = [], [], []
    gp = next((g for g in m.iter() if _local(g.tag) == "GeometryPath"), None)
    fbp = next((g for g in m.iter() if _local(g.tag) == "FunctionBasedPath"), None)
    if gp is not None:
        pps = _child(gp, "PathPointSet")
        points = _child(pps, "objects") if pps is not None else None
        for pt in (points if points is not None else []):
            if not isinstance(pt.tag, str):
                continue
            ref = _child(pt, "socket_parent_frame")
            if ref is None:
                ref = _child(pt, "body")
            body = frames.body(ref.text) if ref is not None else None
            if body is None:
                issues.append(Issue(path, pt.sourceline, f"{_local(pt.tag)} name='{pt.get('name')}'",
                                    f"path point of muscle '{name}' is on an unknown frame "
                                    f"'{(ref.text or '').strip() if ref is not None else ''}'"))
                continue
            bodies.append(body)
            if _local(pt.tag) == "ConditionalPathPoint":
                cel = _child(pt, "socket_coordinate") if _child(pt, "socket_coordinate") is not None else _child(pt, "coordinate")
                rg = _child(pt, "range")
                try:
                    lo_hi = [float(v) for v in (rg.text or "").split()[:2]] if rg is not None else []
                except ValueError:
                    lo_hi = []
                if cel is not None and len(lo_hi) == 2:
                    switches += [(_name_of_path(cel.text), v) for v in lo_hi]
            for ctag in _POINT_COORD_TAGS:
                cel = _child(pt, ctag)
                if cel is not None and (cel.text or "").strip():
                    cname = _name_of_path(cel.text)
                    if cname not in coordinates:
                        issues.append(Issue(path, cel.sourceline, ctag,
                                            f"coordinate '{cname}' of muscle '{name}' is not in the model"
                                            f"{suggestion(cname, list(coordinates))}"))
                    elif cname not in coords:
                        coords.append(cname)
        pws = _child(gp, "PathWrapSet")
        wraps = _child(pws, "objects") if pws is not None else None
        for w in (wraps if wraps is not None else []):
            wo = _child(w, "wrap_object") if isinstance(w.tag, str) else None
            if wo is not None and (wo.text or "").strip() in wrap_body:
                bodies.append(wrap_body[(wo.text or "").strip()])
    elif fbp is not None:
        for el in fbp.iter():
            if _local(el.tag) == "coordinate_paths":
                for cname in (el.text or "").split():
                    cname = _name_of_path(cname)
                    if cname in coordinates and cname not in coords:
                        coords.append(cname)
    else:
        issues.append(Issue(path, m.sourceline, f"{tag} name='{name}'", "muscle without a GeometryPath"))
    return OsimMuscle(name=name, class_name=tag, parameters=params, properties=props, defaults_used=used,
                      bodies=bodies, path_coordinates=coords, switches=switches, applies_force=applies_force,
                      line=m.sourceline, lines=lines)
