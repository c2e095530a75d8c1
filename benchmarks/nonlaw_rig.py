"""Write a rig export whose friction does NOT follow any shipped law (a negative control).

20 stop brakings (semicolon separated, decimal commas, a units row), sampled at 100 Hz:
the normal force ramps to a plateau, the speed falls from its start value to a tenth of
it, and the coefficient of friction relaxes (time constant ``tau_mu``) towards a level
that falls with the sliding speed and with the temperature:

    mu' = (mu_ss(v, T) - mu) / tau_mu,   mu_ss = 0.55 - 0.02 v - 0.0015 (T - 20)
    T'  = (k_T mu F_n v - (T - T_amb)) / tau_T      (the friction power heats the contact)

Neither equation has the Ostermeyer structure (the coefficient does not relax towards
gamma T / (beta + F_n v) at a rate proportional to beta + F_n v), and the temperature is
driven by the friction power, not the load-speed product. The disc temperature is
carried from one stop to the next and cools between stops. Pure numpy; written without
the project's synthesiser.

    python benchmarks/nonlaw_rig.py OUT.csv [--stops 20] [--seed 0]
"""

from __future__ import annotations

import argparse

import numpy as np


def stop_brakings(n_stops: int = 20, seed: int = 0, rate_hz: float = 100.0):
    """Rows (time, application, mu, temperature, normal_force, velocity) of ``n_stops`` stops."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz
    rows = []
    t_clock, T = 0.0, 40.0
    for app in range(1, n_stops + 1):
        duration = rng.uniform(6.0, 9.0)
        n = int(duration * rate_hz)
        t = np.arange(n) * dt
        v0 = rng.uniform(3.0, 12.0)
        force = rng.uniform(150.0, 450.0)
        ramp = np.clip(t / 0.3, 0.0, 1.0) * np.clip((duration - t) / 0.3, 0.0, 1.0)
        F = force * (0.1 + 0.9 * ramp)
        v = v0 * (1.0 - 0.9 * t / duration)
        mu = 0.5 - 0.012 * v0 - 0.0009 * (T - 20.0) + rng.normal(0, 0.01)
        mus, Ts = np.empty(n), np.empty(n)
        for k in range(n):
            mu_ss = 0.55 - 0.02 * v[k] - 0.0015 * (T - 20.0)
            mu += dt * (mu_ss - mu) / 1.5
            T += dt * (0.2 * mu * F[k] * v[k] - (T - 25.0)) / 3.0
            mus[k], Ts[k] = mu, T
        T = 25.0 + (T - 25.0) * np.exp(-40.0 / 120.0)       # cooling between stops
        noisy = [mus + rng.normal(0, 0.003, n), Ts + rng.normal(0, 0.2, n),
                 F * (1 + rng.normal(0, 0.005, n)), v * (1 + rng.normal(0, 0.002, n))]
        for k in range(n):
            rows.append((t_clock + t[k], app, *(x[k] for x in noisy)))
        t_clock += duration + 40.0
    return rows


def write(path, rows) -> None:
    """Semicolon separated, decimal commas, with a units row (a German-locale rig export)."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("time;application;mu;temperature;normal_force;velocity\n")
        fh.write("s;-;-;°C;N;m/s\n")
        for t, app, mu, T, F, v in rows:
            fields = [f"{t:.2f}", str(app), f"{mu:.5f}", f"{T:.3f}", f"{F:.2f}", f"{v:.4f}"]
            fh.write(";".join(f.replace(".", ",") for f in fields) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out")
    parser.add_argument("--stops", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    write(args.out, stop_brakings(args.stops, args.seed))


if __name__ == "__main__":
    main()
