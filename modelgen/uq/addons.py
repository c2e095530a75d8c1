"""The analyses the study adds to each model after its statistics, in one place.

Per model (each switchable in :class:`~.study.StudyOptions`, all on by default — their
cost is measured in ``docs/study.md``):

* the global check of the alpha-cut extremes (``extremes_check``; :func:`.checks.extremes_check`);
* the identification uncertainty propagated to max Re (``identification_draws``;
  :func:`.checks.identification`), combined with the refined band envelopes;
* the reference-value and time-scale sweeps of the similarity (``sweeps``;
  :mod:`.operating`), with the frozen-friction limit of every law with states taken from a
  constant-coefficient model of the same mechanics in the study (:mod:`.decomposition`);

and across models the decomposition of the shift of P(stable) between the constant and
the most detailed law (``comparison.decomposition``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import checks, decomposition, operating
from .pooled import borrowed_column
from .streams import seed_words
from .tasks import law_of
from ..runtime.progress import Stages


@dataclass
class Frozen:
    """The frozen-friction limit of one law with states: ``max_re`` (n,) of the constant
    law ``plain`` at the law's steady coefficient ``mu0`` (n,); None with ``reason``."""

    max_re: np.ndarray | None = None
    mu0: np.ndarray | None = None
    plain: str = ""
    reason: str = ""


def run_addons(studies: dict, sims: dict, options, stages: Stages) -> dict:
    """Add the entries to every ``ms.summary`` (and its applications.csv columns); returns
    ``{"decomposition": dict | None, "frozen": {model with states: Frozen}, "pair": (plain, rich)
    of the symbolic models (:func:`plain_and_rich`)}``."""
    for ms in studies.values():
        if ms.fe is not None:
            _matrix_model_entries(ms, options)
        else:
            _checks(ms, options, stages)
        if ms.summary.get("pooling", {}).get("available") and "borrowed" not in ms.columns:
            ms.columns["borrowed"] = borrowed_column(ms.records)   # also without P(stable | data)
    symbolic = {name: ms for name, ms in studies.items() if ms.fe is None}
    frozen = _frozen_limits(symbolic)
    for name, ms in studies.items():
        if name in sims:
            ms.columns["scale_factor"] = np.where(np.isfinite(ms.nominal), _scale(ms), np.nan)
        f = frozen.get(name)
        if f is not None and f.max_re is not None:
            ms.columns["mu0"] = f.mu0
            ms.columns["max_re_frozen"] = f.max_re
    if options.sweeps:
        with stages.stage("sweeps"):
            for name in symbolic:
                _sweeps(symbolic, name, sims.get(name), frozen.get(name, Frozen()),
                        _brake_frequency(symbolic[name], options))
    pair = plain_and_rich(symbolic)
    return {"decomposition": _decomposition(symbolic, pair, frozen, sims, options), "frozen": frozen, "pair": pair}


#: why the add-ons that re-evaluate the generated evaluator are not run for a matrix model
MATRIX_MODEL_REASON = ("not run for a matrix (FE) model: this check re-evaluates max Re through the generated "
                       "evaluator of a symbolic model, which a matrix model does not have")


def _matrix_model_entries(ms, options) -> None:
    """The add-on entries of a matrix model, each saying that and why it was not run."""
    if options.extremes_check:
        ms.summary["fuzzy"]["extremes_check"] = {"run": False, "reason": MATRIX_MODEL_REASON}
    if options.identification_draws > 0:
        ms.summary["identification"] = {"available": False, "reason": MATRIX_MODEL_REASON}
        if "pooling" in ms.summary:
            ms.summary["pooling"]["p_stable"] = {"available": False, "reason": MATRIX_MODEL_REASON}
    if options.sweeps and ms.n_law_states():
        ms.summary["time_scale_sweep"] = {"available": False, "reason": MATRIX_MODEL_REASON}


def _checks(ms, options, stages: Stages) -> None:
    """The extremes check and the identification uncertainty of one model; their draws are
    keyed by the study's seed and the model's own content (:mod:`.streams`), never by its
    place among the study's models."""
    s = _scale(ms)
    envelopes = None
    if options.extremes_check:
        with stages.stage(f"extremes check {ms.label}"):
            entry, check = checks.extremes_check(ms, s)
            ms.summary["fuzzy"]["extremes_check"] = entry
            if check is not None:
                envelopes = (check.lower, check.upper)
    if options.identification_draws > 0:
        with stages.stage(f"identification uncertainty {ms.label}"):
            if envelopes is None:
                envelopes = ms.grid.envelope(np.where(np.isfinite(ms.nominal)[:, None], ms.values, np.nan))
            entry, columns = checks.identification(ms, s, seed_words(options.seed, 0x1D, ms.model),
                                                   options.identification_draws, *envelopes)
            ms.summary["identification"] = entry
            ms.columns.update(columns)
        if ms.summary.get("pooling", {}).get("available"):
            from .pooled import stability_probabilities

            with stages.stage(f"P(stable | data) {ms.label}"):
                entry, columns = stability_probabilities(ms, s, seed_words(options.seed, 0x9B, ms.model),
                                                         options.identification_draws)
                ms.summary["pooling"].update(entry)
                ms.columns.update(columns)
    from .agreement import compare

    ms.summary["p_stable_agreement"] = compare(ms.summary, ms.columns.get("p_stable_given_data"))


