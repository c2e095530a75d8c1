"""The loaded (braking) phase of one application and the normal-force offset.

A rig records samples before the pad is loaded and after it is released: the normal
force is sensor noise around the sensor's offset there, and a COF computed as
``F_t / F_n`` is meaningless. The loaded phase is found from the normal force alone:

* plateau ``P`` = the 95th percentile of ``|F_n|`` over the application's finite samples
  (robust to spikes and to the unloaded part, which is short against the braking);
* threshold = ``contact * P`` (default 5 %);
* the phase opens at the first run of ``hold`` consecutive samples (default 5) above the
  threshold and closes after the last such run, so a single spike neither opens nor
  closes it. Everything between is analysed as measured (a dip inside is not cut out).

The offset is estimated from the unloaded samples (outside the phase): their median,
refined three times over the samples within three noise sigmas of it (the noise sigma
from the samples' first differences, which a slow ramp does not inflate), so that the
lead-in of the force ramp below the threshold does not pull it up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .options import PLATEAU_QUANTILE

#: fewer unloaded samples than this and no offset is estimated
OFFSET_MIN_SAMPLES = 10
#: robust sigma of a normal distribution per median absolute deviation
MAD_SIGMA = 1.482602218505602


@dataclass(frozen=True)
class Phase:
    """Loaded phase: rows ``[start, stop)`` of the application (0-based), the force
    plateau and the threshold in N."""

    start: int
    stop: int
    plateau: float
    threshold: float


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and (exclusive) ends of the runs of True in a boolean vector."""
    edges = np.diff(np.concatenate([[0], mask.view(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def loaded_phase(force: np.ndarray, contact: float, hold: int) -> Phase | str:
    """The loaded phase of ``force`` (n,) in N, or the reason there is none (text)."""
    finite = np.isfinite(force)
    if not finite.any():
        return "no loaded phase: the normal force has no finite sample"
    plateau = float(np.quantile(np.abs(force[finite]), PLATEAU_QUANTILE))
    threshold = contact * plateau
    if not plateau > 0:
        return "no loaded phase: the normal force is zero throughout"
    with np.errstate(invalid="ignore"):
        above = force > threshold
    starts, ends = _runs(above)
    long = (ends - starts) >= hold
    if not long.any():
        median = float(np.median(force[finite]))
        if median < -threshold:
            return (f"no loaded phase: the normal force is negative (median {median:.4g} N); "
                    f"it must be positive in contact (sign of the force channel?)")
        return (f"no loaded phase: the normal force never exceeds {100 * contact:g} % of its plateau "
                f"({threshold:.4g} N of {plateau:.4g} N) for {hold} consecutive samples")
    return Phase(int(starts[long][0]), int(ends[long][-1]), plateau, float(threshold))


def force_offset(unloaded: np.ndarray) -> float:
    """Robust offset estimate (N) from the finite unloaded force samples (m,); NaN if too few."""
    values = unloaded[np.isfinite(unloaded)]
    if values.size < OFFSET_MIN_SAMPLES:
        return float("nan")
    d = np.diff(values)
    noise = MAD_SIGMA * float(np.median(np.abs(d - np.median(d)))) / np.sqrt(2.0)
    estimate = float(np.median(values))
    for _ in range(3):
        keep = np.abs(values - estimate) <= 3.0 * noise
        if not keep.any():
            break
        estimate = float(np.median(values[keep]))
    return estimate
