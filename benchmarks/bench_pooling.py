"""Every application used: P(stable) with partial pooling against the truth, over seeds.

Generates, per seed, a procedure of drag brakings whose force ramp-in starts at
``--ramp-start`` of the set force (default 0.6: a weak ramp, so part of the drags do not
excite the friction dynamics and their equation-error fits leave parameters undetermined),
runs the study with the Ostermeyer model only (``run_study``; bootstrap, extremes check and
sweeps reduced or off, 200 identification draws) and compares with the truth: the
generator's per-application parameters through the same similarity and evaluator.

Columns: applications not determining every parameter (``non-id``); the truth; the former
rule (non-identifiable applications dropped, nominal verdicts of the rest); the nominal
verdicts of all applications (borrowing ones at their posterior median); P(stable) as the
mean over all applications of P(stable | data of the application) from posterior draws
under every population replicate (the study's ``results.MODEL.pooling.p_stable.expected``)
and its standard deviation given the data (``sd``: how far the realised share of the truth
may lie from it; its two parts, the applications' own uncertainty and the population's,
``pooling.p_stable.sd_within`` / ``sd_population``) with the 95 % interval
``pooling.p_stable.lo``–``hi``; where the error comes from: the sum of ``p_i - 1[stable_i]``
over the identified and over the borrowing applications (each divided by n), and how many
of each are flipped (|p_i - truth_i| > 0.5); the same over the borrowing applications
alone against their truth. After the seeds, per group (identified; non-identifiable and
inadmissible applications that borrow), the sum of ``p_i - truth_i``, of ``p_i (1 - p_i)``,
their ratio z (a group whose P(stable | data) is right on average has |z| of order 1) and
the group's median set power. The last rows: mean error, mean |error| and the largest |error|
over the seeds, RMS of error / sd and the share of seeds whose truth lies in the interval
(per group of seeds, e.g. ``--seeds 0-9,100-109``, and over all); the sum of
``p_i (1 - p_i)`` per application by how far its power level lies from the median (the
reference the model runs at); and the same error lines against the *truth as measured*:
each application's mean patch level of the model-error process folded into its law (the
Ostermeyer steady coefficient is proportional to gamma, so a constant factor ``1 + m`` on
the coefficient is the law with ``gamma (1 + m)``; without the process it is the truth).
The truth as measured is the one P(stable) is judged by: the brake sees the friction of each
application as it is, patch level included, and no fit can tell that level from gamma; the
generator's law without it is not the friction of any application (per seed both are printed,
the truth as measured in bold; the per-group sums against both).

``--oracle``: the pooling is repeated on the same fits with the *generator's* population
taken as known (its log-normal scatter of the parameters; in coefficient space its mean
and covariance by Monte Carlo) instead of the fitted one, without replicates — what the
best population model could give with these applications' likelihoods. ``--strategy
output-error``: every application fitted by output error (the pooling then runs in
parameter space). Both say whether the sd given the data is set by the population model,
the estimator, or the data.

``--diagnose``: per seed, where the share's sd comes from, in max Re (1/s) per application:
the RMS error of the own estimates' max Re and of the posterior points' against the truth,
the same over the applications near the boundary (|true max Re| < 0.01) with the median
stated sd (delta method of the fit's covariance; of the posterior covariance), robust SD(z)
and median z; robust SD(z) per parameter of the own estimates; the sum of ``p_i (1 - p_i)``;
and an *ideal*: every application's estimate drawn around its true parameters with its own
fit's relative covariance, combined with the generator's population (log-normal, known) —
the sd given the data an estimator as accurate as its covariance claims could reach with
these applications. ``--sensor-drift off``: the COF and temperature sensors' drifts off
(the generator's defaults keep them on with the model-error process off).
``--fit-calibration N``: instead of the study, the per-application standard errors of
``--strategy`` (auto: equation error) on N drags per seed, drifts off and on, against the
noise-free twin's fit and against the truth (:func:`fit_calibration`).

Usage (from the repository root)::

    python benchmarks/bench_pooling.py [--seeds 0-9] [--applications 120] [--ramp-start 0.6]
        [--model-error on|off] [--oracle] [--strategy auto|output-error] [--diagnose]
        [--sensor-drift on|off] [--fit-calibration N] [--dump DIR]

The tables in docs/identification.md: ``--seeds 0-9`` (development: the accuracy floor of
``modelgen.uq.pooled`` was chosen on them) and ``--seeds 100-109`` (held out).
"""

from __future__ import annotations

