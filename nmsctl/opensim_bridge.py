"""Everything that calls the OpenSim API (``pip install "nmsctl[opensim]"``, PyPI ``opensim`` 4.6).

``opensim`` is imported lazily, only by the functions here; without it they raise an
:class:`~nmsctl.errors.NmsctlError` that says what to install. The rest of nmsctl never imports
it (``.osim`` files are read with lxml by :mod:`nmsctl.io.osim`).

* :class:`OpenSimPaths` sets poses (coupled coordinates follow their coupler functions, all other
  coordinates stay at their default values) and returns MTU lengths (``Muscle.getLength``),
  moment arms (``Muscle.computeMomentArm``) and length-consistent moment arms ``-dL/dq`` by
  central differences.
* :func:`static_equilibrium` runs OpenSim's own ``computeEquilibrium`` on straight-line MTUs
  (MTU length = a slider coordinate), for cross-validating nmsctl's muscle mechanics.

OpenSim objects are kept referenced by the Python objects that use them (a temporary ``Model``
passed to OpenSim can crash the interpreter).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from nmsctl.errors import NmsctlError

__all__ = ["opensim_available", "require_opensim", "OpenSimPaths", "static_equilibrium", "timed_equilibrium",
           "millard_point_curves", "MILLARD_SAMPLING",
           "INSTALL_HINT", "FD_STEP"]

INSTALL_HINT = ('this needs the OpenSim Python API, which is not installed; install it with '
                '`pip install "nmsctl[opensim]"` (PyPI package opensim==4.6, wheels for CPython 3.11-3.13)')
#: Central-difference step for -dL/dq (radians): smaller steps pick up wrapping jitter.
FD_STEP = 1e-3


class OpenSimMissing(NmsctlError):
    """The optional ``opensim`` package is needed but not importable."""


def opensim_available() -> bool:
    """True when ``import opensim`` would work (without importing it)."""
    import importlib.util

    return importlib.util.find_spec("opensim") is not None


def require_opensim(what: str = "this"):
    """Import and return the ``opensim`` module, quiet, or raise :class:`OpenSimMissing`.

    Parameters
    ----------
    what : str
        What needs OpenSim, for the message (e.g. ``"sampling MTU lengths"``).
    """
    try:
        import opensim  # noqa: PLC0415
    except ImportError as exc:
        raise OpenSimMissing(f"{what}: {INSTALL_HINT} ({exc})") from None
    try:
        opensim.Logger.setLevelString("error")
    except Exception:  # pragma: no cover - older APIs
        pass
    return opensim


class OpenSimPaths:
    """MTU lengths and moment arms of an OpenSim model at chosen poses.

    Parameters
    ----------
    osim_path : path-like
        The ``.osim`` model.
    muscles : sequence of str
        Muscles to report (model names).
    coordinates : sequence of str
        Independent coordinates that poses set (columns of the pose arrays), radians or metres.

    Raises
    ------
    OpenSimMissing
        Without the ``opensim`` package.
    NmsctlError
        For a muscle or coordinate that is not in the model, or a model OpenSim cannot load.
    """

    def __init__(self, osim_path, muscles, coordinates):
        osim = require_opensim("computing MTU paths with OpenSim")
        self.path = Path(osim_path)
        t0 = time.perf_counter()
        try:
            self.model = osim.Model(str(self.path))
            self.state = self.model.initSystem()
        except Exception as exc:  # OpenSim raises RuntimeError with its own message
            raise NmsctlError(f"{self.path}: OpenSim could not load the model: {exc}") from None
        self.load_seconds = time.perf_counter() - t0
        self._osim = osim
        cs = self.model.getCoordinateSet()
        all_coords = [cs.get(i).getName() for i in range(cs.getSize())]
        ms = self.model.getMuscles()
        all_muscles = [ms.get(i).getName() for i in range(ms.getSize())]
        from nmsctl.setup.xml import suggestion

        for m in muscles:
            if m not in all_muscles:
                raise NmsctlError(f"{self.path}: muscle '{m}' is not in the model{suggestion(m, all_muscles)}")
        for c in coordinates:
            if c not in all_coords:
                raise NmsctlError(f"{self.path}: coordinate '{c}' is not in the model{suggestion(c, all_coords)}")
        self.muscle_names = list(muscles)
        self.coordinate_names = list(coordinates)
        self._muscles = [ms.get(m) for m in self.muscle_names]
        self._coords = [cs.get(c) for c in self.coordinate_names]
        # coupled coordinates: (dependent Coordinate, [independent Coordinates], Function, scale)
        self._couplers = []
        con = self.model.getConstraintSet()
        for i in range(con.getSize()):
            cc = osim.CoordinateCouplerConstraint.safeDownCast(con.get(i))
            if cc is None or not cc.get_isEnforced():
                continue
            names = cc.getIndependentCoordinateNames()
            ind = [cs.get(names.get(k)) for k in range(names.getSize())]
            scale = cc.getPropertyByName("scale_factor").toString()
            try:
                scale = float(scale)
            except ValueError:
                scale = 1.0
            self._couplers.append((cs.get(cc.getDependentCoordinateName()), ind, cc.getFunction(), scale))
        self._default = {c.getName(): c.getDefaultValue() for c in (cs.get(i) for i in range(cs.getSize()))}
        for c in (cs.get(i) for i in range(cs.getSize())):
            c.setValue(self.state, c.getDefaultValue(), False)
        self._last_pose = None

    def set_pose(self, values) -> None:
        """Set the independent coordinates (one value per :attr:`coordinate_names`) and realise.

        Coupled coordinates are set from their coupler functions of the new values; every other
        coordinate keeps its default value.
        """
        values = np.asarray(values, dtype=float)
        for c, v in zip(self._coords, values):
            c.setValue(self.state, float(v), False)
        for dep, ind, fun, scale in self._couplers:
            x = self._osim.Vector(len(ind), 0.0)
            for k, c in enumerate(ind):
                x.set(k, c.getValue(self.state))
            dep.setValue(self.state, scale * fun.calcValue(x), False)
        self.model.realizePosition(self.state)
        self._last_pose = values

    def lengths(self, poses) -> np.ndarray:
        """MTU lengths (m), shape (n_poses, n_muscles), from ``Muscle.getLength``."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        out = np.empty((poses.shape[0], len(self._muscles)))
        for i, q in enumerate(poses):
            self.set_pose(q)
            out[i] = [m.getLength(self.state) for m in self._muscles]
        return out

    def moment_arms(self, poses) -> np.ndarray:
        """``Muscle.computeMomentArm`` about each coordinate, shape (n_poses, n_muscles, n_coords).

        Note OpenSim's moment-arm solver can disagree with ``-dL/dq`` for wrapping paths (see
        :meth:`fd_moment_arms`).
        """
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        out = np.empty((poses.shape[0], len(self._muscles), len(self._coords)))
        for i, q in enumerate(poses):
            self.set_pose(q)
            for j, m in enumerate(self._muscles):
                for k, c in enumerate(self._coords):
                    out[i, j, k] = m.computeMomentArm(self.state, c)
        return out

    def fd_moment_arms(self, poses, step: float = FD_STEP) -> np.ndarray:
        """``-dL/dq`` by central differences (step in radians), shape (n_poses, n_muscles, n_coords)."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        n, k = poses.shape
        out = np.empty((n, len(self._muscles), k))
        for j in range(k):
            up, down = poses.copy(), poses.copy()
            up[:, j] += step
            down[:, j] -= step
            out[:, :, j] = -(self.lengths(up) - self.lengths(down)) / (2.0 * step)
        return out

    def default_value(self, coordinate: str) -> float:
        """The model's default value of ``coordinate``."""
        return self._default[coordinate]

    def timed_path_evaluation(self, poses, *, moment_arms: bool = True) -> float:
        """Seconds per pose for lengths (+ ``computeMomentArm`` about every coordinate)."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        t0 = time.perf_counter()
        for q in poses:
            self.set_pose(q)
            for m in self._muscles:
                m.getLength(self.state)
                if moment_arms:
                    for c in self._coords:
                        m.computeMomentArm(self.state, c)
        return (time.perf_counter() - t0) / poses.shape[0]


def _equilibrium_model(muscle_class: str, params: dict, m: int, curve_properties: dict | None):
    """(model, state, muscles, coordinates) of ``m`` straight-line MTUs on sliders."""
    osim = require_opensim("computing OpenSim muscle equilibria")
    model = osim.Model()
    model.setName("nmsctl_static_equilibrium")
    model.setGravity(osim.Vec3(0, 0, 0))
    cls = getattr(osim, muscle_class)
    for j in range(m):
        body = osim.Body(f"b{j}", 1.0, osim.Vec3(0), osim.Inertia(1e-3))
        model.addBody(body)
        joint = osim.SliderJoint(f"s{j}", model.getGround(), osim.Vec3(0, 0, 0.1 * j), osim.Vec3(0),
                                 body, osim.Vec3(0), osim.Vec3(0))
        coord = joint.updCoordinate()
        coord.setName(f"l{j}")
        coord.setRangeMin(0.0)
        coord.setRangeMax(10.0)
        model.addJoint(joint)
        mus = cls()
        mus.setName(f"m{j}")
        mus.setMaxIsometricForce(float(params["max_isometric_force"][j]))
        mus.setOptimalFiberLength(float(params["optimal_fiber_length"][j]))
        mus.setTendonSlackLength(float(params["tendon_slack_length"][j]))
        mus.setPennationAngleAtOptimalFiberLength(float(params["pennation_angle_at_optimal"][j]))
        mus.setMaxContractionVelocity(float(params["max_contraction_velocity"][j]))
        for key, value in (curve_properties or {}).items():
            prop = mus.getPropertyByName(key)
            osim.PropertyHelper.setValueDouble(float(value), prop)
        mus.addNewPathPoint(f"m{j}_o", model.getGround(), osim.Vec3(0, 0, 0.1 * j))
        mus.addNewPathPoint(f"m{j}_i", body, osim.Vec3(0))
        model.addForce(mus)
    state = model.initSystem()
    ms = model.getMuscles()
    muscles = [ms.get(f"m{j}") for j in range(m)]
    cs = model.getCoordinateSet()
    coords = [cs.get(f"l{j}") for j in range(m)]
    return model, state, muscles, coords


def _set_frame(model, state, muscles, coords, lengths, activations) -> None:
    """Put one frame's MTU lengths (slider coordinates, at rest) and activations into ``state``."""
    for j in range(len(muscles)):
        coords[j].setValue(state, float(lengths[j]), False)
        coords[j].setSpeedValue(state, 0.0)
        muscles[j].setActivation(state, float(activations[j]))
    model.realizeVelocity(state)


