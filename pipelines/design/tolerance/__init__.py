"""Production variation: from tolerances to the share of built units outside spec.

A tolerance file (``pipelines.design.tolerance_file``) says how the fields of a design vary
from unit to unit. One idea a module:

- ``sampling``: built units, a scrambled Sobol' sequence mapped through each field's
  distribution (a Gaussian copula for correlated fields);
- ``surface``: their CTQs on the per-CTQ champion with its calibrated standard deviation,
  or on a cubic response surface of it that reproduces it inside the cloud;
- ``share``: per CTQ the mean, sd, percentiles, Cpk and the share outside spec, its
  interval with the model's error as one offset for the whole cloud;
- ``failure_point``: small shares by importance sampling at the most probable failure
  point;
- ``sensitivity``: which tolerance to tighten first (Sobol indices on the tolerance
  distribution, SALib);
- ``analysis``: all of that for one design (``analyse`` -> ``Analysis``);
- ``allocation``: the widest tolerance of one field that keeps the share at a target;
- ``full_model``: the check on the full model (its units as a data set of their own, the
  KS distance, the share with its Clopper-Pearson interval, the one-at-a-time ranking);
- ``study``: the study end to end (``tolerance_study(ToleranceOptions(...))`` ->
  ``ToleranceStudy``), as ``hst tolerance`` and the explorer run it.
"""
