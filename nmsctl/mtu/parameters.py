"""Parameters and state of Hill-type MTUs: :class:`MTUParameters` (inputs of the solvers) and
:class:`MTUState` (their outputs), one column per MTU (or per MTU and parameter set).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["MTUParameters", "MTUState"]

_PARAM_DEFAULTS = {
    "strength_coefficient": 1.0,
    "max_contraction_velocity": 10.0,
    "damping": 0.0,
    "percentage_change": 0.15,
}
_PARAM_REQUIRED = ("optimal_fibre_length", "pennation_at_optimal", "tendon_slack_length",
                   "max_isometric_force")


@dataclass(frozen=True, eq=False)
class MTUParameters:
    """Hill-type MTU parameters, one entry per MTU (arrays of shape (m,), SI units).

    Attributes
    ----------
    optimal_fibre_length : ndarray
        ``l0`` [m], > 0.
    pennation_at_optimal : ndarray
        ``phi0`` [rad], in [0, pi/2).
    tendon_slack_length : ndarray
        ``l_ts`` [m], > 0.
    max_isometric_force : ndarray
        ``F_max`` [N], > 0.
    strength_coefficient : ndarray
        ``s`` (dimensionless), > 0; the effective force is ``F_max * s``.
    max_contraction_velocity : ndarray
        ``vmax`` [optimal fibre lengths / s], > 0.
    damping : ndarray
        Fibre damping coefficient (× ``F_iso`` per unit normalised velocity), >= 0.
    percentage_change : ndarray
        ``gamma`` of the activation-dependent optimal fibre length, > -1.
    names : tuple of str or None
        MTU names, used in messages only.
    """

    optimal_fibre_length: np.ndarray
    pennation_at_optimal: np.ndarray
    tendon_slack_length: np.ndarray
    max_isometric_force: np.ndarray
    strength_coefficient: np.ndarray
    max_contraction_velocity: np.ndarray
    damping: np.ndarray
    percentage_change: np.ndarray
    names: tuple | None = None

    @classmethod
    def from_arrays(cls, names=None, **kw) -> MTUParameters:
        """Validated parameters from arrays (or scalars broadcast to the number of MTUs).

        Parameters
        ----------
        names : sequence of str, optional
            MTU names for messages.
        **kw : array_like
            ``optimal_fibre_length``, ``pennation_at_optimal`` (radians), ``tendon_slack_length``,
            ``max_isometric_force`` are required; ``strength_coefficient`` (1),
            ``max_contraction_velocity`` (10 l0/s), ``damping`` (0) and ``percentage_change``
            (0.15) default as shown.

        Returns
        -------
        MTUParameters

        Raises
        ------
        ValueError
            Unknown or missing parameter, inconsistent lengths, or a value out of range (the
            message names the parameter, the MTU index (and name) and the value).
        """
        known = set(_PARAM_REQUIRED) | set(_PARAM_DEFAULTS)
        unknown = sorted(set(kw) - known)
        if unknown:
            raise ValueError(f"unknown MTU parameter(s) {', '.join(unknown)}; expected "
                             f"{', '.join(sorted(known))}")
        missing = [k for k in _PARAM_REQUIRED if k not in kw]
        if missing:
            raise ValueError(f"missing MTU parameter(s): {', '.join(missing)}")
        # np.array copies, so freezing the arrays below never touches the caller's.
        values = {k: np.atleast_1d(np.array(kw.get(k, _PARAM_DEFAULTS.get(k)), dtype=np.float64))
                  for k in (*_PARAM_REQUIRED, *_PARAM_DEFAULTS)}
        for k, v in values.items():
            if v.ndim != 1:
                raise ValueError(f"MTU parameter {k} must be 1-D (one value per MTU), got shape {v.shape}")
        # The number of MTUs comes from the names, else from the optimal fibre lengths, else
        # from any non-scalar parameter; scalars are broadcast.
        if names is not None:
            names = tuple(str(n) for n in names)
            m = len(names)
        elif values["optimal_fibre_length"].size > 1:
            m = values["optimal_fibre_length"].size
        else:
            m = max(v.size for v in values.values())
        for k, v in values.items():
            if v.size == 1 and m > 1:
                values[k] = np.full(m, v[0])
            elif v.size != m:
                raise ValueError(f"MTU parameter {k} has {v.size} values, expected {m} (one per MTU)")

        def where(k, idx):
            label = f"MTU {idx}" + (f" ('{names[idx]}')" if names else "")
            return f"{k} of {label} = {values[k][idx]!r}"

        rules = {
            "optimal_fibre_length": (lambda v: v > 0, "must be > 0 (metres)"),
            "tendon_slack_length": (lambda v: v > 0, "must be > 0 (metres)"),
            "max_isometric_force": (lambda v: v > 0, "must be > 0 (newtons)"),
            "strength_coefficient": (lambda v: v > 0, "must be > 0"),
            "max_contraction_velocity": (lambda v: v > 0, "must be > 0 (optimal lengths per second)"),
            "pennation_at_optimal": (lambda v: (v >= 0) & (v < np.pi / 2),
                                     "must be in [0, pi/2) radians (convert degrees on import)"),
            "damping": (lambda v: v >= 0, "must be >= 0"),
            "percentage_change": (lambda v: v > -1, "must be > -1 so that l0(a) stays positive"),
        }
        for k, (ok, text) in rules.items():
            v = values[k]
            bad = np.flatnonzero(~(np.isfinite(v) & ok(v)))
            if bad.size:
                raise ValueError(f"{where(k, bad[0])} {text}")
        for v in values.values():
            v.setflags(write=False)
        return cls(**values, names=names)

    @property
    def n_mtus(self) -> int:
        """Number of MTUs."""
        return int(self.optimal_fibre_length.size)

    @property
    def effective_max_force(self) -> np.ndarray:
        """``F_iso = F_max * strength_coefficient`` [N]."""
        return self.max_isometric_force * self.strength_coefficient

    @property
    def thickness(self) -> np.ndarray:
        """Constant fibre 'thickness' ``h = l0 sin(phi0)`` [m]."""
        return self.optimal_fibre_length * np.sin(self.pennation_at_optimal)


@dataclass(frozen=True, eq=False)
class MTUState:
    """Results of an MTU solve; every array has shape (n_frames, n_mtus).

    Attributes
    ----------
    fibre_length : ndarray
        ``l_m`` [m].
    norm_fibre_length : ndarray
        ``l_m / l0``.
    fibre_velocity : ndarray
        ``v_m`` [m/s], positive when lengthening: the velocity used in the force–velocity
        relation, i.e. the spline derivative of the stiff-tendon history (stiff tendon, first
        elastic pass) or of the previous pass's fibre lengths (later elastic passes).
    norm_fibre_velocity : ndarray
        ``clip(v_m / (l0(a) vmax), -1, 1)``: the value used in the force–velocity curve.
    pennation : ndarray
        ``phi`` [rad].
    tendon_length : ndarray
        ``l_t`` [m] (``l_ts`` for a stiff tendon).
    tendon_strain : ndarray
        ``(l_t - l_ts) / l_ts`` (0 for a stiff tendon).
    force : ndarray
        MTU force ``F_m cos(phi)`` [N].
    active_force : ndarray
        Active fibre force ``F_iso a fa fv`` [N] (along the fibre).
    passive_force : ndarray
        Passive fibre force ``F_iso (fp + damping v~)`` [N] (elastic + viscous, along the fibre);
        ``active_force + passive_force = F_m``.
    muscle_stiffness : ndarray
        ``K_m = dF_m/dl_m`` along the fibre [N/m] (Eq. 5 / l0).
    muscle_stiffness_mtu : ndarray
        Fibre stiffness projected on the MTU line, used in the series law [N/m].
    tendon_stiffness : ndarray
        ``K_t`` [N/m] (``inf`` for a stiff tendon).
    mtu_stiffness : ndarray
        ``K_MTU`` from the series law (Eq. 4) [N/m].
    converged : ndarray of bool
        Equilibrium found (always True for a stiff tendon).
    iterations : ndarray of int16
        Residual evaluations inside the bracket in the reported pass (0 for a stiff tendon or a
        fallback frame; the two bracket-end evaluations are not counted).
    residual : ndarray
        Equilibrium residual ``F_m cos(phi) - F_t`` [N] (0 for a stiff tendon).
    n_failed : int
        Number of (frame, MTU) pairs with ``converged == False``.
    n_passes : int
        Offline velocity pass whose result is reported (1 for a stiff tendon).
    pass_change : float
        ``max |Δ(l_m/l0)|`` between the reported pass and the one before it (NaN for one pass).

    Notes
    -----
    The arrays are transposed views of MTU-major buffers (Fortran-ordered); use
    ``np.ascontiguousarray`` if a C-ordered copy is needed.
    """

    fibre_length: np.ndarray
    norm_fibre_length: np.ndarray
    fibre_velocity: np.ndarray
    norm_fibre_velocity: np.ndarray
    pennation: np.ndarray
    tendon_length: np.ndarray
    tendon_strain: np.ndarray
    force: np.ndarray
    active_force: np.ndarray
    passive_force: np.ndarray
    muscle_stiffness: np.ndarray
    muscle_stiffness_mtu: np.ndarray
    tendon_stiffness: np.ndarray
    mtu_stiffness: np.ndarray
    converged: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    n_failed: int = 0
    n_passes: int = 1
    pass_change: float = math.nan

    def arrays(self) -> dict:
        """The (n_frames, n_mtus) arrays by name."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("n_failed", "n_passes", "pass_change")}
