"""Polymorphic uncertainty quantification of brake stability.

Aleatory uncertainty: one friction parameter set per tribometer application, described
by empirical CDFs (:mod:`.cdf`) with a bootstrap confidence interval (:mod:`.bootstrap`).
Epistemic uncertainty: the model-error band of each application as a triangular fuzzy
number, propagated by alpha-cuts (:mod:`.fuzzy`). Work is spread over one executor
interface (:mod:`.executor`); :mod:`.study` runs the whole study.
"""
