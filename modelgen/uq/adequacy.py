"""Does a law describe the procedure? The per-procedure adequacy verdict of one model.

From every application's record (status, and the residual statistics of
:mod:`modelgen.identify.adequacy`) the verdict is ``adequate`` unless (``not adequate``;
``not identified`` when every rejected application is non-identifiable and the residuals
give no reason: the data do not determine the law, which says nothing against it)

* most applications the law was fitted to are rejected (non-identifiable, inadmissible,
  failed, an unstable law, an invalid steady state): fewer than ``MIN_USABLE_SHARE`` of
  them are usable — then P(stable) rests on a minority and is *not determined*;
* the residuals are structured: over the applications with finite fitted parameters the
  median share of the residual that is not sensor noise exceeds ``MAX_STRUCTURED`` for
  an output while the law explains less than ``STRUCTURED_R2`` of its variation (a
  systematic residual that is small against the output's variation is identification
  error of a law that describes the data: with little sensor noise any residual is
  "systematic"); laws with states or inputs only (a constant coefficient has nothing to
  test: its within-application variation is its model-error band);
* the law explains little: the median explained variance of an output is below
  ``MIN_R2`` (laws with states or inputs).

Apart from the verdict, P(stable) is *not determined* either when the applications it rests
on are fewer than ``MIN_USABLE_SHARE`` of the procedure's brakings, whatever the reason the
others were left out (the reader's: too short, gaps; a worker's): a share of stable
applications over 1 of 30 is not the procedure's. A *braking* is an application that was
loaded: its force plateau is at least ``BRAKING_PLATEAU_SHARE`` of the procedure's typical
loaded plateau (the 90th percentile over the applications), so a rig's unloaded blocks (a
cooling or bedding pause logged under its own id, force at the sensor's noise) do not count.
The verdict stays the law's (applications the reader failed say nothing about the law); the
sentence says why P(stable) is not determined. A law fitted to no application (each failed
before its fit: a column it reads the file does not hold) gets the verdict ``not fitted``:
nothing is known of its fit, and nothing speaks against it.

A procedure whose rejected applications are *all* non-identifiable, with no residual reason
against the law, gets the verdict ``not identified``, not ``not adequate``: the data do not
determine the law in most applications (a constant-input drag cannot separate ``epsilon``
from ``T0``), which is a property of the excitation, not evidence that the law does not
describe the data. Its P(stable) is not determined all the same. When at least
``MIN_TESTED`` applications determine every parameter and their residuals were tested, the
sentence says that those residuals do not contradict the law. Measured on a procedure
the Ostermeyer law generated (``benchmarks/independent_truth.py``: 52 of 80 drags
non-identifiable, residuals of the 28 stops R² 0.9997): before, the headline read "The
Ostermeyer law does not describe these data".

Thresholds were chosen on the shipped generator, whose truth is the Ostermeyer law with
its unmodelled patch dynamics on (default procedure, 458 usable applications: median
structured share 0.40 for mu and 0.03 for T_p, median explained variance 0.99 and 1.00),
and checked on a rig file whose friction follows another law (``benchmarks/nonlaw_rig.py``:
median structured share 0.74 / 0.82, 0 of 20 applications admissible). See docs/study.md.
"""

from __future__ import annotations

import numpy as np

from ..identify.adequacy import PREFIX

MIN_USABLE_SHARE = 0.5
#: an application is a braking when its force plateau is at least this share of the 90th
#: percentile of the applications' plateaus (an unloaded block's plateau is the sensor's noise)
BRAKING_PLATEAU_SHARE = 0.1
MAX_STRUCTURED = 0.6
MIN_R2 = 0.5
STRUCTURED_R2 = 0.9
#: fewest determined, residual-tested applications for the sentence that they do not contradict the law
MIN_TESTED = 5


def _median(values) -> float:
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=np.float64)
    return float(np.median(v)) if v.size else float("nan")


def _was_fitted(record) -> bool:
    """Whether the law was fitted to the application (not failed by the reader or a worker first)."""
    return bool(record.strategy) or record.status != "failed"


def _fitted_and_rejected(records, usable: np.ndarray) -> tuple[int, int, dict]:
    """Over the applications the law was fitted to (not those the reader or a worker
    failed): (number fitted, number usable, {status: count} of the rejected ones)."""
    fitted = [i for i, r in enumerate(records) if _was_fitted(r)]
    n_usable = int(np.count_nonzero(usable[fitted])) if fitted else 0
    rejected: dict[str, int] = {}
    for i in fitted:
        if not usable[i]:
            rejected[records[i].status] = rejected.get(records[i].status, 0) + 1
    return len(fitted), n_usable, rejected