def static_equilibrium(muscle_class: str, params: dict, activation, mtu_length,
                       curve_properties: dict | None = None) -> dict:
    """OpenSim's ``computeEquilibrium`` for straight-line MTUs at zero velocity.

    One model per call: a ground-fixed origin, a massless-ish body on a slider whose coordinate is
    the MTU length, one muscle of ``muscle_class`` per MTU (each on its own slider).

    Parameters
    ----------
    muscle_class : {"DeGrooteFregly2016Muscle", "Thelen2003Muscle", "Millard2012EquilibriumMuscle"}
    params : dict of str to array_like, shape (m,)
        ``max_isometric_force``, ``optimal_fiber_length``, ``tendon_slack_length``,
        ``pennation_angle_at_optimal`` (rad), ``max_contraction_velocity``.
    activation, mtu_length : array_like, shape (n, m)
    curve_properties : dict, optional
        Properties set on every muscle (OpenSim names, e.g. ``{"FmaxTendonStrain": 0.033}``).

    Returns
    -------
    dict of ndarray, shape (n, m)
        ``tendon_force``, ``fiber_length``, ``pennation_angle``, ``active_force_length_multiplier``,
        ``passive_force_multiplier``, ``converged`` (bool: no exception from OpenSim).
    """
    a = np.atleast_2d(np.asarray(activation, dtype=float))
    lmt = np.atleast_2d(np.asarray(mtu_length, dtype=float))
    n, m = a.shape
    model, state, muscles, coords = _equilibrium_model(muscle_class, params, m, curve_properties)
    out = {k: np.full((n, m), np.nan) for k in ("tendon_force", "fiber_length", "pennation_angle",
                                                 "active_force_length_multiplier", "passive_force_multiplier")}
    out["converged"] = np.zeros((n, m), dtype=bool)
    for i in range(n):
        _set_frame(model, state, muscles, coords, lmt[i], a[i])
        for j in range(m):
            try:
                muscles[j].computeEquilibrium(state)
                ok = True
            except Exception:
                ok = False
            out["converged"][i, j] = ok
        model.realizeDynamics(state)
        for j in range(m):
            if not out["converged"][i, j]:
                continue
            mu = muscles[j]
            out["tendon_force"][i, j] = mu.getTendonForce(state)
            out["fiber_length"][i, j] = mu.getFiberLength(state)
            out["pennation_angle"][i, j] = mu.getPennationAngle(state)
            out["active_force_length_multiplier"][i, j] = mu.getActiveForceLengthMultiplier(state)
            out["passive_force_multiplier"][i, j] = mu.getPassiveForceMultiplier(state)
    # keep the model alive until here (its muscles are referenced above)
    del muscles, coords, model
    return out


