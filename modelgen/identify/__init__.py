"""Identification of friction laws from tribometer measurements (paper section 2.3).

* :mod:`.tvr` — Total-Variation-Regularised derivatives and smoothing.
* :mod:`.sparse` — sparse regression (STRidge) with the selection of eq. (21).
* :mod:`.library` — candidate-term libraries: known structure from a law, full polynomial.
* :mod:`.fit` — per-application fits and the procedure-wide map.
* :mod:`.bands` — simulation of fitted laws and bias bands.
"""

from .tvr import differentiate, smooth

__all__ = ["differentiate", "smooth"]