def _sweeps(studies: dict, name: str, sim, frozen: Frozen,
            brake_frequency: tuple[float | None, str] = (None, "")) -> None:
    ms = studies[name]
    if sim is not None:
        ms.summary["reference_sensitivity"] = operating.reference_sweep(ms, sim)
    sweep = operating.time_scale_sweep(ms, _scale(ms), frozen.max_re, _frozen_source(studies, name, frozen))
    if sweep.get("available") and sweep.get("frozen_limit") is None:
        sweep["frozen_limit_reason"] = frozen.reason
    elif sweep.get("available"):
        freq = decomposition.dominant_frequency(studies[frozen.plain], frozen.mu0)
        freq = freq[np.isfinite(freq) & np.isfinite(ms.nominal)]
        mode = float(np.median(freq)) if freq.size else None
        sweep["frozen_limit"]["mode_frequency_hz"] = mode
        brake_hz, source = brake_frequency
        sweep["physical_time_scale"] = operating.physical_time_scale(ms, _scale(ms), mode, brake_hz, source)
    ms.summary["time_scale_sweep"] = sweep


def _brake_frequency(ms, options) -> tuple[float | None, str]:
    """The squeal frequency (Hz) of the brake the model stands for: ``--brake-frequency``, else None."""
    value = getattr(options, "brake_frequency", None)
    return (float(value), "--brake-frequency") if value is not None else (None, "")


def _scale(ms) -> np.ndarray:
    return ms.scale if ms.scale is not None else np.ones(ms.nominal.size)


def comparison_pair(states: dict, allows=None) -> tuple[str | None, str | None]:
    """The comparison's pair ``(plain, rich)`` by a rule that does not depend on the order of
    ``--models``: ``rich`` the law with the most states (ties: the model name that sorts
    first), ``plain`` a law without states, those that ``allows(plain, rich)`` (a constant
    coefficient on the same mechanics: the decomposition) first, then by name. ``states``:
    model name -> number of law states. None where there is no such model."""
    most = max(states.values()) if states else 0
    rich = sorted(n for n, k in states.items() if k == most and most > 0)
    if not rich:
        return (min((n for n, k in states.items() if k == 0), default=None)), None
    plains = sorted((n for n, k in states.items() if k == 0),
                    key=lambda n: (not (allows is not None and allows(n, rich[0])), n))
    return (plains[0] if plains else None), rich[0]


def plain_and_rich(studies: dict) -> tuple[str | None, str | None]:
    """The comparison's pair among ``studies`` (:func:`comparison_pair`; the decomposition is
    allowed where the plain law is a constant coefficient on the rich law's mechanics)."""
    return comparison_pair({n: ms.n_law_states() for n, ms in studies.items()},
                           lambda p, r: _allows_frozen_limit(studies[p], studies[r]))


def _allows_frozen_limit(plain, rich) -> bool:
    return (decomposition.constant_coefficient_parameter(plain.model) is not None
            and decomposition.same_mechanics(plain.model, rich.model))


def _frozen_limits(studies: dict) -> dict:
    """Every model with states -> :class:`Frozen` from the constant-coefficient models of the
    study in the order of their names (the first that allows it: a constant coefficient on
    the same mechanics), never in the order of ``--models``. Every such model gives the same
    max Re (the mechanics see the constant law's coefficient alone, at ``mu_0``); the rule
    fixes which one the entry names as its source."""
    plains = sorted(n for n, ms in studies.items()
                    if decomposition.constant_coefficient_parameter(ms.model) is not None)
    out = {}
    for name, ms in studies.items():
        if ms.n_law_states() == 0:
            continue
        out[name] = Frozen(reason="no constant-coefficient model in the study")
        for plain in plains:
            max_re, mu0, reason = decomposition.frozen_limit(studies[plain], ms)
            out[name] = Frozen(max_re, mu0, plain if max_re is not None else "", reason)
            if max_re is not None:
                break
    return out


def _frozen_source(studies: dict, name: str, f: Frozen) -> str:
    if f.max_re is None:
        return ""
    return (f"{studies[f.plain].label} model ({f.plain}) at the {studies[name].label} law's steady-state "
            f"coefficient mu_0 of each application: the limit of slow friction dynamics")


def _decomposition(studies: dict, pair: tuple, frozen: dict, sims: dict, options) -> dict | None:
    """The Coulomb -> dynamic-law decomposition of the comparison ``pair`` (plain, rich), or None."""
    plain, rich = pair
    if plain is None or rich is None:
        return None
    f = frozen.get(rich, Frozen())
    if f.max_re is None or f.plain != plain:
        max_re, _, reason = decomposition.frozen_limit(studies[plain], studies[rich])
    else:
        max_re, reason = f.max_re, ""
    own = _own_level_limit(studies[plain], studies[rich], sims.get(rich)) if max_re is not None else None
    ms = studies[rich]
    return decomposition.decompose(studies[plain], ms, max_re, reason, own_level=own,
                                   block_length=float(ms.summary.get("bootstrap", {}).get("block_length", 1.0)),
                                   seed=options.seed, level=options.ci_level)


def _own_level_limit(plain, rich, sim) -> np.ndarray | None:
    """The constant law at ``rich``'s ``mu_0`` with every application's law read at its own
    load-speed level (similarity factor ``s_i = q_model(s_i) / q_i``, the fixed point of
    :func:`modelgen.data.scaling.median_and_application_points`); None when the law needs no map
    (then there is no similarity part) or the study already maps per application."""
    from ..data import scaling

    if sim is None or sim.q_model is None or sim.choice == "per-application":
        return None
    s = sim.s_applications
    params = scaling.to_model_units(operating.nominal_parameters(rich), s, law_of(rich.model))
    max_re, _, _ = decomposition.frozen_limit(plain, rich, params_model=params)
    return max_re
