"""Analyses of decoded motor units: properties, coherence, synergies.

* :mod:`nmsctl.analysis.units` -- per-unit discharge properties (rates, CoV of intervals,
  recruitment/de-recruitment thresholds), MUAP amplitude and location, conduction velocity.
* :mod:`nmsctl.analysis.coherence` -- pooled coherence between cumulative spike trains of
  disjoint groups of units (common synaptic input).
* :mod:`nmsctl.analysis.synergies` -- non-negative matrix factorisation with the number of
  modules chosen by variance accounted for.
"""
