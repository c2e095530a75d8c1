"""Rate-and-state friction against a peer's published arrays (rsfmodel, J. R. Leeman).

rsfmodel (https://github.com/jrleeman/rsfmodel, MIT licence) publishes, in its test suite
``tests/rsf_tests.py``, the friction, state(s) and slider speed of spring-sliders with
rate-and-state friction after a load-point velocity step 1 -> 10 at t = 10 (1 s samples,
8 decimals; odeint at rtol = atol = 1e-12). This script reads those arrays and the cases'
settings from the peer's file (``ast``: nothing of the peer is executed or copied) and

1. **simulates** each case with ``modelgen.simulate_law`` and the spring-slider law files of
   ``tests/data/rsfmodel/`` (``zoh``: the peer holds the last load-point speed), and with an
   independent ``scipy.integrate.solve_ivp`` (Radau, rtol 1e-12, atol 1e-14) of the ageing and
   slip laws written here; prints the max |difference| of mu, theta and v for each pair;
2. **fits** modelgen's shipped rate-and-state law (``hoffmann_ratestate``, ageing law, slider
   speed imposed; a slip-law copy of the law file for the slip cases) by ``modelgen fit`` to
   (a) the peer's own arrays (its slider speed as the input, its friction + white noise) and
   (b) the same case from the scipy reference sampled at 0.01 s, with the same noise; prints
   the median error and the z-scores ``(estimate - truth)/se`` of mu_0, a, b, D_c over seeds.

    python benchmarks/peer_rsf.py PATH [--seeds 5] [--noise 1e-4]
    PEER_RSF=PATH python benchmarks/peer_rsf.py

``PATH`` is the peer's ``tests/rsf_tests.py`` or a checkout holding it. The peer's units
(um, um/s) are read as m, m/s: the law is scale-free and v_0 = v_ref = 1.
"""

from __future__ import annotations

import argparse
import ast
import csv
import os
import re
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
LAWS = ROOT / "tests" / "data" / "rsfmodel"
LAW_FILES = {("DieterichState",): "spring_dieterich.toml",
             ("DieterichState", "DieterichState"): "spring_dieterich2.toml",
             ("RuinaState",): "spring_ruina.toml", ("RuinaState", "RuinaState"): "spring_ruina2.toml",
             ("PrzState",): "spring_perrin.toml", ("PrzState", "PrzState"): "spring_perrin2.toml",
             ("NagataState",): "spring_nagata.toml"}
EVOLUTION = {"DieterichState": "ageing", "RuinaState": "slip"}
T_STEP, V1, V2, T_END = 10.0, 1.0, 10.0, 40.0
PEER_SCHEDULE = ((0.0, T_STEP, V1), (T_STEP, T_END, V2))      # load-point speed per interval
#: a longer 1 Hz test of the same kind (four steps, 201 samples: past the reader's minimum of 100)
LONG_SCHEDULE = ((0.0, 10.0, V1), (10.0, 60.0, V2), (60.0, 110.0, V1), (110.0, 160.0, V2), (160.0, 200.0, V1))


def _number(node):
    try:
        return float(ast.literal_eval(node))
    except (ValueError, TypeError, SyntaxError):
        return None


def _attr_path(node) -> str:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
    return ".".join(reversed(parts))


def _assignment(st: ast.Assign, model: dict, states: dict):
    """Record one assignment of a peer test's ``setup``; return a ``truth = np.array([...])`` array."""
    target = st.targets[0]
    name = target.id if isinstance(target, ast.Name) else None
    path = _attr_path(target) if isinstance(target, ast.Attribute) else ""
    value = _number(st.value)
    if name and isinstance(st.value, ast.Call) and _attr_path(st.value.func).startswith("staterelations."):
        states[name] = {"class": _attr_path(st.value.func).split(".")[1]}
    elif name == "truth" and isinstance(st.value, ast.Call) and st.value.args:
        return np.array(ast.literal_eval(st.value.args[0]), dtype=float)
    elif path.startswith("self.model.") and value is not None:
        model[path.split(".")[2]] = value
    elif path.split(".")[0] in states and value is not None:
        states[path.split(".")[0]][path.split(".")[1]] = value
    return None


def _asserted(st: ast.Call) -> str:
    """The result a peer assertion checks (``friction``, ``states``, ``slider_velocity``, ...)."""
    arg = st.args[0].value if isinstance(st.args[0], ast.Subscript) else st.args[0]
    return _attr_path(arg).split(".")[-1]


