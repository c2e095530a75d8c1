"""How the reader prepares each application: contact phase, missing samples, offsets.

A rig export holds more than the braking itself: samples before the pad is loaded and
after it is released, sensor dropouts, single-sample spikes, a force-sensor offset. The
reader analyses only the *loaded phase* of each application and records every decision
(what was trimmed, bridged or subtracted) with the application; see ``docs/data.md``.

:class:`ReadOptions` holds the settings; every number here is documented there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ..errors import UserError

#: default contact threshold: fraction of the application's force plateau
CONTACT_FRACTION = 0.05
#: the plateau is this quantile of |F_n| over the application's finite samples
PLATEAU_QUANTILE = 0.95
#: the force must stay above (below) the threshold this many samples to open (close) the phase
CONTACT_HOLD = 5
#: default longest run of missing samples bridged inside the loaded phase, s
MAX_GAP_S = 0.5
#: longest run of non-physical samples (F_n < 0, mu outside [0, 2], T below absolute zero)
#: treated as missing; a longer run fails the application
MAX_EXCURSION = 3
#: Hampel test: half-width of the running median (samples) and threshold in robust sigmas
SPIKE_HALF_WIDTH = 5
SPIKE_SIGMAS = 8.0


@dataclass(frozen=True)
class ReadOptions:
    """Settings of the reader's preparation of each application.

    contact: the loaded phase is where F_n exceeds ``contact`` times the application's
        plateau (the 95th percentile of |F_n|), held for ``contact_hold`` samples;
        a fraction in (0, 1).
    contact_hold: samples (>= 1) the force must stay above the threshold to open the
        phase, and below it to close it.
    max_gap: longest run of missing samples (NaN/inf, spikes, short non-physical
        excursions, missing rows) bridged inside the loaded phase, s (>= 0); a longer
        run fails the application.
    force_offset: ``"none"`` (estimate and report the normal-force offset, subtract
        nothing), ``"auto"`` (subtract each application's own estimate) or a number in N
        (subtract that from every application).
    max_excursion: longest run (samples, >= 0) of non-physical values treated as missing.
    spike_sigmas: Hampel threshold in robust standard deviations (> 0; ``inf`` = off).
    spike_half_width: half-width of the Hampel running median, samples (>= 1).
    """

    contact: float = CONTACT_FRACTION
    contact_hold: int = CONTACT_HOLD
    max_gap: float = MAX_GAP_S
    force_offset: str | float = "none"
    max_excursion: int = MAX_EXCURSION
    spike_sigmas: float = SPIKE_SIGMAS
    spike_half_width: int = SPIKE_HALF_WIDTH

    def __post_init__(self):
        _check_fraction(self.contact)
        _check_int("contact_hold", self.contact_hold, 1)
        _check_int("max_excursion", self.max_excursion, 0)
        _check_int("spike_half_width", self.spike_half_width, 1)
        if not _is_number(self.max_gap) or not (math.isfinite(self.max_gap) and self.max_gap >= 0):
            raise UserError(f"max gap (--max-gap) must be a number of seconds >= 0, got {self.max_gap!r}")
        if not _is_number(self.spike_sigmas) or not self.spike_sigmas > 0:
            raise UserError(f"read option 'spike_sigmas' must be > 0, got {self.spike_sigmas!r}")
        object.__setattr__(self, "force_offset", parse_force_offset(self.force_offset))

    @classmethod
    def coerce(cls, options=None, **settings) -> ReadOptions:
        """A :class:`ReadOptions` from None, an instance or a mapping, updated by keywords."""
        if isinstance(options, cls):
            base = {f.name: getattr(options, f.name) for f in fields(cls)}
        elif options is None:
            base = {}
        elif isinstance(options, dict):
            base = dict(options)
        else:
            raise UserError(f"read options must be a ReadOptions or a mapping, got {type(options).__name__}")
        base.update({k: v for k, v in settings.items() if v is not None})
        unknown = sorted(set(base) - {f.name for f in fields(cls)})
        if unknown:
            raise UserError(f"unknown read option {unknown[0]!r} "
                            f"(known: {', '.join(f.name for f in fields(cls))})")
        return cls(**base)

    def describe(self) -> dict:
        """The settings as plain data (summary.json, ``data info --json``)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["plateau_quantile"] = PLATEAU_QUANTILE
        return out


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_fraction(value) -> None:
    if not _is_number(value) or not (0.0 < value < 1.0):
        raise UserError(f"contact threshold (--contact-threshold) must be a fraction of the force "
                        f"plateau in (0, 1), got {value!r}")


def _check_int(name: str, value, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise UserError(f"read option {name!r} must be an integer >= {low}, got {value!r}")


def parse_force_offset(value) -> str | float:
    """``"none"``, ``"auto"`` or a finite number of newtons (text or number)."""
    if _is_number(value):
        number = float(value)
    else:
        text = str(value).strip().lower()
        if text in ("none", "auto"):
            return text
        try:
            number = float(text)
        except ValueError:
            raise UserError(f"--force-offset expects auto, none or a number of newtons, got {value!r}") from None
    if not math.isfinite(number):
        raise UserError(f"--force-offset must be a finite number of newtons, got {value!r}")
    return number