def timed_equilibrium(muscle_class: str, params: dict, activation, mtu_length,
                      curve_properties: dict | None = None) -> dict:
    """Wall time of OpenSim's ``computeEquilibrium`` on the same work as :func:`static_equilibrium`.

    Per frame the coordinates and activations are set and the state realized to velocity
    (untimed); then ``computeEquilibrium`` of every muscle is timed with ``time.perf_counter``.
    Only the equilibrium calls are counted, so OpenSim's per-frame state handling is left out
    of its figure (a comparison that favours OpenSim).

    Returns
    -------
    dict
        ``seconds`` (total wall time of the calls), ``cpu_seconds`` (their CPU time,
        ``time.thread_time``, which a busy machine inflates less), ``calls``, ``failed`` (calls
        that raised), ``ns_per_call`` and ``cpu_ns_per_call``.
    """
    a = np.atleast_2d(np.asarray(activation, dtype=float))
    lmt = np.atleast_2d(np.asarray(mtu_length, dtype=float))
    n, m = a.shape
    model, state, muscles, coords = _equilibrium_model(muscle_class, params, m, curve_properties)
    total = 0.0
    cpu = 0.0
    failed = 0
    clock = time.perf_counter
    cpu_clock = time.thread_time
    for i in range(n):
        _set_frame(model, state, muscles, coords, lmt[i], a[i])
        for j in range(m):
            c0 = cpu_clock()
            t0 = clock()
            try:
                muscles[j].computeEquilibrium(state)
            except Exception:
                failed += 1
            total += clock() - t0
            cpu += cpu_clock() - c0
    del muscles, coords, model
    calls = n * m
    return {"seconds": total, "cpu_seconds": cpu, "calls": calls, "failed": failed,
            "ns_per_call": total / calls * 1e9, "cpu_ns_per_call": cpu / calls * 1e9}