def read_peer(path: Path) -> dict:
    """Per test class: the model settings, the state relations (class, b, Dc, ...) and the
    truth arrays (``friction:test_friction``, ``states:test_state1``, ...), read from the
    peer's source."""
    if path.is_dir():
        path = path / "tests" / "rsf_tests.py"
    tree = ast.parse(path.read_text())
    cases = {}
    for cls in (n for n in tree.body if isinstance(n, ast.ClassDef)):
        model, states, truth = {}, {}, {}
        for fn in (n for n in cls.body if isinstance(n, ast.FunctionDef)):
            local = None
            for st in ast.walk(fn):
                if isinstance(st, ast.Assign) and len(st.targets) == 1:
                    found = _assignment(st, model, states)
                    local = found if found is not None else local
                elif local is not None and isinstance(st, ast.Call) and _attr_path(st.func).endswith("almost_equal"):
                    truth[f"{_asserted(st)}:{fn.name}"] = local
        if states and "friction:test_friction" in truth:
            cases[cls.name] = {"model": model, "states": [states[s] for s in sorted(states)], "truth": truth}
    return cases


def reference(case: dict, t_eval: np.ndarray, schedule=PEER_SCHEDULE) -> dict:
    """Own spring-slider solve: mu' = k (v_lp - v), v = v_ref exp((mu - mu0 - sum b ln(v_ref theta/Dc))/a),
    ageing theta' = 1 - v theta/Dc or slip theta' = -(v theta/Dc) ln(v theta/Dc); steady at v_lp = 1."""
    m, sts = case["model"], case["states"]
    kinds = [EVOLUTION[s["class"]] for s in sts]
    b = np.array([s["b"] for s in sts])
    dc = np.array([s["Dc"] for s in sts])

    def speed(y):
        return m["vref"] * np.exp((y[0] - m["mu0"] - np.sum(b * np.log(m["vref"] * y[1:] / dc))) / m["a"])

    def rhs(t, y, vlp):
        v = speed(y)
        x = v * y[1:] / dc
        th = [1.0 - xi if kind == "ageing" else -xi * np.log(xi) for xi, kind in zip(x, kinds)]
        return np.concatenate([[m["k"] * (vlp - v)], th])

    y = np.concatenate([[m["mu0"]], dc / V1])
    out = np.empty((t_eval.size, 1 + len(sts)))
    for lo, hi, vlp in schedule:
        sel = (t_eval >= lo) & (t_eval <= hi) if lo == 0.0 else (t_eval > lo) & (t_eval <= hi)
        sol = solve_ivp(rhs, (lo, hi), y, method="Radau", t_eval=np.union1d(t_eval[sel], [hi]),
                        args=(vlp,), rtol=1e-12, atol=1e-14)
        if not sol.success:
            raise RuntimeError(f"solve_ivp on [{lo}, {hi}] s: {sol.message}")
        out[sel] = sol.y[:, :int(sel.sum())].T
        y = sol.y[:, -1]
    return {"mu": out[:, 0], "theta": out[:, 1:], "v": np.array([speed(r) for r in out])}


def modelgen_trace(case: dict, t: np.ndarray) -> dict | None:
    import modelgen

    key = tuple(s["class"] for s in case["states"])
    if key not in LAW_FILES:
        return None
    m, sts = case["model"], case["states"]
    params = {"mu0": m["mu0"], "a": m["a"], "k": m["k"], "v_ref": m["vref"]}
    for i, s in enumerate(sts, start=1):
        suffix = "" if len(sts) == 1 else str(i)
        params["b" + suffix], params["D_c" + suffix] = s["b"], s["Dc"]
        if "c" in s:
            params["c"] = s["c"]
    law = LAWS / LAW_FILES[key]
    initial = {"x_lp": 0.0} if "x_lp" in law.read_text() else None
    out = modelgen.simulate_law(law, {"time": t, "v_lp": np.where(t < T_STEP, V1, V2)}, params=params,
                                input_hold="zoh", initial_state=initial, rtol=1e-12, atol=1e-14)
    names = sorted(k for k in out.columns if k.startswith("theta"))
    return {"mu": np.asarray(out["mu"]), "theta": np.column_stack([out[n] for n in names]), "v": np.asarray(out["v"])}


def _max_diff(x: dict | None, y: dict | None, keys=("mu",)):
    """max |x - y| over ``keys`` present in both, or '-' when either trace is missing."""
    if x is None or y is None:
        return "-"
    n = np.asarray(x["mu"]).size
    return max(float(np.max(np.abs(np.asarray(x[k]).reshape(n, -1) - np.asarray(y[k]).reshape(n, -1))))
               for k in keys if x.get(k) is not None and y.get(k) is not None)


