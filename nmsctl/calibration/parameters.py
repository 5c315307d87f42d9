"""Calibrated parameters: sharing (global / single / groups), ranges, vector <-> model arrays.

A range is ``absolute`` (the value itself), ``relative`` (a factor on each MTU's own value) or,
for the tendon slack length only, ``fibre_lengths``: a shift of each MTU's own tendon slack length
by ``x`` of its optimal fibre lengths, l_ts = l_ts0 + x l0 (never more than half its own tendon
slack length: :data:`FIBRE_SHIFT_TENDON_CAP`). A relative range moves the fibre
operating point by (factor − 1) l_ts0 / l0 optimal fibre lengths, which is 10 times the factor's
deviation for a tendon 10 times longer than its fibres (medial gastrocnemius): a shift in l0
bounds every MTU's operating-point change alike.

The definitions the setup reader shares (admissible ranges, calibratable names,
:class:`ParameterSpec`) live in :mod:`nmsctl.specs` and are re-exported here.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from nmsctl.model import Model
from nmsctl.specs import (  # noqa: F401 (re-exported)
    ADMISSIBLE,
    CALIBRATABLE,
    FIBRE_SHIFT_TENDON_CAP,
    ParameterSpec,
    fibre_length_shift_range,
)


@dataclass
class Component:
    """One entry of the parameter vector: which MTUs it sets and how."""

    spec: ParameterSpec
    label: str
    mtu_index: np.ndarray
    lo: float
    hi: float
    start: float


class ParameterSpace:
    """The parameter vector of a calibration step.

    Parameters
    ----------
    model : Model
        The model restricted to the step's MTUs (``mtu_names`` gives their order).
    specs : list of ParameterSpec
    held : iterable of str, optional
        Labels of components not calibrated: they keep the model's values (a step's
        ``unidentifiable="hold"`` refit holds the parameters its first fit could not identify).

    Notes
    -----
    Optimisers work on ``z`` in [0, 1]^k (``lo + z (hi - lo)``), so every component has the
    same scale.
    """

    def __init__(self, model: Model, specs: list[ParameterSpec], held=()):
        self.model = model
        self.mtu_names = model.mtu_names
        self.specs = specs
        self.held = sorted(set(held))
        self.base = {k: model.parameter_array(k) for k in ADMISSIBLE}
        #: the optimal fibre lengths, the unit of ``fibre_lengths`` ranges
        self.base_l0 = model.parameter_array("optimal_fibre_length")
        index = {m: i for i, m in enumerate(self.mtu_names)}
        comps = []
        for spec in specs:
            if spec.sharing == "global":
                sets = [(spec.name, list(range(len(self.mtu_names))))]
            elif spec.sharing == "single":
                sets = [(f"{spec.name}[{m}]", [index[m]]) for m in self.mtu_names]
            else:
                sets = [(f"{spec.name}[{'+'.join(g)}]", [index[m] for m in g if m in index]) for g in spec.groups]
                sets = [(lab, ix) for lab, ix in sets if ix]
            for label, ix in sets:
                if label in self.held:
                    continue
                ix = np.array(ix, dtype=int)
                lo, hi = spec.lo, spec.hi
                if spec.mode == "relative":
                    start = 1.0
                elif spec.mode == "fibre_lengths":
                    start = 0.0
                    lo, hi = fibre_length_shift_range(spec.lo, spec.hi, self.base[spec.attribute][ix],
                                                      self.base_l0[ix])
                else:
                    start = float(np.mean(self.base[spec.attribute][ix]))
                comps.append(Component(spec, label, ix, lo, hi, float(np.clip(start, lo, hi))))
        self.components = comps

    @property
    def size(self) -> int:
        """Number of free parameters."""
        return len(self.components)

    @property
    def labels(self) -> list[str]:
        """One label per free parameter (``name:scope``)."""
        return [c.label for c in self.components]

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds, shape (size,)."""
        return np.array([c.lo for c in self.components])

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds, shape (size,)."""
        return np.array([c.hi for c in self.components])

    def start(self) -> np.ndarray:
        """The model's own values (or factor 1), clipped into the ranges, in [0, 1] units."""
        return self.to_unit(np.array([c.start for c in self.components]))

    def to_unit(self, x):
        """``x`` in units of each parameter's range: 0 at the lower bound, 1 at the upper."""
        return (np.asarray(x, dtype=float) - self.lower) / (self.upper - self.lower)

    def from_unit(self, z):
        """Inverse of :meth:`to_unit`, with ``z`` clipped to [0, 1] (inside the bounds)."""
        z = np.clip(np.asarray(z, dtype=float), 0.0, 1.0)
        return self.lower + z * (self.upper - self.lower)

    def arrays(self, z) -> dict[str, np.ndarray]:
        """Per-MTU arrays (n_sets, n_mtus) of every calibrated attribute for ``z`` (n_sets, k)."""
        x = self.from_unit(np.atleast_2d(z))
        out = {}
        for k, c in enumerate(self.components):
            attr = c.spec.attribute
            if attr not in out:
                out[attr] = np.tile(self.base[attr], (x.shape[0], 1))
            if c.spec.mode == "relative":
                out[attr][:, c.mtu_index] = self.base[attr][c.mtu_index][None, :] * x[:, k : k + 1]
            elif c.spec.mode == "fibre_lengths":
                out[attr][:, c.mtu_index] = (self.base[attr][c.mtu_index][None, :]
                                             + self.base_l0[c.mtu_index][None, :] * x[:, k : k + 1])
            else:
                out[attr][:, c.mtu_index] = x[:, k : k + 1]
        return out

    def apply(self, z, model: Model | None = None) -> Model:
        """A copy of ``model`` (default: the step's model) with the calibrated values of ``z``."""
        model = self.model if model is None else model
        arrays = {k: v[0] for k, v in self.arrays(np.atleast_2d(z)).items()}
        by_name = {m: i for i, m in enumerate(self.mtu_names)}
        mtus = []
        for m in model.mtus:
            if m.name in by_name:
                i = by_name[m.name]
                m = replace(m, **{attr: float(v[i]) for attr, v in arrays.items()})
            mtus.append(m)
        return replace(model, mtus=mtus)

    def table(self, z) -> list[dict]:
        """Final values with their bounds, for calibration.json."""
        x = self.from_unit(z)
        return [{"parameter": c.label, "name": c.spec.name, "sharing": c.spec.sharing, "mode": c.spec.mode,
                 "value": float(v), "lower": c.lo, "upper": c.hi, "start": c.start,
                 "mtus": [self.mtu_names[i] for i in c.mtu_index],
                 "at_bound": bool(np.isclose(v, c.lo) or np.isclose(v, c.hi))}
                for c, v in zip(self.components, x)]
