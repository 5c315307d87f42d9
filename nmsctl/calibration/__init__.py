"""Subject-specific calibration against inverse-dynamics moments.

:mod:`parameters` maps a vector of calibrated values to per-MTU model arrays (sharing and
ranges), :mod:`objective` evaluates many parameter sets at once with the same forward model as
``nmsctl run``, :mod:`optimizers` holds the search methods, and :mod:`calibrate` runs the steps.
"""
