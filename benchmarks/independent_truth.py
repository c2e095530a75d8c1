"""The study's headline against a truth the tool did not make (issue 16).

Every other calibration of the project uses its own procedure generator. This one is
written from the paper (Ostermeyer et al., Vibration 2019: eq. (3), the friction law; eq.
(4) and section 2.2, the Hoffmann minimal model; eqs. (13)-(14), the steady state) and from
``docs/data.md``'s file format alone: it imports nothing of ``modelgen`` except, in
``main``, the command line it checks (``modelgen run`` in a subprocess).

**The procedure** (a seed): a continuous tribometer test of drag and stop brakings whose
friction follows the Ostermeyer law with parameters of its own,

* per application a lognormal scatter of every parameter about base values chosen here
  (not the law file's defaults) and a slow pad drift of ``gamma`` (a random walk over the
  applications), so the applications are serially correlated;
* drags at 1.2-6 m/s and 140-360 N (a grid of its own), stops from 3-9 m/s to rest with
  a pressure of 160-300 N, 12-30 s loaded, 0.4 s force ramps with 0.6 s unloaded rows on
  either side, pauses of 20-90 s (not in the file) in which the law runs on unloaded
  (``r = 0``): the contact temperature cools to ``T0`` and the coefficient relaxes to
  ``gamma T_p / beta``. The states are carried over from one application to the next;
  when the parameters change between applications the states are where the last one left
  them, never at the new law's steady state;
* the law integrated by ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-10, atol 1e-12)
  on the inputs as sampled (linear between samples);
* sensor noise per output (white): COF 0.004, temperature 0.4 K, force 0.8 N, speed
  0.01 m/s; 50 Hz;
* written as a lab export: semicolon-separated, decimal commas, a units row.

**The truth** of the study (``docs/study.md``, *The method*): the similarity factor
``s = q_model / q_ref`` with ``q_model = |F_n0 v_belt|`` of the Hoffmann model at its
default mechanics with the procedure's law — per parameter the median over applications of
the true parameters (tribometer units), the truth of what the study takes from its fits —
mapped by this ``s`` (the fixed point; there the model's coefficient is the law's steady value at
``q_ref``, ``gamma (T0 + epsilon q_ref) / (beta + q_ref)``, and ``F_n0`` follows from the
statics, solved here), ``q_ref`` the median over applications of each application's mean ``F_n v`` over
its loaded phase (the true inputs, force above 5 % of the plateau). Per application the true
law mapped to model units (``alpha/s, s beta, s gamma, delta, epsilon/s, T0``), the
coupled steady state of the 2-DOF model with the law (``mu_0``, ``F_n0``; eqs. (13)-(14)),
and the 6x6 Jacobian of the MAD system written out by hand (``mad_jacobian``):
eigenvalues by ``numpy.linalg.eigvals``, stable when every real part is negative. The
truth of the Coulomb model: the 2-DOF model (4 eigenvalues) at the application's
noise-free mean COF. P(stable) true = the share of applications whose true law makes the
brake stable. The *expected* P(stable) of the procedure (what a sampling interval is
about) is the mean of that share over 400 replicate draws of the parameters on the same
schedule.

    python benchmarks/independent_truth.py [--seeds 10] [--first-seed 0] [--applications 80]
                                           [--keep DIR]

prints per seed: the true P(stable) (realised and expected), the tool's nominal P(stable),
its intervals (identification, the fuzzy α=0 band, sampling), P(stable | data) with its
interval, whether each holds the truth, the applications in / used / flagged; then per
parameter the median relative error of the tool's fits against the generator's truth and
the robust SD of ``z = (estimate - truth) / se`` and the coverage of ``estimate ± 1.96 se``,
by status and, of the ``ok`` fits, by strategy and kind (equation error on stops, output
error on drags, ...).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

# ---- the mechanics: Hoffmann minimal model, modelgen/models/hoffmann.toml defaults -----
MECH = dict(m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471, c2=0.5985, v_belt=1.0, g=9.81)
# ---- the law file's defaults (model units), only for q_model -----------------------------
LAW_DEFAULTS = dict(alpha=0.1, beta=10.0, gamma=0.0736, delta=0.5, epsilon=10.0, T0=20.0)
PARAMS = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")

# ---- this generator's own tribometer-unit law (W = N m/s) ------------------------------
BASE = dict(alpha=7.0e-4, beta=700.0, gamma=6.5, delta=0.3, epsilon=0.09, T0=25.0)
SCATTER = dict(alpha=0.15, beta=0.10, gamma=0.04, delta=0.15, epsilon=0.10, T0=0.08)  # sd of ln
DRIFT_SD = 0.01          # per-application step of the random walk of ln gamma
RATE_HZ = 50.0
NOISE = {"mu": 0.004, "temperature": 0.4, "normal_force": 0.8, "velocity": 0.01}
CONTACT = 0.05
RAMP_S = 0.4
UNLOADED_S = 0.6


# ================================ the mechanics ======================================
def _stiffness():
    m = MECH
    k11 = m["k1"] + m["k"] / 2.0
    k22 = m["k2"] + m["k"] / 2.0
    k12 = k21 = -m["k"] / 2.0
    return k11, k12, k21, k22


def static_x(mu: float):
    """Static deflection (x1, x2) of the 2-DOF model under the preload at coefficient mu:
    K11 x1 + (K12 + mu k2) x2 = 0, K21 x1 + K22 x2 = -m g (eq. (4) at rest, F_r = mu k2 x2)."""
    k11, k12, k21, k22 = _stiffness()
    a = np.array([[k11, k12 + mu * MECH["k2"]], [k21, k22]])
    return np.linalg.solve(a, np.array([0.0, -MECH["m"] * MECH["g"]]))


def steady_state(p: dict):
    """Coupled steady sliding of the 2-DOF model with the Ostermeyer law in model units:
    mu_0 = gamma T_p0 / (beta + r), T_p0 = T0 + epsilon r, r = F_n0 v_belt, F_n0 = -k2 x2(mu_0)
    (eqs. (13)-(14)); a root in mu of one scalar equation (brentq)."""
    def r_of(mu):
        return -MECH["k2"] * static_x(mu)[1] * MECH["v_belt"]

    def g(mu):
        r = abs(r_of(mu))
        return mu - p["gamma"] * (p["T0"] + p["epsilon"] * r) / (p["beta"] + r)

    # F_n0 > 0 needs K22 (K11) > K21 (K12 + mu k2): mu below the contact limit
    k11, k12, k21, k22 = _stiffness()
    mu_open = (k11 * k22 / k21 - k12) / MECH["k2"]
    hi = min(2.0, mu_open - 1e-9) if mu_open > 0 else 2.0
    mu0 = brentq(g, 0.0, hi, xtol=1e-14)
    x1, x2 = static_x(mu0)
    tp0 = p["T0"] + p["epsilon"] * abs(r_of(mu0))
    return mu0, x1, x2, tp0, r_of(mu0)


def coulomb_matrix(mu: float) -> np.ndarray:
    """First-order system matrix of eq. (4) with F_r = mu k2 x2 eliminated (4x4)."""
    m = MECH["m"]
    k11, k12, k21, k22 = _stiffness()
    kk = np.array([[k11, k12 + mu * MECH["k2"]], [k21, k22]])
    cc = np.diag([MECH["c1"], MECH["c2"]])
    return np.block([[np.zeros((2, 2)), np.eye(2)], [-kk / m, -cc / m]])


def mad_jacobian(p: dict) -> np.ndarray:
    """Jacobian of the MAD system (states x1, x2, x1', x2', mu, T_p) at the coupled steady
    state, written out by hand:

        m x1'' = -(c1 x1' + K11 x1 + K12 x2) - mu k2 x2
        m x2'' = -(c2 x2' + K21 x1 + K22 x2) - m g
        mu'    = -alpha ((beta + |r|) mu - gamma T_p),  r = -k2 x2 (v_belt - x1')
        T_p'   = -delta (T_p - T0 - epsilon |r|)
    """
    m = MECH["m"]
    k2 = MECH["k2"]
    k11, k12, k21, k22 = _stiffness()
    mu0, _, x2, _, r = steady_state(p)
    sg = 1.0 if r >= 0 else -1.0
    dr_dx2 = -k2 * MECH["v_belt"] * sg        # d|r|/dx2 at x1' = 0
    dr_dv1 = k2 * x2 * sg                      # d|r|/dx1'
    a, b, c, d, e = p["alpha"], p["beta"], p["gamma"], p["delta"], p["epsilon"]
    J = np.zeros((6, 6))
    J[0, 2] = J[1, 3] = 1.0
    J[2] = [-k11 / m, -(k12 + mu0 * k2) / m, -MECH["c1"] / m, 0.0, -k2 * x2 / m, 0.0]
    J[3] = [-k21 / m, -k22 / m, 0.0, -MECH["c2"] / m, 0.0, 0.0]
    J[4] = [0.0, -a * mu0 * dr_dx2, -a * mu0 * dr_dv1, 0.0, -a * (b + abs(r)), a * c]
    J[5] = [0.0, d * e * dr_dx2, d * e * dr_dv1, 0.0, 0.0, -d]
    return J


def max_re(matrix: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(matrix).real))


def q_model(q_ref: float | None = None, law: dict | None = None) -> float:
    """|F_n0 v_belt| of the model at its default mechanics: with the law ``law`` (tribometer
    units; None: the law file's defaults) as it is (``q_ref`` None), or mapped to model units
    by the similarity whose factor it defines (the fixed point ``s = q_model / q_ref``: the
    mapped law is the tribometer law at ``q_ref``, so ``mu_0`` is its steady value there)."""
    law = LAW_DEFAULTS if law is None else law
    if q_ref is None:
        return abs(steady_state(law)[4])
    mu0 = steady_mu_tribometer(law, q_ref)
    return abs(-MECH["k2"] * static_x(mu0)[1] * MECH["v_belt"])


def to_model(p: dict, s: float) -> dict:
    """Tribometer -> model units by the law's similarity (docs/study.md: alpha/s, s beta,
    s gamma, epsilon/s; delta and T0 unchanged)."""
    return dict(alpha=p["alpha"] / s, beta=p["beta"] * s, gamma=p["gamma"] * s,
                delta=p["delta"], epsilon=p["epsilon"] / s, T0=p["T0"])


def steady_mu_tribometer(p: dict, q: float) -> float:
    return p["gamma"] * (p["T0"] + p["epsilon"] * q) / (p["beta"] + q)


# ================================ the procedure ======================================
def schedule(n: int, rng: np.random.Generator, kinds=("drag", "stop")) -> list[dict]:
    """n applications: drags on a grid of speeds x forces and stops, shuffled in blocks."""
    drags = [(v, f) for v in (1.2, 2.0, 3.5, 6.0) for f in (140.0, 220.0, 360.0)]
    stops = [(v, f) for v in (3.0, 5.5, 9.0) for f in (160.0, 300.0)]
    out = []
    while len(out) < n:
        block = [dict(kind="drag", v=v, f=f) for v, f in drags] if "drag" in kinds else []
        block += [dict(kind="stop", v=v, f=f) for v, f in stops] if "stop" in kinds else []
        rng.shuffle(block)
        out.extend(block)
    out = out[:n]
    for a in out:
        a["duration"] = float(rng.uniform(12.0, 30.0))
        a["pause"] = float(rng.uniform(20.0, 90.0))
    return out


def inputs(app: dict):
    """Sample times and true F_n(t), v(t) of one application (unloaded rows on both sides)."""
    dt = 1.0 / RATE_HZ
    total = UNLOADED_S + RAMP_S + app["duration"] + RAMP_S + UNLOADED_S
    t = np.arange(int(round(total / dt)) + 1) * dt
    t_on, t_full = UNLOADED_S, UNLOADED_S + RAMP_S
    t_off = t_full + app["duration"]
    t_end = t_off + RAMP_S
    fn = app["f"] * np.interp(t, [0, t_on, t_full, t_off, t_end, t[-1] + 1], [0, 0, 1, 1, 0, 0])
    if app["kind"] == "drag":
        v = np.full(t.size, app["v"])
    else:                      # a stop: the speed falls linearly to rest while loaded
        v = app["v"] * np.interp(t, [0, t_full, t_off, t[-1] + 1], [1, 1, 0, 0])
    return t, fn, v


def draw_parameters(n: int, rng: np.random.Generator) -> list[dict]:
    walk = np.cumsum(rng.normal(0.0, DRIFT_SD, n))
    out = []
    for i in range(n):
        p = {k: BASE[k] * math.exp(rng.normal(0.0, SCATTER[k])) for k in PARAMS}
        p["gamma"] *= math.exp(walk[i])
        out.append(p)
    return out


def _rates(p, t_s, r_s):
    def f(t, y):
        r = abs(np.interp(t, t_s, r_s))
        return [-p["alpha"] * ((p["beta"] + r) * y[0] - p["gamma"] * y[1]),
                -p["delta"] * (y[1] - p["T0"] - p["epsilon"] * r)]
    return f


def integrate(p: dict, t: np.ndarray, r: np.ndarray, y0) -> np.ndarray:
    """The law (eq. (3)) along r sampled at t, linear between samples; states at t (2, n)."""
    sol = solve_ivp(_rates(p, t, r), (t[0], t[-1]), list(y0), method="DOP853", t_eval=t,
                    rtol=1e-10, atol=1e-12, max_step=0.25)
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y


def pause(p: dict, seconds: float, y0) -> np.ndarray:
    """Unloaded pause: r = 0, the temperature cools to T0, mu relaxes to gamma T_p / beta."""
    t = np.array([0.0, seconds])
    return integrate(p, t, np.zeros(2), y0)[:, -1]


def generate(seed: int, n: int, path: Path | None = None, replicates: int = 400,
             kinds=("drag", "stop")) -> dict:
    """Make the procedure of ``seed`` (n applications of ``kinds``), write it to ``path`` as
    a lab CSV and return the truth (module doc)."""
    rng = np.random.default_rng(seed)
    apps = schedule(n, rng, kinds)
    params = draw_parameters(n, rng)
    y = np.array([steady_mu_tribometer(params[0], 0.0), params[0]["T0"]])
    rows = []
    truth = []
    for i, (app, p) in enumerate(zip(apps, params), start=1):
        t, fn, v = inputs(app)
        states = integrate(p, t, fn * v, y)
        y = pause(p, app["pause"], states[:, -1])
        loaded = fn > CONTACT * app["f"]
        q_i = float(np.mean(fn[loaded] * v[loaded]))
        truth.append(dict(application=i, kind=app["kind"], v=app["v"], f=app["f"],
                          q=q_i, mu_mean=float(np.mean(states[0][loaded])),
                          mu_start=float(states[0][loaded][0]),
                          T_start=float(states[1][loaded][0]), **p))
        noisy = {
            "mu": states[0] + rng.normal(0, NOISE["mu"], t.size),
            "temperature": states[1] + rng.normal(0, NOISE["temperature"], t.size),
            "normal_force": fn + rng.normal(0, NOISE["normal_force"], t.size),
            "velocity": v + rng.normal(0, NOISE["velocity"], t.size),
        }
        t0 = rows[-1][0] + 1.0 / RATE_HZ + app["pause"] if rows else 0.0
        for k in range(t.size):
            rows.append((t0 + t[k], i, noisy["mu"][k], noisy["temperature"][k],
                         noisy["normal_force"][k], noisy["velocity"][k]))
    if path is not None:
        write_csv(path, rows)
    q_ref = float(np.median([a["q"] for a in truth]))
    s = q_model(q_ref, {k: float(np.median([a[k] for a in truth])) for k in PARAMS}) / q_ref
    stable = []
    for a in truth:
        pm = to_model({k: a[k] for k in PARAMS}, s)
        mu0 = steady_state(pm)[0]
        a["mu0_model"] = mu0
        a["max_re"] = max_re(mad_jacobian(pm))
        a["max_re_frozen"] = max_re(coulomb_matrix(mu0))
        a["max_re_coulomb"] = max_re(coulomb_matrix(a["mu_mean"]))
        stable.append(a["max_re"] < 0)
    expected = expected_p_stable(apps, truth, s, seed, replicates)
    return dict(seed=seed, s=s, q_ref=q_ref, applications=truth,
                p_stable=float(np.mean(stable)),
                p_stable_frozen=float(np.mean([a["max_re_frozen"] < 0 for a in truth])),
                p_stable_coulomb=float(np.mean([a["max_re_coulomb"] < 0 for a in truth])),
                p_stable_expected=expected)


def expected_p_stable(apps, truth, s, seed, replicates) -> float:
    """Mean over replicate parameter draws (same schedule, same s) of the stable share."""
    if replicates <= 0:
        return float("nan")
    rng = np.random.default_rng(10_000 + seed)
    shares = []
    for _ in range(replicates):
        ps = draw_parameters(len(apps), rng)
        shares.append(np.mean([max_re(mad_jacobian(to_model(p, s))) < 0 for p in ps]))
    return float(np.mean(shares))


def write_csv(path: Path, rows) -> None:
    def dc(x, nd):
        return f"{x:.{nd}f}".replace(".", ",")
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write("time;application;mu;temperature;normal_force;velocity\n")
        fh.write("s;-;-;°C;N;m/s\n")
        for t, i, mu, T, f, v in rows:
            fh.write(f"{dc(t, 3)};{i};{dc(mu, 5)};{dc(T, 3)};{dc(f, 3)};{dc(v, 4)}\n")


# ================================ the check ==========================================
def run_tool(data: Path, out: Path, seed: int) -> dict:
    cmd = [sys.executable, "-m", "modelgen", "run", "--data", str(data), "--out", str(out),
           "--seed", str(seed), "--workers", "1", "--bootstrap", "500", "--no-sweeps",
           "--no-extremes-check"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"modelgen run failed ({proc.returncode}): {proc.stderr[-2000:]}")
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "applications.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    fit_out = out.parent / (out.name + "_fit")
    cmd = [sys.executable, "-m", "modelgen", "fit", "--model", "hoffmann_ostermeyer", "--data", str(data),
           "--out", str(fit_out)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"modelgen fit failed ({proc.returncode}): {proc.stderr[-2000:]}")
    with open(fit_out / "parameters.csv", newline="") as fh:
        se = {int(r["application"]): r for r in csv.DictReader(fh)}
    return dict(summary=summary, rows=rows, fit=se)


def _f(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def holds(lo, hi, x) -> str:
    if lo is None or hi is None or not (math.isfinite(_f(lo)) and math.isfinite(_f(hi))):
        return "-"
    return "yes" if lo - 1e-12 <= x <= hi + 1e-12 else "NO"


def compare(truth: dict, tool: dict, model: str = "hoffmann_ostermeyer") -> dict:
    res = tool["summary"]["results"][model]
    rows = [r for r in tool["rows"] if r.get("model") == model]
    ps = res["p_stable"]
    ident = res.get("identification", {}).get("p_stable", {}) if res.get("identification", {}).get("available") else {}
    pool = res.get("pooling", {}).get("p_stable", {}) if res.get("pooling", {}).get("available") else {}
    samp = res.get("sampling", {})
    statuses = [r["status"] for r in rows]
    used = [r for r in rows if math.isfinite(_f(r.get("max_re_nominal")))]
    by_id = {a["application"]: a for a in truth["applications"]}
    per = []
    for r in rows:
        a = by_id[int(r["application"])]
        f = tool["fit"].get(a["application"], {})
        per.append(dict(application=a["application"], status=f.get("status", r["status"]),
                        kind=a["kind"], strategy=f.get("strategy", ""),
                        tool={k: _f(f.get(k)) for k in PARAMS},
                        se={k: _f(f.get(f"se_{k}")) for k in PARAMS},
                        truth={k: a[k] for k in PARAMS},
                        max_re=_f(r.get("max_re_nominal")), max_re_true=a["max_re"],
                        p_given=_f(r.get("p_stable_given_data")),
                        stable_true=a["max_re"] < 0))
    used_ids = {int(r["application"]) for r in used}
    true_used = float(np.mean([by_id[i]["max_re"] < 0 for i in used_ids])) if used_ids else float("nan")
    return dict(
        true_used=true_used, n=len(rows), n_used=len(used), n_flagged=sum(s != "ok" for s in statuses),
        statuses={s: statuses.count(s) for s in set(statuses)},
        nominal=ps.get("nominal"), band=(ps.get("min"), ps.get("max")),
        ident=(ident.get("lo"), ident.get("hi")), ident_expected=ident.get("expected"),
        sampling=(samp.get("lo"), samp.get("hi")),
        given=pool.get("expected"), given_int=(pool.get("lo"), pool.get("hi")),
        determined=ps.get("determined"), per=per)


def robust_sd(z):
    z = np.asarray([v for v in z if math.isfinite(v)])
    if z.size < 3:
        return float("nan")
    return float(1.4826 * np.median(np.abs(z - np.median(z))))


def per_application_table(per_all: list, key, groups) -> None:
    """Per group (``key`` of an application's record) and parameter: the median relative
    error, the median and robust SD of z = (estimate - truth) / se and the coverage of
    estimate +- 1.96 se."""
    print("group                      param     n  median|rel err|  median z  robust SD(z)  cover95")
    for name in groups:
        group = [p for p in per_all if key(p) == name]
        for k in PARAMS:
            est = np.array([p["tool"][k] for p in group])
            se = np.array([p["se"][k] for p in group])
            tr = np.array([p["truth"][k] for p in group])
            ok = np.isfinite(est) & np.isfinite(se) & (se > 0)
            if not ok.any():
                print(f"{name:26s} {k:8s}    0  (not reported)")
                continue
            rel = np.abs(est[ok] / tr[ok] - 1.0)
            z = (est[ok] - tr[ok]) / se[ok]
            print(f"{name:26s} {k:8s} {ok.sum():4d}  {np.median(rel):14.4f}  {np.median(z):8.2f}  "
                  f"{robust_sd(z):12.2f}  {np.mean(np.abs(z) < 1.96):7.3f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--applications", type=int, default=80)
    ap.add_argument("--replicates", type=int, default=400)
    ap.add_argument("--keep", type=Path, default=None, help="keep the files and outputs here")
    args = ap.parse_args(argv)
    base = args.keep or Path(tempfile.mkdtemp(prefix="indep-"))
    base.mkdir(parents=True, exist_ok=True)
    hdr = ("seed  true  E[true] used | nominal  ident-int   hold | band(a=0)   hold | sampling    "
           "hold(E) | P|data  int         hold | coulomb true nom | in used flagged")
    print(hdr)
    per_all = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        data = base / f"procedure_{seed}.csv"
        truth = generate(seed, args.applications, data, args.replicates)
        tool = run_tool(data, base / f"out_{seed}", seed)
        c = compare(truth, tool)
        cc = tool["summary"]["results"]["hoffmann_coulomb"]["p_stable"]
        per_all.extend(c["per"])
        pt, pe = truth["p_stable"], truth["p_stable_expected"]

        def iv(x):
            return f"{_f(x[0]):.3f}-{_f(x[1]):.3f}"
        print(f"{seed:4d}  {pt:.3f} {pe:.3f} {c['true_used']:.3f} | {_f(c['nominal']):.3f}  {iv(c['ident'])} "
              f"{holds(*c['ident'], pt):>4} | {iv(c['band'])} {holds(*c['band'], pt):>4} | "
              f"{iv(c['sampling'])} {holds(*c['sampling'], pe):>4}    | "
              f"{_f(c['given']):.3f} {iv(c['given_int'])} {holds(*c['given_int'], pt):>4} | "
              f"{truth['p_stable_coulomb']:.3f} {_f(cc.get('nominal')):.3f} | "
              f"{c['n']:3d} {c['n_used']:3d} {c['n_flagged']:3d} {c['statuses']}", flush=True)
        (base / f"truth_{seed}.json").write_text(json.dumps(truth, default=float))
    print("\nper application (modelgen fit, Ostermeyer, estimates with a finite se), by status:")
    per_application_table(per_all, lambda p: p["status"], ("ok", "non-identifiable"))
    print("\nthe ok ones by strategy and kind:")
    per_application_table([p for p in per_all if p["status"] == "ok"], lambda p: f"{p['strategy']} {p['kind']}",
                          sorted({f"{p['strategy']} {p['kind']}" for p in per_all if p["status"] == "ok"}))
    kinds = {}
    for p in per_all:
        kinds.setdefault(p["kind"], []).append(p["status"])
    print("status by kind: " + "; ".join(f"{k}: " + ", ".join(f"{st} {v.count(st)}" for st in sorted(set(v)))
                                         for k, v in kinds.items()))
    flips = [p for p in per_all if math.isfinite(p["max_re"])
             and (p["max_re"] < 0) != p["stable_true"]]
    print(f"verdict flips (tool nominal vs truth): {len(flips)} of "
          f"{sum(math.isfinite(p['max_re']) for p in per_all)}")
    print(f"files: {base}")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