def run_muscle_analysis(osim_path, coordinates_file, results_dir, *, muscles, coordinates, start=None, end=None,
                        name: str = "nmsctl", lowpass_hz: float = -1.0) -> dict:
    """Run OpenSim's MuscleAnalysis (AnalyzeTool) on a coordinates file.

    Parameters
    ----------
    osim_path, coordinates_file : path-like
        The model and the joint angles (e.g. an IK ``.mot``/``.sto``).
    results_dir : path-like
        Where OpenSim writes ``<name>_MuscleAnalysis_*.sto``.
    muscles, coordinates : sequence of str
        Muscles to analyse, and coordinates for the moment-arm files.
    start, end : float, optional
        Time range (default: the whole file).
    name : str
        AnalyzeTool name = file prefix.
    lowpass_hz : float
        Low-pass cut-off OpenSim applies to the coordinates (-1: none).

    Returns
    -------
    dict
        The files found by :func:`nmsctl.io.ceinms_rt.find_muscle_analysis`.
    """
    from xml.sax.saxutils import escape

    from nmsctl.io.ceinms_rt import find_muscle_analysis
    from nmsctl.io.sto import read_table

    osim = require_opensim("running OpenSim's MuscleAnalysis")
    results_dir = Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    table = read_table(coordinates_file)
    t0 = table.time[0] if start is None else float(start)
    t1 = table.time[-1] if end is None else float(end)
    setup = f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <AnalyzeTool name="{escape(name)}">
    <model_file>{escape(str(Path(osim_path).resolve()))}</model_file>
    <results_directory>{escape(str(results_dir.resolve()))}</results_directory>
    <initial_time>{t0!r}</initial_time>
    <final_time>{t1!r}</final_time>
    <coordinates_file>{escape(str(Path(coordinates_file).resolve()))}</coordinates_file>
    <lowpass_cutoff_frequency_for_coordinates>{lowpass_hz!r}</lowpass_cutoff_frequency_for_coordinates>
    <AnalysisSet name="Analyses"><objects>
      <MuscleAnalysis name="MuscleAnalysis">
        <on>true</on><start_time>{t0!r}</start_time><end_time>{t1!r}</end_time><step_interval>1</step_interval>
        <in_degrees>true</in_degrees>
        <muscle_list>{escape(" ".join(muscles))}</muscle_list>
        <moment_arm_coordinate_list>{escape(" ".join(coordinates))}</moment_arm_coordinate_list>
        <compute_moments>true</compute_moments>
      </MuscleAnalysis>
    </objects></AnalysisSet>
  </AnalyzeTool>
