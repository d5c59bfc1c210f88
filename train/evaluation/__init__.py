"""The evaluation protocol, for every policy alike: ``protocol`` (fixed seeds, deterministic actions,
the metrics), ``splits`` (the held-out friction) and ``statistics`` (IQM, bootstrap intervals,
probability of improvement). It knows no learner: a run is evaluated as a policy object."""