import argparse
import copy
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MODEL = "hoffmann_ostermeyer"


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def _procedure_file(folder: Path, ramp_start: float, sensor_drift: bool = True) -> Path:
    """The built-in Ostermeyer procedure on the drags schedule with a weak ramp-in; without
    ``sensor_drift`` the COF sensor's random-walk offset and the temperature sensor's drift
    are off (``[noise] mu_drift = temperature_drift = 0``)."""
    import modelgen

    shipped = Path(modelgen.__file__).parent / "models" / "procedures" / "ostermeyer_ak_master.toml"
    law = (shipped.parent.parent / "ostermeyer.toml").resolve()
    text = shipped.read_text().replace('law = "../ostermeyer.toml"', f'law = "{law.as_posix()}"')
    text = text.replace('schedule = "ak_master"', 'schedule = "drags"')
    text += f"\n[rig]\nramp_start_fraction = {ramp_start}\n"
    if not sensor_drift:
        text += "\n[noise]\nmu_drift = 0.0\ntemperature_drift = 0.0\n"
    path = folder / "weak_drags.toml"
    path.write_text(text)
    return path


def _generator_population(metadata: dict, names: tuple, space: str, library):
    """The generator's population of the pooled components: log-normal parameters (nominal,
    scatter of ln) as a Population in parameter space, or its mean and covariance in the
    library's coefficient space (Monte Carlo, 400 000 draws)."""
    from modelgen.identify.population import Population

    nominal, scatter = metadata["nominal_parameters"], metadata["parameter_scatter"]
    if space != "coefficients":
        return Population(names, np.ones(len(names), dtype=bool), np.log([nominal[k] for k in names]),
                          np.diag([scatter[k] ** 2 for k in names]), 0, 0, 0, True, 0.0)
    import sympy

    rng = np.random.default_rng(20260)
    draws = {k: nominal[k] * np.exp(scatter[k] * rng.standard_normal(400_000)) for k in names}
    symbols = {k: sympy.Symbol(k) for k in names}     # names such as gamma are parameters, not functions
    columns = [sympy.lambdify(list(symbols.values()), sympy.sympify(text, locals=symbols), "numpy")(
               *(draws[k] for k in names))
               for rate in library.rates for text in rate.coefficients]
    c = np.column_stack([np.broadcast_to(col, (400_000,)) for col in columns])
    labels = tuple(f"c{k}" for k in range(c.shape[1]))
    return Population(labels, np.zeros(c.shape[1], dtype=bool), c.mean(axis=0), np.cov(c.T), 0, 0, 0, True, 0.0)


def _oracle(ms, before: list, metadata: dict, seed: int, stable: np.ndarray) -> dict:
    """P(stable) and its sd with the generator's population taken as known (module doc)."""
    from modelgen.uq import pooled
    from modelgen.uq.streams import seed_words

    records = copy.deepcopy(before)
    names = tuple(ms.parameter_names)
    library = getattr(ms.prepared, "library", None)
    from modelgen.identify import admissible

    bounds = admissible.bounds(ms.model.law)
    space = pooled._pooling_space(records, names, library, bounds)[0]
    entry = pooled.pool_records(records, names, library, _generator_population(metadata, names, space, library),
                                bounds=bounds)
    if not entry.get("available"):
        return {"oracle": float("nan"), "oracle_sd": float("nan")}
    study = copy.copy(ms)
    study.records = records
    scale = ms.scale if ms.scale is not None else np.ones(len(records))
    ps = pooled.stability_probabilities(study, scale, seed_words(seed, 0x9B, ms.model), 200)[0]["p_stable"]
    return {"oracle": float(ps["expected"]), "oracle_sd": float(ps["sd"]), "oracle_err": ps["expected"] - stable.mean()}


def _as_measured_truth(ms, data: Path, params: dict, scale, applications) -> np.ndarray:
    """(n,) bool: stable with each application's mean patch level folded into its law.

    The model-error process multiplies the law's coefficient by ``1 + patch`` (a level
    carried from application to application, a drift and cycles inside one). The
    Ostermeyer steady coefficient is proportional to gamma, so a constant factor is the law
    itself with gamma (1 + m): the friction as measured in that application, which no fit
    of the law can tell from gamma. Without the process this is the truth."""
    import pyarrow.parquet as pq

    from modelgen.data.synth import truth_path
    from modelgen.uq.study import _model_units

    table = pq.read_table(truth_path(data), columns=["application", "patch"])
    app = table.column("application").to_numpy()
    patch = table.column("patch").to_numpy()
    index = np.searchsorted(np.asarray(applications), app)
    level = np.bincount(index, patch, minlength=len(applications)) / np.maximum(
        np.bincount(index, minlength=len(applications)), 1)
    folded = {**params, "gamma": params["gamma"] * (1.0 + level)}
    return np.asarray(ms.evaluator.max_real(_model_units(ms.model.law, folded, scale))) < 0