</OpenSimDocument>
"""
    setup_path = results_dir / f"{name}_analyze_setup.xml"
    setup_path.write_text(setup)
    try:
        tool = osim.AnalyzeTool(str(setup_path))
        tool.run()
    except Exception as exc:
        raise NmsctlError(f"{setup_path}: OpenSim's AnalyzeTool failed: {exc}") from None
    return find_muscle_analysis(results_dir, name)


#: How :func:`millard_point_curves` samples OpenSim's Millard2012 curves: per nmsctl curve
#: (model-file name), the uniformly sampled range of its argument, the spacing, and far tail
#: points (where each curve is flat or linear) so that the spline keeps OpenSim's extrapolation.
#: The tendon curve's argument is nmsctl's strain (OpenSim's normalised tendon length minus 1).
MILLARD_SAMPLING = {
    "activeForceLength": (0.0, 2.2, 0.0025, (-5.0, 5.0)),
    "passiveForceLength": (0.8, 2.2, 0.0025, (-5.0, 5.0)),
    "forceVelocity": (-1.2, 1.2, 0.0025, (-10.0, 10.0)),
    "tendonForceStrain": (-0.01, 0.12, 0.00025, (-1.0, 1.0)),
}


def _millard_curve_objects(muscle):
    return {"activeForceLength": (muscle.getActiveForceLengthCurve(), 0.0),
            "passiveForceLength": (muscle.getFiberForceLengthCurve(), 0.0),
            "forceVelocity": (muscle.getForceVelocityCurve(), 0.0),
            "tendonForceStrain": (muscle.getTendonForceLengthCurve(), 1.0)}


def millard_point_curves(muscle):
    """OpenSim's own Millard2012 curves of one muscle as nmsctl point curves.

    The curves are quintic Bézier splines built from the muscle's curve properties; nmsctl does
    not re-implement them but samples OpenSim's ``calcValue`` (:data:`MILLARD_SAMPLING`) into
    the point lists of a model file, which nmsctl interpolates with CEINMS' cubic spline.

    Parameters
    ----------
    muscle : opensim.Millard2012EquilibriumMuscle or opensim.Muscle
        The muscle (e.g. ``model.getMuscles().get(name)``, kept referenced by the caller, or a
        default ``opensim.Millard2012EquilibriumMuscle()``).

    Returns
    -------
    curves : dict of str to (ndarray, ndarray)
        ``activeForceLength``, ``passiveForceLength``, ``forceVelocity``, ``tendonForceStrain``.
    errors : dict of str to float
        Per curve, the largest difference between the interpolated curve and OpenSim's value at the
        midpoints of the samples (in units of the maximum isometric force).

    Raises
    ------
    NmsctlError
        If the muscle is not a Millard2012EquilibriumMuscle.
    """
    osim = require_opensim("sampling OpenSim's Millard2012 curves")
    from nmsctl.mtu.curves import Curve

    millard = osim.Millard2012EquilibriumMuscle.safeDownCast(muscle)
    if millard is None:
        raise NmsctlError(f"muscle '{muscle.getName()}' is not a Millard2012EquilibriumMuscle")
    curves, errors = {}, {}
    for name, (curve, shift) in _millard_curve_objects(millard).items():
        lo, hi, step, tails = MILLARD_SAMPLING[name]
        inner = lo + step * np.arange(int(round((hi - lo) / step)) + 1)
        x = np.concatenate([[tails[0]], inner, [tails[1]]])
        y = np.array([curve.calcValue(float(v + shift)) for v in x])
        spline = Curve(x, y, name=name)
        mid = 0.5 * (inner[:-1] + inner[1:])
        truth = np.array([curve.calcValue(float(v + shift)) for v in mid])
        curves[name] = (x, y)
        errors[name] = float(np.max(np.abs(spline(mid) - truth)))
    return curves, errors