def simulation_table(cases: dict) -> list[tuple]:
    """Per case: max |difference| of mu, then of mu, theta and v together, for the pairs
    modelgen-peer, scipy-peer, modelgen-scipy."""
    rows = []
    t = np.arange(0.0, T_END + 0.5, 1.0)
    for name, case in cases.items():
        truth = case["truth"]
        thetas = [truth[k] for k in sorted(truth) if k.startswith("states:")]
        peer = {"mu": truth["friction:test_friction"], "v": truth.get("slider_velocity:test_slider_velocity"),
                "theta": np.column_stack(thetas).reshape(t.size, -1)}
        mg = modelgen_trace(case, t)
        own = reference(case, t) if all(s["class"] in EVOLUTION for s in case["states"]) else None
        pairs = ((mg, peer), (own, peer), (mg, own))
        rows.append((name, *(_max_diff(x, y) for x, y in pairs),
                     *(_max_diff(x, y, ("mu", "theta", "v")) for x, y in pairs)))
    return rows


# ---------------------------------------------------------------------------------- fits
SLIP_RATE = '-(v_r*theta/D_c)*log(v_r*theta/D_c)'


def slip_model(tmp: Path) -> str:
    """A copy of the shipped law file with the slip (Ruina) evolution, and a model using it."""
    from modelgen.models import __file__ as models_init

    shipped = Path(models_init).parent
    text = (shipped / "ratestate.toml").read_text()
    text = text.replace('name = "ratestate"', 'name = "ratestate_slip"').replace('rate = "1 - v_r*theta/D_c"',
                                                                             f'rate = "{SLIP_RATE}"')
    text = text.replace('pause = "law"', 'pause = "frozen"')
    (tmp / "ratestate_slip.toml").write_text(text)
    (tmp / "hoffmann.toml").write_text((shipped / "hoffmann.toml").read_text())
    model = (shipped / "hoffmann_ratestate.toml").read_text().replace('"ratestate.toml"', '"ratestate_slip.toml"')
    model = model.replace('name = "hoffmann_ratestate"', 'name = "hoffmann_ratestate_slip"')
    (tmp / "hoffmann_ratestate_slip.toml").write_text(model)
    return str(tmp / "hoffmann_ratestate_slip.toml")