def _residual_medians(records) -> tuple[list, dict]:
    """The records with residual statistics and, per statistic ("r2", "structured",
    "runs") and output, the median over them."""
    with_stats = [r for r in records if any(k.startswith(PREFIX) for k in r.adequacy)]
    outputs = list(dict.fromkeys(k[len(PREFIX) + len("r2_"):] for r in with_stats for k in r.adequacy
                                 if k.startswith(PREFIX + "r2_")))
    medians = {stat: {o: _median(r.adequacy.get(f"{PREFIX}{stat}_{o}") for r in with_stats) for o in outputs}
               for stat in ("r2", "structured", "runs")}
    return with_stats, medians


def _rejection_reasons(n_fitted: int, n_usable: int, share: float, rejected: dict) -> list[str]:
    """The reason "most applications are rejected" when too few fitted applications are
    usable (or none was fitted), else none."""
    if n_fitted and share >= MIN_USABLE_SHARE:
        return []
    kinds = ", ".join(f"{n} {status}" for status, n in sorted(rejected.items(), key=lambda kv: -kv[1]))
    return [f"most applications are rejected ({n_fitted - n_usable} of {n_fitted}: {kinds or 'none fitted'})"]


def _residual_reasons(medians: dict) -> list[str]:
    """The reasons from the residual medians of a law with states or inputs: structured
    residuals of an output the law explains only partly, and outputs it explains little."""
    reasons = []
    for o, value in medians["structured"].items():
        r2 = medians["r2"].get(o, float("nan"))
        if value > MAX_STRUCTURED and MIN_R2 <= r2 < STRUCTURED_R2:
            reasons.append(f"its residuals of {o} are structured (median {100 * value:.0f} % of the residual is "
                           f"systematic, not sensor noise; sign runs {medians['runs'][o]:.2f} of the noise's; "
                           f"the law explains {100 * r2:.0f} % of the variation)")
    for o, value in medians["r2"].items():
        if value < MIN_R2:
            reasons.append(f"it explains only {100 * value:.0f} % of the variation of {o} (median)")
    return reasons


def _only_unidentified(reasons: list, residual_reasons: list, rejected: dict) -> bool:
    """True when the law is rejected only because the data do not determine it: every rejected
    application is non-identifiable and its residuals give no reason. Then nothing says the law
    does not describe the data (on the law's own data, generated without excitation, it is
    the truth): the verdict is ``not identified``, not ``not adequate``."""
    return bool(reasons) and not residual_reasons and set(rejected) == {"non-identifiable"}


def _sentence(label: str, reasons: list, determined: bool, n_usable: int, n_fitted: int,
              unidentified: bool = False, n_tested: int = 0) -> str:
    """The report's sentence of a law that is not adequate or not identified (empty when it
    is adequate). Not identified with at least ``MIN_TESTED`` determined applications whose
    residuals were tested: those say nothing against the law."""
    if not reasons:
        return ""
    if unidentified and n_tested >= MIN_TESTED:
        sentence = (f"The data do not determine the {label} law in most applications ({n_fitted - n_usable} of "
                    f"{n_fitted} non-identifiable; each application's reason names the parameters and why); the "
                    f"residuals of the {n_usable} that determine it do not contradict the law.")
    elif unidentified:
        sentence = (f"The data do not determine the {label} law: " + "; ".join(reasons)
                    + " (the inputs or states of those applications do not identify its parameters; whether the "
                    "law describes these data is not known).")
    else:
        sentence = f"The {label} law does not describe these data: " + "; ".join(reasons) + "."
    if not determined:
        sentence += (f" Its P(stable) is not determined: {n_usable} of {n_fitted} applications "
                     f"{'is' if n_usable == 1 else 'are'} usable, "
                     "a minority cannot stand for the procedure.")
    return sentence


def brakings(plateaus) -> np.ndarray:
    """(n,) bool: which applications were loaded, from each one's force plateau (N, the
    reader's ``force_plateau_n``; None or NaN, e.g. an application the reader failed before
    estimating it: counted as a braking)."""
    p = np.array([np.nan if v is None else float(v) for v in plateaus], dtype=np.float64)
    finite = p[np.isfinite(p)]
    if not finite.size:
        return np.ones(p.size, dtype=bool)
    return ~(np.abs(p) < BRAKING_PLATEAU_SHARE * np.quantile(np.abs(finite), 0.9))


