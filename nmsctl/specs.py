"""Parameter definitions shared by the setup readers and the numerics (plain data, no numerics).

The setup readers in :mod:`nmsctl.setup` check values against these definitions and the
numerics packages (:mod:`nmsctl.decomposition`, :mod:`nmsctl.calibration`) use them, so neither
side imports the other's internals.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nmsctl.model import MTU_PARAMETERS

__all__ = ["DECOMPOSER_DEFAULTS", "MTU_RANGES", "SHAPE_FACTOR_RANGES", "ADMISSIBLE", "CALIBRATABLE",
           "FIBRE_SHIFT_TENDON_CAP", "ParameterSpec", "fibre_length_shift_range"]

# ------------------------------------------------------------------------------ decomposition
#: Default parameters of :class:`~nmsctl.decomposition.Decomposer` (also the defaults of the
#: decomposition setup XML).
DECOMPOSER_DEFAULTS = dict(
    band_low=20.0,
    band_high=500.0,
    powerline="auto",
    bad_channels="auto",
    extension_factor=None,
    extension_target=1000,
    whitening_threshold="auto",
    contrast="skew",
    max_sources=128,
    batch_size=16,
    max_iter=25,
    tol=1e-4,
    fixed_point_stride=2,
    refine_iter=10,
    min_distance_s=0.02,
    sil_threshold=0.9,
    sil_threshold_regular=0.9,
    max_cov_regular=0.4,
    search_sil_threshold=0.9,
    min_discharges=10,
    duplicate_roa=0.3,
    duplicate_tolerance_s=0.001,
    duplicate_max_lag_s=0.03,
    deflation="peel",
    deflation_lags=None,
    patience=2,
    final_iter=3,
    final_peel=True,
    template_window_s=0.025,
    dtype="float32",
    n_threads="auto",
)

# -------------------------------------------------------------------------------- calibration
#: Admissible ranges of the MTU parameters, the one definition the model reader
#: (:mod:`nmsctl.setup.model_xml`) and the calibration setup reader check against:
#: (attribute, low, high, low open, high open, XML name). The upper bounds are far beyond any human
#: muscle (e.g. 100 kN, a 1 m fibre) and catch unit slips (millimetres for metres) and absurd values
#: such as 1e300. The shape factor's range depends on the activation model (``SHAPE_FACTOR_RANGES``).
MTU_RANGES = (
    ("c1", -1.0, 0.0, True, True, "c1"), ("c2", -1.0, 0.0, True, True, "c2"),
    ("optimal_fibre_length", 0.0, 1.0, True, False, "optimalFibreLength"),
    ("tendon_slack_length", 0.0, 2.0, True, False, "tendonSlackLength"),
    ("max_isometric_force", 0.0, 1e5, True, False, "maxIsometricForce"),
    ("strength_coefficient", 0.0, 100.0, True, False, "strengthCoefficient"),
    ("max_contraction_velocity", 0.0, 100.0, True, False, "maxContractionVelocity"),
    ("pennation_angle", 0.0, np.pi / 2, False, True, "pennationAngle"),
    ("em_delay", 0.0, 1.0, False, False, "emDelay"),
    ("damping", 0.0, 100.0, False, False, "damping"),
    ("percentage_change", 0.0, 1.0, False, False, "percentageChange"),
)
#: Shape factor A of Eq. 2 per activation model: (low, high); exponential -3 < A <= 0, piecewise
#: 0 < A <= 0.12.
SHAPE_FACTOR_RANGES = {"exponential": (-3.0, 0.0), "piecewise": (0.0, 0.12)}
#: admissible ranges (low, high, low open, high open) of each calibratable attribute: exactly what
#: the model reader accepts, so that a calibrated model can always be read back (the shape
#: factor's is the union over the activation models; a setup is checked against its own model's)
ADMISSIBLE = {attr: (lo, hi, lo_open, hi_open) for attr, lo, hi, lo_open, hi_open, _ in MTU_RANGES
              if attr != "pennation_angle"}
ADMISSIBLE["shape_factor"] = (-3.0, 0.12, True, False)
#: XML names of the calibratable parameters (every one of them reaches the forward model)
CALIBRATABLE = {k: v for k, v in MTU_PARAMETERS.items() if v in ADMISSIBLE}


#: a ``fibre_lengths`` shift never changes a tendon slack length by more than this share of its
#: own value: a tendon much shorter than its fibres (sartorius: 1.6 cm of tendon, 56 cm of fibre)
#: would otherwise be shortened below zero by a shift of a few hundredths of l0
FIBRE_SHIFT_TENDON_CAP = 0.5


def fibre_length_shift_range(lo: float, hi: float, tendon_slack, optimal_fibre_length) -> tuple[float, float]:
    """The shift range (in optimal fibre lengths) of a ``fibre_lengths`` component.

    ``[lo, hi]`` intersected, for every MTU the component sets, with ±:data:`FIBRE_SHIFT_TENDON_CAP`
    of its own tendon slack length in units of its optimal fibre length, so that
    l_ts0 + x l0 stays within (1 ± cap) l_ts0.
    """
    cap = float(np.min(FIBRE_SHIFT_TENDON_CAP * np.asarray(tendon_slack) / np.asarray(optimal_fibre_length)))
    return max(lo, -cap), min(hi, cap)


@dataclass
class ParameterSpec:
    """One calibrated parameter as written in a calibration step.

    Attributes
    ----------
    name : str
        XML name (``c1``, ``strengthCoefficient`` …).
    sharing : {"global", "single", "groups"}
    groups : list of list of str
        For ``groups``: the MTU names of each group.
    mode : {"absolute", "relative", "fibre_lengths"}
        ``absolute``: the calibrated value is the value; ``relative``: a factor on each MTU's
        model value; ``fibre_lengths`` (tendon slack length only): a shift of each MTU's model
        value by that many of its optimal fibre lengths (``<fibreLengths>`` in a setup).
    lo, hi : float
    line : int or None
    """

    name: str
    sharing: str
    lo: float
    hi: float
    mode: str = "absolute"
    groups: list[list[str]] = field(default_factory=list)
    line: int | None = None

    @property
    def attribute(self) -> str:
        """The MTU attribute (model field) the parameter sets."""
        return CALIBRATABLE[self.name]

