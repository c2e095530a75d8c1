"""Polymorphic uncertainty quantification of brake stability.

Aleatory uncertainty: one friction parameter set per tribometer application, described
by empirical CDFs (:mod:`.cdf`) with a block-bootstrap confidence interval over the
applications in procedure order (:mod:`.bootstrap`). Epistemic uncertainty: the
model-error band of each application as a triangular fuzzy number, propagated by
alpha-cuts (:mod:`.fuzzy`), with a local optimisation that checks the grid's extremes
(:mod:`.extremes`). Identification uncertainty: per-application parameter covariances
propagated to max Re (:mod:`.propagation`). Work is spread over one executor interface
(:mod:`modelgen.runtime.executor`); :mod:`.study` runs the whole study.
"""