def _coverage(records, entering: np.ndarray, label: str, braking) -> tuple[bool, int, int, str]:
    """Whether the applications P(stable) rests on (``entering``) are at least
    ``MIN_USABLE_SHARE`` of the procedure's brakings (``braking``: (n,) bool, None: all):
    ``(covers, their number, the number of brakings, the sentence why not or "")``."""
    braking = np.ones(len(records), dtype=bool) if braking is None else np.asarray(braking, dtype=bool)
    n_entering, n_all = int(np.count_nonzero(entering)), int(np.count_nonzero(braking | entering))
    if n_all and n_entering >= MIN_USABLE_SHARE * n_all:
        return True, n_entering, n_all, ""
    before = [r.reason for r, b in zip(records, braking) if b and not _was_fitted(r)]
    return False, n_entering, n_all, _coverage_sentence(label, n_entering, n_all, before, len(records) - n_all)


def _coverage_sentence(label: str, n_entering: int, n_all: int, before: list[str], unloaded: int = 0) -> str:
    """Why P(stable) is not determined when its applications are a minority of the procedure's
    (``before``: the reasons of the applications that failed before the law was fitted)."""
    from ..data.reasons import SHOWN_KINDS, reason_counts

    kinds = ", ".join(f"{kind} ×{n}" for kind, n in reason_counts(before)[:SHOWN_KINDS])
    why = (f"{len(before)} of {n_all} failed before the {label} law could be fitted ({kinds}; each "
           "application's reason in applications.csv)" if before else "the others were not usable")
    blocks = f" (besides {unloaded} unloaded block(s))" if unloaded else ""
    return (f"Its P(stable) is not determined: {n_entering} of the procedure's {n_all} brakings{blocks} "
            f"{'enters' if n_entering == 1 else 'enter'} it and {why}; a minority cannot stand for the procedure.")


def verdict(records, usable: np.ndarray, label: str, dynamic: bool, braking=None) -> dict:
    """The adequacy entry of one model (summary.json ``results.MODEL.adequacy``).

    records: the model's :class:`~.tasks.AppRecord` list; usable: bool (n,) the applications
    that enter P(stable); dynamic: the law has states or inputs (its residuals are tested);
    braking: bool (n,) the applications that were loaded (:func:`brakings`; None: all).
    An ``inadmissible`` application that enters P(stable) at its posterior under the
    population (:mod:`.pooled`) counts as rejected here: its own fit is outside the law's
    region, so it is no evidence that the law describes the data.
    """
    entering = np.asarray(usable, dtype=bool)
    usable = entering & np.array([r.status != "inadmissible" for r in records], dtype=bool)
    n_fitted, n_usable, rejected = _fitted_and_rejected(records, usable)
    share = n_usable / n_fitted if n_fitted else float("nan")
    with_stats, medians = _residual_medians(records)
    reasons = _rejection_reasons(n_fitted, n_usable, share, rejected)
    residual = _residual_reasons(medians) if dynamic else []
    unidentified = _only_unidentified(reasons, residual, rejected)
    reasons += residual
    n_tested = sum(1 for r, u in zip(records, usable) if u and any(
        k.startswith(PREFIX + "r2_") and v is not None and np.isfinite(v) for k, v in r.adequacy.items()))
    n_tested = n_tested if dynamic else 0
    covers, n_entering, n_brakings, why_not = _coverage(records, entering, label, braking)
    determined = bool(n_fitted) and share >= MIN_USABLE_SHARE and covers
    sentence = _sentence(label, reasons, determined or not covers, n_usable, n_fitted, unidentified, n_tested)
    name = "adequate" if not reasons else "not identified" if unidentified else "not adequate"
    if not n_fitted and records:
        # fitted to no application (each failed before: a column the law reads is absent, the
        # reader's reasons): nothing is known of the law's fit, nothing speaks against it
        name, reasons = "not fitted", []
        sentence = f"The {label} law was fitted to no application, so whether it describes these data is not known."
    return {"verdict": name,
            "reasons": reasons,
            "sentence": " ".join(filter(None, [sentence, why_not])),
            "p_stable_determined": determined, "n_procedure": n_brakings, "n_entering": n_entering,
            "n_fitted": n_fitted, "n_usable": n_usable,
            "usable_share": share, "rejected": rejected, "n_with_statistics": len(with_stats),
            "median": medians, "residuals_tested": bool(dynamic),
            "thresholds": {"min_usable_share": MIN_USABLE_SHARE, "max_structured": MAX_STRUCTURED,
                           "min_r2": MIN_R2},
            "method": "usable share of the fitted applications; per output the median over applications with "
                      "finite parameters of the explained variance (R²) of the simulated law and of the "
                      "systematic share of the residual 1 - |raw - smoothed|² / |raw - law|², with the sign "
                      "runs of the residual over those of the noise"}
