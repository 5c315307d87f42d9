"""Plain data describing a subject model and a run (no numerics, no file access).

The setup readers in :mod:`nmsctl.setup` turn XML into these dataclasses after validating it;
:mod:`nmsctl.pipeline` turns them into arrays. Units are SI throughout: metres, newtons,
seconds, radians.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from nmsctl.curvesets import CEINMS_DEFAULT_POINTS

#: MTU parameters in model files, with the attribute that holds each one.
MTU_PARAMETERS = {
    "c1": "c1",
    "c2": "c2",
    "shapeFactor": "shape_factor",
    "optimalFibreLength": "optimal_fibre_length",
    "pennationAngle": "pennation_angle",
    "tendonSlackLength": "tendon_slack_length",
    "maxIsometricForce": "max_isometric_force",
    "strengthCoefficient": "strength_coefficient",
    "maxContractionVelocity": "max_contraction_velocity",
    "emDelay": "em_delay",
    "damping": "damping",
    "percentageChange": "percentage_change",
}

CURVE_NAMES = ("activeForceLength", "passiveForceLength", "forceVelocity", "tendonForceStrain")


@dataclass
class MTU:
    """One muscle–tendon unit.

    Attributes
    ----------
    name : str
    c1, c2 : float
        Twitch-filter poles' parameters of Eq. 1, −1 < c < 0.
    shape_factor : float
        Non-linear shape factor A of Eq. 2 (−3 < A < 0 for the exponential model,
        0 < A ≤ 0.12 for the piecewise model).
    optimal_fibre_length, tendon_slack_length : float
        Metres.
    pennation_angle : float
        Pennation at optimal fibre length, radians.
    max_isometric_force : float
        Newtons.
    strength_coefficient : float
        Scales ``max_isometric_force``.
    max_contraction_velocity : float
        Optimal fibre lengths per second.
    em_delay : float
        Electromechanical delay, seconds.
    damping, percentage_change : float
        Fibre damping and the activation dependence of optimal fibre length.
    line : int or None
        Line of the ``<mtu>`` element in its file, for error messages.
    """

    name: str
    c1: float
    c2: float
    shape_factor: float
    optimal_fibre_length: float
    pennation_angle: float
    tendon_slack_length: float
    max_isometric_force: float
    strength_coefficient: float
    max_contraction_velocity: float
    em_delay: float
    damping: float
    percentage_change: float
    line: int | None = None


@dataclass
class DOF:
    """A degree of freedom and the MTUs that span it."""

    name: str
    mtus: list[str]
    line: int | None = None


@dataclass
class SplineGroup:
    """MTUs whose length is one tensor-product cubic B-spline of the same joint angles.

    Attributes
    ----------
    dofs : tuple of str
        Joint angles the spline depends on (grid order).
    lower, upper : ndarray, shape (n_dofs,)
        Grid limits, radians.
    n_nodes : ndarray of int, shape (n_dofs,)
        Nodes per DOF (uniform; ``n_nodes + 2`` coefficients per dimension).
    mtus : list of str
    coefficients : ndarray, shape (n_mtus, *grid_shape)
    fit_rms_error : ndarray or None
        RMS error of each MTU's fit to its source geometry, metres.
    fit_max_error, fit_max_moment_arm_error : ndarray or None
        Largest length and moment-arm error (metres) of each MTU's spline against its source
        geometry at validation poses between the fit samples (NaN or None when not checked).
    """

    dofs: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    n_nodes: np.ndarray
    mtus: list[str]
    coefficients: np.ndarray
    fit_rms_error: np.ndarray | None = None
    line: int | None = None
    fit_max_error: np.ndarray | None = None
    fit_max_moment_arm_error: np.ndarray | None = None


@dataclass
class Model:
    """A subject model: MTUs, DOFs, curves and (optionally) B-spline MTU kinematics.

    ``curve_set`` names the muscle curves (``"ceinms"``, ``"deGrooteFregly2016"``,
    ``"thelen2003"``, see :meth:`nmsctl.mtu.curves.CurveSet.named`), ``curve_parameters`` the
    parameters of an analytic set, and ``curves`` point lists that replace single curves.
    """

    name: str
    mtus: list[MTU]
    dofs: list[DOF]
    curves: dict[str, tuple[np.ndarray, np.ndarray]]
    curve_set: str = "ceinms"
    activation: str = "exponential"
    spline_groups: list[SplineGroup] = field(default_factory=list)
    path: Path | None = None
    source_format: str = "nmsctl"
    description: str = ""
    provenance: dict[str, str] = field(default_factory=dict)
    #: parameters of an analytic curve set (``curve_set`` other than ``"ceinms"``), OpenSim names
    curve_parameters: dict[str, float] = field(default_factory=dict)

    @property
    def mtu_names(self) -> list[str]:
        """MTU names in model order."""
        return [m.name for m in self.mtus]

    @property
    def dof_names(self) -> list[str]:
        """DOF names in model order."""
        return [d.name for d in self.dofs]

    def mtu(self, name: str) -> MTU:
        """The MTU called ``name`` (``KeyError`` if absent)."""
        for m in self.mtus:
            if m.name == name:
                return m
        raise KeyError(name)

    def dof(self, name: str) -> DOF:
        """The DOF called ``name`` (``KeyError`` if absent)."""
        for d in self.dofs:
            if d.name == name:
                return d
        raise KeyError(name)

    def parameter_array(self, attribute: str, mtu_names=None) -> np.ndarray:
        """Values of one MTU attribute (e.g. ``"c1"``) over ``mtu_names`` (default: all)."""
        names = self.mtu_names if mtu_names is None else mtu_names
        by_name = {m.name: m for m in self.mtus}
        return np.array([getattr(by_name[n], attribute) for n in names], dtype=float)

    def with_force_velocity_scale(self, kappa: float) -> Model:
        """The model with its force–velocity curve pulled toward 1: ``1 + kappa (fv(v) - 1)``.

        ``kappa = 1`` is the model itself (returned unchanged, any curve set), ``0`` removes the velocity
        dependence of the active force (every point exactly 1). A point curve's points are scaled, which is exact because the interpolating spline
        through them is linear in the values; the result is an ordinary point curve, so the model
        is written (nmsctl or CEINMS format) and read back unchanged. The analytic sets of OpenSim's
        muscle classes (``deGrooteFregly2016``, ``thelen2003``) get the product of the scales as
        their ``forceVelocityScale`` curve parameter (``<curveParameters>`` in the model file): the
        published formula is scaled and tabulated like the original.

        Parameters
        ----------
        kappa : float
            Scale of the curve's deviation from 1, in [0, 1].

        Returns
        -------
        Model

        Raises
        ------
        ValueError
            ``kappa`` outside [0, 1], or a ``forceVelocityScale`` provenance item (the scale the
            model's point curve already has) that is not in [0, 1].
        """
        kappa = float(kappa)
        if not 0.0 <= kappa <= 1.0:
            raise ValueError(f"force-velocity scale {kappa!r} must be in [0, 1]")
        if kappa == 1.0:  # the model itself, whatever its curves
            return self
        analytic = "forceVelocity" not in self.curves and self.curve_set != "ceinms"
        if "forceVelocity" in self.curves:
            x, y = self.curves["forceVelocity"]
        elif self.curve_set == "ceinms":
            x, y = (np.asarray(v, dtype=np.float64) for v in CEINMS_DEFAULT_POINTS["force_velocity"])
        if analytic:
            # the analytic sets (OpenSim's muscle classes) take the scale as a curve parameter:
            # the published formula scaled, tabulated like the original
            earlier_kappa = float(self.curve_parameters.get("forceVelocityScale", 1.0))
            params = {**self.curve_parameters, "forceVelocityScale": kappa * earlier_kappa}
            return replace(self, curve_parameters=params,
                           provenance={**self.provenance, "forceVelocityScale": _exact_text(kappa * earlier_kappa)})
        # kappa y + (1 - kappa) is 1 + kappa (y - 1), and exactly y at kappa 1 and 1 at kappa 0
        y = kappa * np.asarray(y, dtype=float) + (1.0 - kappa)
        earlier = self.provenance.get("forceVelocityScale", "1")
        try:
            earlier_kappa = float(earlier)
        except ValueError:
            earlier_kappa = math.nan
        if not 0.0 <= earlier_kappa <= 1.0:
            raise ValueError(f"the model's provenance item forceVelocityScale is {earlier!r}, not a number in [0, 1] "
                             f"(the scale its curve already has); correct or delete that item in "
                             f"{self.path or 'the model file'}")
        return replace(self, curves={**self.curves, "forceVelocity": (np.array(x, dtype=float), y)},
                       provenance={**self.provenance, "forceVelocityScale": _exact_text(kappa * earlier_kappa)})

    def subset(self, dof_names) -> Model:
        """The model restricted to ``dof_names`` and the MTUs spanning them (model order kept)."""
        dofs = [self.dof(n) for n in dof_names]
        keep = {m for d in dofs for m in d.mtus}
        return replace(self, mtus=[m for m in self.mtus if m.name in keep], dofs=dofs)


def _exact_text(value: float) -> str:
    """The shortest decimal text that reads back as exactly ``value`` ("0.25", not "0.250000"; a
    product of repeated scales keeps every digit).
    """
    return np.format_float_positional(float(value), trim="-")


@dataclass
class ExcitationSpec:
    """Where a trial's excitations come from and how channels map to MTUs.

    ``kind`` is ``"envelope"`` (normalised linear envelopes), ``"raw"`` (raw EMG: the envelope
    is computed), ``"cst"`` (cumulative spike trains) or ``"muTwitch"`` (motor-unit-specific
    twitch activations, used as the twitch response: Eq. 1 is not applied again). ``mapping`` maps an MTU name to a
    list of ``(channel, weight)``; an empty list means the MTU gets no excitation; MTUs not in
    the mapping use the channel of the same name.
    """

    file: Path
    kind: str = "envelope"
    mapping: dict[str, list[tuple[str, float]]] = field(default_factory=dict)
    band_hz: tuple[float, float] = (30.0, 300.0)
    lowpass_hz: float = 6.0
    smoothing_s: float | None = None
    #: subtract each channel's value at this percentile over the trial (its floor), clip at 0
    baseline_percentile: float | None = None
    line: int | None = None
    #: raw EMG: Butterworth order, forward-backward (zero-phase) filtering, "full" or "half" rectification
    order: int = 2
    zero_phase: bool = True
    rectification: str = "full"

    def envelope_settings(self) -> dict:
        """The envelope pipeline of raw EMG, as stated in the setup (for outputs and comparisons)."""
        return {"band_pass_hz": list(self.band_hz), "rectification": self.rectification,
                "low_pass_hz": self.lowpass_hz, "order": self.order, "zero_phase": self.zero_phase}


@dataclass
class EmgNormalisationSpec:
    """``<emgNormalisation>`` of a setup: what each raw EMG channel's envelope is divided by.

    Per channel, the first that applies: a given ``value`` (volts); the maximum of its envelope
    over the ``mvc`` recordings that have it (``(file, channels or None, line)``); by ``method``:
    ``"trial"`` (each trial's own maximum, the default), ``"maxOverTrials"`` (the maximum over
    ``recordings``: the named trials' files and the extra recordings, ``(name, file, line)``), or
    ``"mvc"`` (every channel used must have an MVC recording). ``envelope`` is the envelope
    pipeline of the setup's raw trials (one for all of them), applied to every recording.
    """

    method: str = "trial"
    recordings: list = field(default_factory=list)
    mvc: list = field(default_factory=list)
    values: dict = field(default_factory=dict)
    envelope: ExcitationSpec | None = None
    line: int | None = None
    #: the raw EMG files of every trial of the setup (a calibration's validation trials too), whose
    #: channels a ``value`` must name
    trial_files: list = field(default_factory=list)
    #: the divisors once computed (nmsctl.pipeline.emg_normalisation), shared by the trials
    result: object = field(default=None, repr=False, compare=False)


@dataclass
class MomentsSpec:
    """An inverse-dynamics moments file and (optionally) explicit DOF → column names."""

    file: Path
    columns: dict[str, str] = field(default_factory=dict)
    line: int | None = None


@dataclass
class Trial:
    """One trial of a run setup. Either ``joint_angles`` or ``mtu_lengths`` (+ moment arms)."""

    name: str
    excitations: ExcitationSpec
    joint_angles: Path | None = None
    angle_columns: dict[str, str] = field(default_factory=dict)
    angles_in_degrees: bool | None = None
    mtu_lengths: Path | None = None
    moment_arms: dict[str, Path] = field(default_factory=dict)
    moments: list[MomentsSpec] = field(default_factory=list)
    time_range: tuple[float, float] | None = None
    line: int | None = None
    lines: dict[str, int] = field(default_factory=dict)


@dataclass
class RunSetup:
    """A validated ``nmsctl run`` setup."""

    path: Path
    model: Model
    trials: list[Trial]
    tendon: str = "stiff"
    activation: str = "exponential"
    dofs: list[str] | None = None
    results_dir: Path = Path("results")
    tolerance: float = 1e-6
    write_sto: bool = True
    input_files: list[Path] = field(default_factory=list)
    lines: dict[str, int] = field(default_factory=dict)
    #: None (nmsctl's model) or "ceinms09" (reproduce the CEINMS 0.9 binary, see pipeline.forward)
    compatibility: str | None = None
    #: closed-loop mode (``<mode>``); None is open loop
    mode: ModeSpec | None = None
    #: ``<emgNormalisation>``; None: each raw trial normalised to its own maxima
    normalisation: EmgNormalisationSpec | None = None
    #: ``<unmappedMTUs policy=...>``: "error" (default), "zero" or "synthesise"; and its line
    unmapped_policy: str = "error"
    unmapped_line: int | None = None


@dataclass
class ModeSpec:
    """A closed-loop mode (``<mode>`` of a run setup, or a CEINMS execution file).

    ``kind`` is one of ``openLoop``, ``staticOptimisation``, ``emgAssisted``, ``hybrid``,
    ``synergyExtrapolation``. Weights of the per-frame objective (see :mod:`nmsctl.closedloop`):
    ``moment_weight`` (CEINMS alpha), ``tracking_weight`` (CEINMS beta), ``excitation_weight``
    (CEINMS gamma). ``tracked``/``predicted`` are MTU names (None: the mode's default lists).
    """

    kind: str = "openLoop"
    moment_weight: float = 1.0
    excitation_weight: float = 1.0
    tracking_weight: float = 1.0
    tracked: list[str] | None = None
    predicted: list[str] | None = None
    lower: float = 0.0
    upper: float = 1.0
    max_adjustment: float | None = None
    synergies: int = 4
    source: Path | None = None
    line: int | None = None
    #: CEINMS execution settings read but not used (e.g. the annealing parameters), for the record
    ignored: list[str] = field(default_factory=list)