def _write(path: Path, records: list[tuple]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", "application", "mu", "temperature", "normal_force", "velocity"])
        for app, (t, mu, v) in enumerate(records, start=1):
            w.writerows((f"{a:.6f}", app, f"{m:.10g}", "25", "200", f"{s:.10g}") for a, m, s in zip(t, mu, v))


def _fit(data: Path, out: Path, model: str) -> list[dict]:
    from modelgen.cli import main

    try:
        main(["-q", "fit", "--data", str(data), "--model", model, "--out", str(out), "--jobs", "1"])
    except SystemExit as exc:
        if exc.code not in (0, None, 2):
            raise
    with open(out / "parameters.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def linear_input_law(case: dict, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The one-state law driven by the speed ``v`` linear between the samples ``t`` (the fits'
    convention): what the fit assumes of a record, integrated here (Radau, rtol 1e-12)."""
    m, s = case["model"], case["states"][0]

    def rate(tt, th):
        x = np.interp(tt, t, v) * th / s["Dc"]
        return 1.0 - x if EVOLUTION[s["class"]] == "ageing" else -x * np.log(x)

    th = solve_ivp(rate, (t[0], t[-1]), [s["Dc"] / v[0]], t_eval=t, method="Radau", rtol=1e-12, atol=1e-14,
                   max_step=0.01).y[0]
    return m["mu0"] + m["a"] * np.log(v / m["vref"]) + s["b"] * np.log(m["vref"] * th / s["Dc"])


def _fit_api(records: list[tuple], model: str) -> list[dict]:
    """The same fit through the Python API, past the reader's minimum of 100 samples per
    application (``modelgen fit`` refuses the peer's 41-sample arrays as too short)."""
    from modelgen.data import Application
    from modelgen.identify.fit import fit_application, parameter_rows
    from modelgen.uq.tasks import prepared_law
    from modelgen.workspace import Workspace

    law = prepared_law(Workspace(), model)
    rows = []
    for i, (t, mu, v) in enumerate(records, start=1):
        n = t.size
        app = Application(id=i, time=t, mu=mu, temperature=np.full(n, 25.0), normal_force=np.full(n, 200.0),
                          velocity=v, rate_hz=1.0 / float(np.median(np.diff(t))))
        rows += parameter_rows([fit_application(app, law)])
    return rows


def _cells(fits: list[dict], truth: dict) -> list[str]:
    """Per parameter: median |relative error| and z = (estimate - truth)/se, median [min, max]."""
    cells = []
    for p in ("mu_0", "a", "b", "D_c"):
        est = np.array([float(f[p]) for f in fits])
        se = np.array([float(f[f"se_{p}"]) for f in fits])
        z = (est - truth[p]) / se
        cells.append(f"{np.median(np.abs(est / truth[p] - 1)) * 100:.3g}% z {np.median(z):+.2g} "
                     f"[{np.min(z):+.2g},{np.max(z):+.2g}]")
    return cells


def _refusals(fits: list[dict]) -> str:
    """The fits' distinct reasons, those of the input check once with the range of its shifts."""
    shifts = [float(m.group(1)) for f in fits for m in [re.search(r"by ([0-9.]+) standard errors", f["reason"])]
              if m and f["reason"].startswith("inputs not resolved")]
    reasons = sorted({f["reason"] for f in fits if not f["reason"].startswith("inputs not resolved")})
    if shifts:
        reasons.append(f"inputs not resolved by the sampling ({len(shifts)}x): shift "
                       f"{min(shifts):.3g}-{max(shifts):.3g} standard errors")
    return "; ".join(reasons)


def fit_table(cases: dict, seeds: int, noise: float, tmp: Path) -> list[tuple]:
    rows = []
    for name, case in cases.items():
        sts = case["states"]
        if len(sts) != 1 or sts[0]["class"] not in EVOLUTION:
            continue
        m, s = case["model"], sts[0]
        truth = {"mu_0": m["mu0"], "a": m["a"], "b": s["b"], "D_c": s["Dc"]}
        model = "hoffmann_ratestate" if s["class"] == "DieterichState" else slip_model(tmp)
        t1 = np.arange(0.0, T_END + 0.5, 1.0)
        t100 = np.round(np.arange(0.0, T_END + 1e-9, 0.01), 6)
        dense = reference(case, t100)
        sources = {"peer arrays (1 s)": (t1, case["truth"]["friction:test_friction"],
                                         case["truth"]["slider_velocity:test_slider_velocity"]),
                   "peer arrays, API": None,
                   "own scipy (1 s), API": None,
                   "own scipy (0.01 s)": (t100, dense["mu"], dense["v"])}
        coarse = reference(case, t1)
        t_long = np.arange(0.0, 200.5, 1.0)
        long = reference(case, t_long, LONG_SCHEDULE)
        sources["law on the linear 1 s speed, API"] = (t1, linear_input_law(case, t1, coarse["v"]), coarse["v"])
        sources["own scipy (1 s, 200 s)"] = (t_long, long["mu"], long["v"])
        for label, source in sources.items():
            t, mu, v = source or (sources["peer arrays (1 s)"] if label.startswith("peer") else
                                  (t1, coarse["mu"], coarse["v"]))
            api = source is None or label.endswith("API")
            rng = np.random.default_rng(0)
            records = [(t, mu + noise * rng.standard_normal(t.size), v) for _ in range(seeds)]
            if api:
                fits = _fit_api(records, model)
            else:
                data = tmp / f"{name}_{label.split()[0]}.csv"
                _write(data, records)
                fits = _fit(data, tmp / f"fit_{name}_{label.split()[0]}", model)
            ok = [f for f in fits if f["status"] == "ok"]
            if not ok:
                rows.append((name, label, f"0/{len(fits)}", "refused: " + _refusals(fits)))
                continue
            rows.append((name, label, f"{len(ok)}/{len(fits)}", *_cells(ok, truth)))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path", nargs="?", default=os.environ.get("PEER_RSF"),
                    help="the peer's tests/rsf_tests.py or a checkout holding it (or $PEER_RSF)")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--noise", type=float, default=1e-4)
    ap.add_argument("--no-fit", action="store_true")
    args = ap.parse_args(argv)
    if not args.path or not Path(args.path).exists():
        print("peer_rsf: give the peer's tests/rsf_tests.py (or its checkout) as PATH or $PEER_RSF", file=sys.stderr)
        return 2
    cases = read_peer(Path(args.path))
    print("max |difference| (mu; mu, theta, v): modelgen-peer, scipy-peer, modelgen-scipy")
    for row in simulation_table(cases):
        print(f"{row[0]:28s}", "  ".join(f"{x:9.2e}" if isinstance(x, float) else f"{x:>9s}" for x in row[1:]))
    if args.no_fit:
        return 0
    print(f"\nfits of modelgen's rate-and-state law, noise {args.noise:g}, {args.seeds} seeds: "
          "median |rel. error|, median z [min, max]")
    with tempfile.TemporaryDirectory() as tmp:
        for row in fit_table(cases, args.seeds, args.noise, Path(tmp)):
            print(f"{row[0]:26s} {row[1]:33s} {row[2]:>5s} | " + " | ".join(row[3:]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