#: bands of |ln(set power / median set power)|: how far an application's operating point lies
#: from the reference the model runs at (the similarity's q_ref is the median)
DISTANCE_BANDS = (0.0, 0.15, 0.5, 0.9, np.inf)


def _by_distance(p: np.ndarray, power: np.ndarray, used: np.ndarray) -> np.ndarray:
    """(bands, 2): applications and their sum of p (1 - p) (the share's variance given the
    data, times n^2) per band of distance from the reference operating point."""
    d = np.abs(np.log(power / np.median(power[used])))
    v = np.where(used, p * (1.0 - p), 0.0)
    band = np.digitize(d, DISTANCE_BANDS[1:-1])
    return np.array([[np.sum(used & (band == b)), np.sum(v[band == b])] for b in range(len(DISTANCE_BANDS) - 1)])


def _group_of(rec) -> str:
    if rec.status == "ok":
        return "identified"
    return f"{rec.status}, borrowing" if rec.borrowed else f"{rec.status}, not used"


def _groups(records: list, p: np.ndarray, stable: np.ndarray, used: np.ndarray, power: np.ndarray,
            measured: np.ndarray | None = None) -> dict:
    """Per group of applications (identified; non-identifiable and inadmissible ones that
    borrow): count, sum of p_i - 1[stable_i] (against the generator's truth, ``err``, and
    the truth as measured, ``err_measured``), sum of p_i (1 - p_i) and the set powers."""
    measured = stable if measured is None else measured
    out = {}
    for i, rec in enumerate(records):
        g = out.setdefault(_group_of(rec), {"n": 0, "err": 0.0, "err_measured": 0.0, "var": 0.0, "power": []})
        g["power"].append(float(power[i]))
        if used[i] and np.isfinite(p[i]):
            g["n"] += 1
            g["err"] += float(p[i] - stable[i])
            g["err_measured"] += float(p[i] - measured[i])
            g["var"] += float(p[i] * (1.0 - p[i]))
    return out


def _print_groups(rows: list) -> None:
    """Calibration per group over the seeds: is a group's P(stable | data) right on average
    (z = sum of p - truth over sqrt(sum of p (1 - p)))? And where its applications sit
    (median set power)."""
    total = {}
    for r in rows:
        for name, g in r.get("groups", {}).items():
            t = total.setdefault(name, {"n": 0, "err": 0.0, "err_measured": 0.0, "var": 0.0, "power": []})
            for key in ("n", "err", "err_measured", "var", "power"):
                t[key] += g.get(key, g["err"] if key == "err_measured" else 0)
    if not total:
        return
    print("by group (over the seeds; sum (p - truth) against the truth as measured, the generator's in brackets): "
          + "; ".join(
              f"{name}: {t['n']} used, sum (p - truth) {t['err_measured']:+.2f} ({t['err']:+.2f}), sum p (1 - p) "
              f"{t['var']:.2f}, z {t['err_measured'] / np.sqrt(max(t['var'], 1e-12)):+.2f} "
              f"({t['err'] / np.sqrt(max(t['var'], 1e-12)):+.2f}), median set power {np.median(t['power']):.0f}"
              for name, t in sorted(total.items())))


