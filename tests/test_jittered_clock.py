"""A 100 Hz logger whose stamps jitter by up to +-3 ms (a software clock) is a 100 Hz
record. The resampling grid's step was the median of the steps up to twice the
1st-percentile step: 8.0 ms here, so every application read at 117-128 Hz (``data info``'s
rate and every output table's), a fifth of the analysed samples interpolated between stamps
that were never measured. The step is refined to the fixed point of the median of the steps
within half a step of itself now: within 2 % of 10 ms (the
median of 2000 jittered steps scatters by 0.8 %)."""

from __future__ import annotations

import json

import numpy as np

from modelgen.cli import main
from modelgen.data.timegrid import fine_step

RATE = 100.0


def _stamps(n, jitter, seed):
    rng = np.random.default_rng(seed)
    return np.arange(n) / RATE + rng.uniform(-jitter, jitter, n)


def test_the_step_of_a_jittered_clock_is_its_mean_step():
    for jitter in (0.001, 0.002, 0.003, 0.0035):
        for seed in range(3):
            h = fine_step(_stamps(2000, jitter, seed))
            assert abs(h * RATE - 1.0) < 0.02, (jitter, seed, h)     # the median of 2000 jittered steps: +-0.8 %


def test_a_rate_switch_still_takes_the_finest_rate():
    slow = np.arange(0.0, 30.0, 0.1)                    # 10 Hz for 30 s (300 steps)
    fast = 30.0 + np.arange(1, 501) * 0.01              # then 100 Hz for 5 s (500 steps)
    assert abs(fine_step(np.concatenate([slow, fast])) - 0.01) < 1e-12
    first_short = np.concatenate([[0.0], 0.0127 + 0.02 * np.arange(110)])   # the CETR strokes
    assert abs(fine_step(first_short) - 0.02) < 1e-12


def test_data_info_reads_a_jittered_logger_at_its_rate(tmp_path, capsys):
    n = 1500
    t = _stamps(n, 0.003, 7) + 10.0
    k = np.arange(n)
    lines = ["time,application,mu,temperature,normal_force,velocity"]
    lines += [f"{float(t[i])!r},1,{0.4 + 0.01 * np.sin(k[i] / 50):.6f},{50 + k[i] / 100:.3f},150,2" for i in range(n)]
    (tmp_path / "jit.csv").write_text("\n".join(lines) + "\n")
    assert main(["data", "info", str(tmp_path / "jit.csv"), "--json"]) == 0
    app = json.loads(capsys.readouterr().out)["applications"][0]
    assert app["status"] == "ok"
    assert abs(app["rate_hz"] / RATE - 1.0) < 0.01, app["rate_hz"]
    assert abs(app["n_analysed"] / n - 1.0) < 0.01, app["n_analysed"]
