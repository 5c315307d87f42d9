"""The MTU parameters and curves of a :class:`~nmsctl.model.Model`, as the solvers take them.

Shared by the pipeline, the closed-loop solver and the calibration (which varies the
:data:`FORWARD_PARAMETERS` over parameter sets).
"""
from __future__ import annotations

import numpy as np

from nmsctl.model import Model
from nmsctl.mtu.curves import Curve, CurveSet
from nmsctl.mtu.parameters import MTUParameters

__all__ = ["FORWARD_PARAMETERS", "curve_set", "model_parameters", "mtu_parameters"]

#: The model's curve names (XML) -> :class:`~nmsctl.mtu.curves.CurveSet` attributes.
_CURVE_ATTRS = {
    "activeForceLength": "active_force_length",
    "passiveForceLength": "passive_force_length",
    "forceVelocity": "force_velocity",
    "tendonForceStrain": "tendon_force_strain",
}

#: Every per-MTU parameter the forward model reads (calibration varies them per parameter set).
FORWARD_PARAMETERS = ("c1", "c2", "shape_factor", "em_delay", "optimal_fibre_length", "pennation_angle",
                      "tendon_slack_length", "max_isometric_force", "strength_coefficient",
                      "max_contraction_velocity", "damping", "percentage_change")


def curve_set(model: Model) -> CurveSet:
    """The model's curves: its named curve set (CEINMS' defaults unless ``<curveSet>`` says
    otherwise, with its ``<curveParameters>``), with the model's own point lists replacing curves.
    """
    base = CurveSet.named(model.curve_set, **model.curve_parameters)
    overrides = {_CURVE_ATTRS[k]: Curve.from_points(x, y, name=k) for k, (x, y) in model.curves.items()}
    return base.with_overrides(**overrides) if overrides else base


def mtu_parameters(model: Model, mtu_names) -> MTUParameters:
    """The MTU parameter arrays in ``mtu_names`` order."""
    p = model.parameter_array
    return MTUParameters.from_arrays(
        optimal_fibre_length=p("optimal_fibre_length", mtu_names),
        pennation_at_optimal=p("pennation_angle", mtu_names),
        tendon_slack_length=p("tendon_slack_length", mtu_names),
        max_isometric_force=p("max_isometric_force", mtu_names),
        strength_coefficient=p("strength_coefficient", mtu_names),
        max_contraction_velocity=p("max_contraction_velocity", mtu_names),
        damping=p("damping", mtu_names),
        percentage_change=p("percentage_change", mtu_names),
    )


def model_parameters(model: Model, mtu_names) -> dict[str, np.ndarray]:
    """Every per-MTU parameter of the forward model, as arrays of shape (n_mtus,)."""
    return {k: model.parameter_array(k, mtu_names) for k in FORWARD_PARAMETERS}