def _max_re(ms, theta: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """max Re (N,) at parameter rows ``theta`` (N, p), tribometer units, scale (N,)."""
    from modelgen.uq.study import _model_units

    params = {k: theta[:, j] for j, k in enumerate(ms.parameter_names)}
    with np.errstate(all="ignore"):
        return np.asarray(ms.evaluator.max_real(_model_units(ms.model.law, params, scale)), dtype=np.float64)


def _delta_sd(ms, theta: np.ndarray, cov: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """max Re (n,) at ``theta`` (n, p) and its sd (n,) by the delta method (central relative
    differences) under ``cov`` (n, p, p); NaN where any of them is not finite."""
    n, p = theta.shape
    h = 1e-4 * np.abs(theta)
    rows = [theta] + [theta + s * h * np.eye(p)[j] for j in range(p) for s in (1.0, -1.0)]
    values = _max_re(ms, np.concatenate(rows), np.tile(scale, 2 * p + 1)).reshape(2 * p + 1, n)
    g = np.stack([(values[1 + 2 * j] - values[2 + 2 * j]) / (2 * h[:, j]) for j in range(p)], axis=1)
    with np.errstate(invalid="ignore"):
        var = np.einsum("ni,nij,nj->n", g, np.where(np.isfinite(cov), cov, np.nan), g)
    return values[0], np.sqrt(np.where(var >= 0, var, np.nan))


def _own_arrays(ms, records) -> tuple[np.ndarray, np.ndarray]:
    """Own estimates (n, p) and covariances (n, p, p) in tribometer units (NaN: none)."""
    names, p = ms.parameter_names, len(ms.parameter_names)
    x = np.full((len(records), p), np.nan)
    C = np.full((len(records), p, p), np.nan)
    for i, rec in enumerate(records):
        c = rec.covariance
        if rec.status in ("ok", "non-identifiable") and c is not None and np.shape(c) == (p, p):
            x[i] = [rec.params.get(k, np.nan) for k in names]
            C[i] = rec.covariance
    return x, C


def _ideal(ms, truth: np.ndarray, x: np.ndarray, C: np.ndarray, metadata: dict, scale: np.ndarray, true_re: np.ndarray,
           seed: int, k: int = 400) -> dict:
    """The sharpest P(stable | data) an estimator with these covariances could give: every
    application's estimate drawn around its *true* parameters with its own fit's covariance
    (relative, moved to the truth), combined with the *generator's* population (log-normal,
    known), k posterior draws through the evaluator. Returns the share's sd given the data
    and the error against the truth of this one pseudo-estimate (calibrated by construction
    when the covariances are right)."""
    from modelgen.identify.population import posteriors

    names = tuple(ms.parameter_names)
    pop = _generator_population(metadata, names, "parameters", None)
    rng = np.random.default_rng([seed, 0x1DEA])
    n, p = truth.shape
    est = np.full_like(truth, np.nan)
    Cn = np.full_like(C, np.nan)
    for i in range(n):
        with np.errstate(invalid="ignore"):
            obs = np.isfinite(x[i]) & (x[i] > 0) & np.isfinite(np.diag(C[i])) & (np.diag(C[i]) > 0)
        while obs.any() and not np.all(np.isfinite(C[i][np.ix_(obs, obs)])):
            bad = (~np.isfinite(C[i][np.ix_(obs, obs)])).sum(axis=1)
            obs[np.flatnonzero(obs)[np.argmax(bad)]] = False
        if not obs.any():
            continue
        j = np.flatnonzero(obs)
        rel = C[i][np.ix_(j, j)] / np.outer(x[i, j], x[i, j])     # relative, at the fit's own point
        w, V = np.linalg.eigh(0.5 * (rel + rel.T))
        z = V @ (np.sqrt(np.maximum(w, 0.0)) * rng.standard_normal(j.size))
        est[i, j] = truth[i, j] * np.exp(z)
        Cn[i][np.ix_(j, j)] = rel * np.outer(est[i, j], est[i, j])     # relative: rel in log space exactly
    post = posteriors(pop, est, Cn)
    pi = np.full(n, np.nan)
    for i in np.flatnonzero(post.usable):
        w, V = np.linalg.eigh(post.cov[i])
        d = post.mean[i] + (rng.standard_normal((k, p)) * np.sqrt(np.maximum(w, 0.0))) @ V.T
        re = _max_re(ms, np.exp(d), np.full(k, scale[i]))
        ok = np.isfinite(re)
        pi[i] = np.mean(re[ok] < 0) if ok.any() else np.nan
    use = np.isfinite(pi)
    stable = true_re < 0
    return {"ideal_sd": float(np.sqrt(np.sum(pi[use] * (1 - pi[use]))) / use.sum()),
            "ideal_err": float(np.mean(pi[use]) - np.mean(stable[use])), "ideal_n": int(use.sum())}


def _diagnose(ms, before: list, metadata: dict, true_params: np.ndarray, true_re: np.ndarray, p_i: np.ndarray,
              seed: int) -> dict:
    """Per-application sharpness and error decomposition (module doc, ``diag_*``)."""
    from modelgen.identify.calibration import robust_sd
    from modelgen.uq.pooled import posterior_arrays

    scale = np.asarray(ms.scale if ms.scale is not None else np.ones(len(before)), dtype=np.float64)
    x, C = _own_arrays(ms, before)
    complete = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(C.reshape(len(x), -1)), axis=1)
    own_re, own_sd = _delta_sd(ms, np.where(complete[:, None], x, 1.0), np.where(complete[:, None, None], C, np.nan),
                               scale)
    own_re[~complete] = np.nan
    mean, cov = posterior_arrays(ms)
    has = np.all(np.isfinite(mean), axis=1)
    post_re, post_sd = _delta_sd(ms, np.where(has[:, None], mean, 1.0), cov, scale)
    post_re[~has] = np.nan
    z_own = (own_re - true_re) / own_sd
    z_post = (post_re - true_re) / post_sd
    # per parameter, z of the own estimates (log where positive)
    se = np.sqrt(np.einsum("nii->ni", C))
    zp = (x - true_params) / se
    near = np.abs(true_re) < 0.01
    ideal = _ideal(ms, true_params, x, C, metadata, scale, true_re, seed)
    used = np.isfinite(p_i)
    return {"diag": {
        "own_err": float(np.sqrt(np.nanmean((own_re - true_re) ** 2))),
        "own_err_near": float(np.sqrt(np.nanmean(((own_re - true_re)[near]) ** 2))),
        "own_sd_near": float(np.nanmedian(own_sd[near & complete])),
        "own_z": robust_sd(z_own), "own_z_near": robust_sd(z_own[near]),
        "own_zmed_near": float(np.nanmedian(z_own[near])),
        "post_err": float(np.sqrt(np.nanmean((post_re - true_re) ** 2))),
        "post_err_near": float(np.sqrt(np.nanmean(((post_re - true_re)[near]) ** 2))),
        "post_sd_near": float(np.nanmedian(post_sd[near])),
        "post_z": robust_sd(z_post), "post_z_near": robust_sd(z_post[near]),
        "sum_pq": float(np.sum(p_i[used] * (1 - p_i[used]))), "n_near": int(near.sum()),
        "z_params": {k: robust_sd(zp[:, j]) for j, k in enumerate(ms.parameter_names)},
        **ideal}}


class _KeepRecords:
    """Keeps a copy of the records the study pools (before the pooling changes them)."""

    def __enter__(self):
        from modelgen.uq import pooled

        self.real, self.records = pooled.pool_records, None

        def keeping(records, *args, **kwargs):
            self.records = copy.deepcopy(records)
            return self.real(records, *args, **kwargs)

        pooled.pool_records = keeping
        return self

    def __exit__(self, *exc):
        from modelgen.uq import pooled

        pooled.pool_records = self.real


def one_seed(seed: int, folder: Path, procedure: Path, n_apps: int, model_error: bool, oracle: bool = False,
             strategy: str = "auto", diagnose: bool = False, dump: str | None = None) -> dict:
    from modelgen.data import synthesize
    from modelgen.data.synth import read_truth
    from modelgen.uq.study import StudyOptions, _model_units, run_study

    data = folder / f"drags_{seed}.parquet"
    synthesize(data, n_applications=n_apps, seed=seed, procedure=str(procedure), model_error=model_error)
    opts = StudyOptions(models=(MODEL,), n_boot=20, extremes_check=False, sweeps=False, alphas=(0.0, 1.0),
                        identification_draws=200, seed=seed,
                        fit_options=None if strategy == "auto" else {"strategy": strategy})
    t0 = time.perf_counter()
    with _KeepRecords() as kept:
        res = run_study(data, options=opts)
    seconds = time.perf_counter() - t0
    ms = res.models[MODEL]
    truth = read_truth(data)
    params = {k: np.asarray(truth[k], dtype=np.float64) for k in ms.parameter_names}
    true_re = np.asarray(ms.evaluator.max_real(_model_units(ms.model.law, params, ms.scale)))
    stable = true_re < 0
    measured = _as_measured_truth(ms, data, params, ms.scale, truth["application"])
    ok = np.array([r.status == "ok" for r in ms.records])
    borrowed = np.array([bool(r.borrowed) for r in ms.records])
    used = np.isfinite(ms.nominal)
    pool = ms.summary["pooling"]
    if not pool.get("available"):
        nan = float("nan")
        return {"seed": seed, "n": len(ms.records), "non_id": int(np.sum(~ok)), "used": int(used.sum()),
                "truth": float(stable.mean()), "dropped": float(np.mean(ms.nominal[ok & used] < 0)),
                "nominal": float(np.mean(ms.nominal[used] < 0)), "expected": nan, "sd": nan, "truth_b": nan,
                "expected_b": nan, "seconds": seconds, "reason": pool.get("reason", ""), "sd_within": nan,
                "sd_population": nan, "lo": nan, "hi": nan, "err_id": nan, "err_b": nan, "flips_id": 0,
                "flips_b": 0}
    p_i = ms.columns["p_stable_given_data"]
    ps = pool["p_stable"]
    n = len(ms.records)
    err = np.where(used, p_i - stable, 0.0)
    flipped = used & (np.abs(p_i - stable) > 0.5)
    extra = _oracle(ms, kept.records, truth["metadata"], seed, stable) if oracle else {}
    extra["by_distance"] = _by_distance(p_i, np.asarray(truth["set_power"], dtype=np.float64), used)
    extra["truth_measured"] = float(measured.mean())
    extra["groups"] = _groups(ms.records, p_i, stable, used, np.asarray(truth["set_power"], dtype=np.float64),
                              measured)
    if dump is not None:
        np.savez(Path(dump) / f"seed_{seed}.npz", p=np.where(used, p_i, np.nan), stable=stable, measured=measured,
                 group=np.array([_group_of(r) for r in ms.records]), power=np.asarray(truth["set_power"], float),
                 sd=ps["sd"], sd_within=ps.get("sd_within", np.nan), sd_population=ps.get("sd_population", np.nan),
                 expected=ps["expected"])
    if diagnose:
        tp = np.column_stack([params[k] for k in ms.parameter_names])
        extra.update(_diagnose(ms, kept.records, truth["metadata"], tp, true_re, np.where(used, p_i, np.nan), seed))
    return {**extra, "seed": seed, "n": n, "non_id": int(np.sum(~ok)), "used": int(used.sum()),
            "truth": float(stable.mean()), "dropped": float(np.mean(ms.nominal[ok & used] < 0)),
            "nominal": float(np.mean(ms.nominal[used] < 0)), "expected": float(ps["expected"]),
            "sd": float(ps["sd"]), "sd_within": float(ps.get("sd_within", np.nan)),
            "sd_population": float(ps.get("sd_population", np.nan)),
            "lo": float(ps.get("lo", np.nan)), "hi": float(ps.get("hi", np.nan)),
            "err_id": float(err[~borrowed].sum() / n), "err_b": float(err[borrowed].sum() / n),
            "flips_id": int(np.sum(flipped & ~borrowed)), "flips_b": int(np.sum(flipped & borrowed)),
            # over the borrowing applications the study uses (one whose posterior point has no
            # valid steady state is flagged and not used)
            "truth_b": float(stable[borrowed & used].mean()) if (borrowed & used).any() else float("nan"),
            "expected_b": float(np.mean(p_i[borrowed & used])) if (borrowed & used).any() else float("nan"),
            "seconds": seconds}


def fit_calibration(strategy: str, seeds: list, n_apps: int, ramp_start: float) -> None:
    """``--fit-calibration``: the per-application standard errors of ``strategy`` on these
    drags (:func:`modelgen.identify.calibration.calibrate`, ``n_apps`` applications per
    seed, the law's truth without the model-error process), with the sensors' drifts off and
    on: robust SD(z) / coverage of the 95 % intervals against the noise-free twin's fit (the
    target: what the covariance claims to cover) and against the generator's parameters."""
    from bench_fit_calibration import NO_DRIFT, OSTERMEYER

    from modelgen import load_model
    from modelgen.identify.calibration import Generator, calibrate
    from modelgen.paths import models_dir

    class Drags(Generator):
        def procedure_text(self, noise_factor: float = 1.0) -> str:
            return super().procedure_text(noise_factor) + f"[rig]\nramp_start_fraction = {ramp_start}\n"

    law = load_model(MODEL).law
    print("| strategy | sensor drifts | fits | robust SD(z) / coverage % against the target | against the truth "
          "| median z against the truth | s |")
    print("|---|---|---|---|---|---|---|")
    for drift, noise in (("off", NO_DRIFT), ("on", {})):
        t0 = time.perf_counter()
        c = calibrate(law, strategy, Drags(f"drift {drift}", str(models_dir() / "ostermeyer.toml"), "drags",
                                           OSTERMEYER, noise, False, n_apps), seeds)
        cols = [" ".join(f"{k} {sd:.2f}/{100 * cv:.0f}" for k, sd, cv in zip(c.names, c.sd_z(a), c.coverage(a)))
                for a in ("target", "truth")]
        med = " ".join(f"{k} {np.nanmedian(z):+.2f}" for k, z in zip(c.names, c.z("truth").T))
        print(f"| {strategy} | {drift} | {c.n}/{c.n_fits} | {cols[0]} | {cols[1]} | {med} | "
              f"{time.perf_counter() - t0:.0f} |", flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--applications", type=int, default=120)
    parser.add_argument("--ramp-start", type=float, default=0.6)
    parser.add_argument("--model-error", choices=("on", "off"), default="on")
    parser.add_argument("--oracle", action="store_true", help="also pool with the generator's population as known")
    parser.add_argument("--strategy", choices=("auto", "output-error"), default="auto")
    parser.add_argument("--sensor-drift", choices=("on", "off"), default="on",
                        help="the COF and temperature sensors' drifts (the generator's defaults: on)")
    parser.add_argument("--diagnose", action="store_true",
                        help="per-application sharpness and error decomposition of max Re (module doc)")
    parser.add_argument("--dump", metavar="DIR", help="write per seed the applications' P(stable | data), group and "
                        "truths (seed_<seed>.npz) into DIR")
    parser.add_argument("--fit-calibration", type=int, default=0, metavar="N",
                        help="instead: calibrate the per-application standard errors of --strategy on N drags "
                             "per seed (auto: equation error), sensor drifts off and on")
    args = parser.parse_args()
    if args.fit_calibration:
        fit_calibration("equation-error" if args.strategy == "auto" else args.strategy, _seeds(args.seeds),
                        args.fit_calibration, args.ramp_start)
        return 0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        procedure = _procedure_file(folder, args.ramp_start, args.sensor_drift == "on")
        print(f"drags, {args.applications} applications, ramp-in from {args.ramp_start:g} of the set force, "
              f"model-error process {args.model_error}, sensor drifts {args.sensor_drift}, strategy {args.strategy}")
        print("| seed | non-id | used | truth: generator / **as measured** | dropped (former) | nominal, all "
              "| **P(stable) = mean P(stable|data)** "
              "| its sd (own / population) | 95 % interval | error from identified / borrowing (flipped) "
              "| borrowing: truth / mean P | study s |" + (" generator's population: P (sd) |" if args.oracle else ""))
        print("|---|---|---|---|---|---|---|---|---|---|---|---|" + ("---|" if args.oracle else ""))
        for seed in _seeds(args.seeds):
            r = one_seed(seed, folder, procedure, args.applications, args.model_error == "on", args.oracle,
                         args.strategy, args.diagnose, args.dump)
            rows.append(r)
            print(f"| {seed} | {r['non_id']} of {r['n']} | {r['used']} | {r['truth']:.3f} / "
                  f"**{r.get('truth_measured', float('nan')):.3f}** | {r['dropped']:.3f} | "
                  f"{r['nominal']:.3f} | **{r['expected']:.3f}** | {r['sd']:.3f} ({r['sd_within']:.3f} / "
                  f"{r['sd_population']:.3f}) | {r['lo']:.3f}–{r['hi']:.3f} | {r['err_id']:+.3f} ({r['flips_id']}) / "
                  f"{r['err_b']:+.3f} ({r['flips_b']}) | {r['truth_b']:.3f} / {r['expected_b']:.3f} | "
                  f"{r['seconds']:.1f} |" + (f" {r['oracle']:.3f} ({r['oracle_sd']:.3f}) |" if "oracle" in r else "")
                  + (f" pooling not available: {r['reason']}" if r.get("reason") else ""), flush=True)
            if "diag" in r:
                _print_diag(seed, r["diag"])
    groups = [_seeds(part) for part in args.seeds.split(",")]
    for group in groups if len(groups) > 1 else []:
        chosen = [r for r in rows if r["seed"] in group]
        print(f"seeds {group[0]}-{group[-1]}:")
        _summarise(chosen)
    if len(groups) > 1:
        print(f"all {len(rows)} seeds:")
    _summarise(rows)
    return 0


def _summarise(rows: list) -> None:
    """The summary lines over ``rows`` (module doc)."""
    truth = np.array([r["truth"] for r in rows])
    for label, key in (("dropped (former)", "dropped"), ("nominal, all", "nominal"),
                       ("mean P(stable|data)", "expected")):
        e = np.array([r[key] for r in rows]) - truth
        e = e[np.isfinite(e)]
        if not e.size:
            continue
        print(f"{label}: error mean {e.mean():+.4f} (s.e. {e.std(ddof=1) / np.sqrt(e.size):.4f}), "
              f"mean |error| {np.abs(e).mean():.4f}, largest |error| {np.abs(e).max():.4f}, "
              f"seeds within 0.02: {int(np.sum(np.abs(e) <= 0.02))} of {e.size}")
    e = np.array([r["expected"] for r in rows]) - truth
    z = e / np.array([r["sd"] for r in rows])
    z = z[np.isfinite(z)]
    print(f"mean P(stable|data) against its own sd: RMS z {np.sqrt(np.mean(z ** 2)):.2f}, "
          f"|error| <= 2 sd in {int(np.sum(np.abs(z) <= 2))} of {z.size}")
    inside = [r["lo"] <= r["truth"] <= r["hi"] for r in rows if np.isfinite(r["lo"])]
    print(f"truth inside the study's 95 % interval: {int(sum(inside))} of {len(inside)}")
    sd = np.array([r["sd"] for r in rows])
    print(f"sd given the data: median {np.nanmedian(sd):.4f} (so |error| <= 0.02 is {0.02 / np.nanmedian(sd):.2f} sd)")
    share = np.mean([r["used"] / r["n"] for r in rows])
    print(f"applications contributing: {100 * share:.1f} %")
    if any("by_distance" in r for r in rows):
        t = np.sum([r["by_distance"] for r in rows if "by_distance" in r], axis=0)
        bands = [f"{a:g}-{b:g}" for a, b in zip(DISTANCE_BANDS[:-1], DISTANCE_BANDS[1:])]
        print("sum of p (1 - p) per application, by |ln(power / median power)|: "
              + ", ".join(f"{b}: {v / max(k, 1):.4f} ({int(k)} applications)" for b, (k, v) in zip(bands, t)))
    if any("oracle" in r for r in rows):
        _print_oracle(rows, truth)
    _print_groups(rows)
    _print_as_measured(rows)
    _print_diag_summary(rows)


def _print_diag(seed, d: dict) -> None:
    print(f"  diag {seed}: max Re error RMS own {d['own_err']:.4f} / posterior {d['post_err']:.4f} 1/s; "
          f"near the boundary (|true max Re| < 0.01, {d['n_near']}): own error {d['own_err_near']:.4f} "
          f"(median stated sd {d['own_sd_near']:.4f}, robust SD(z) {d['own_z_near']:.2f}, median z "
          f"{d['own_zmed_near']:+.2f}), posterior error "
          f"{d['post_err_near']:.4f} (sd {d['post_sd_near']:.4f}, SD(z) {d['post_z_near']:.2f}); all: SD(z) own "
          f"{d['own_z']:.2f} posterior {d['post_z']:.2f}; sum p(1-p) {d['sum_pq']:.2f}; own z per parameter "
          + ", ".join(f"{k} {v:.2f}" for k, v in d["z_params"].items())
          + f"; ideal (truth-centred estimates, these covariances, generator's population): sd {d['ideal_sd']:.4f}, "
          f"error {d['ideal_err']:+.4f}", flush=True)


def _print_diag_summary(rows: list) -> None:
    rows = [r["diag"] for r in rows if "diag" in r]
    if not rows:
        return
    med = {k: float(np.nanmedian([r[k] for r in rows])) for k in rows[0] if k != "z_params"}
    e = np.array([r["ideal_err"] for r in rows])
    print(f"diagnosis (medians over {len(rows)} seeds): max Re own error {med['own_err']:.4f}, posterior "
          f"{med['post_err']:.4f}; near the boundary own {med['own_err_near']:.4f} (stated {med['own_sd_near']:.4f}, "
          f"SD(z) {med['own_z_near']:.2f}), posterior {med['post_err_near']:.4f} (stated {med['post_sd_near']:.4f}, "
          f"SD(z) {med['post_z_near']:.2f}); sum p(1-p) {med['sum_pq']:.2f}; ideal sd {med['ideal_sd']:.4f} "
          f"(its error within 0.02 in {int(np.sum(np.abs(e) <= 0.02))} of {e.size}, RMS z "
          f"{np.sqrt(np.mean((e / np.array([r['ideal_sd'] for r in rows])) ** 2)):.2f})")


def _print_as_measured(rows: list) -> None:
    """Against the truth as measured (each application's mean patch level in its law)."""
    rows = [r for r in rows if "truth_measured" in r and np.isfinite(r["expected"])]
    if not rows:
        return
    t = np.array([r["truth_measured"] for r in rows])
    e = np.array([r["expected"] for r in rows]) - t
    z = e / np.array([r["sd"] for r in rows])
    inside = sum(r["lo"] <= r["truth_measured"] <= r["hi"] for r in rows)
    print(f"**P(stable) against the truth as measured** (each application's mean patch level in its law: the "
          f"friction the brake sees, the truth P(stable) is judged by; without the process the generator's): error "
          f"mean {e.mean():+.4f}, mean |error| {np.abs(e).mean():.4f}, largest |error| {np.abs(e).max():.4f}, seeds "
          f"within 0.02: **{int(np.sum(np.abs(e) <= 0.02))} of {e.size}**, RMS z {np.sqrt(np.mean(z ** 2)):.2f}, "
          f"inside the 95 % interval {inside} of {len(rows)}")


def _print_oracle(rows: list, truth: np.ndarray) -> None:
    e = np.array([r.get("oracle", np.nan) for r in rows]) - truth
    sd = np.array([r.get("oracle_sd", np.nan) for r in rows])
    ok = np.isfinite(e) & np.isfinite(sd)
    if not ok.any():
        return
    e, sd = e[ok], sd[ok]
    print(f"generator's population taken as known: error mean {e.mean():+.4f}, mean |error| {np.abs(e).mean():.4f}, "
          f"largest |error| {np.abs(e).max():.4f}, seeds within 0.02: {int(np.sum(np.abs(e) <= 0.02))} of {e.size}, "
          f"RMS z {np.sqrt(np.mean((e / sd) ** 2)):.2f}, sd given the data: median {np.median(sd):.4f}")


if __name__ == "__main__":
    sys.exit(main())
